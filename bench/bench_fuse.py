#!/usr/bin/env python3
"""Fuse throughput on one day of samples (8.64 M at 100 Hz) beside imufusion, and peak memory.

    .venv/bin/python bench/bench_fuse.py [--hours 24] [--batch 1000000]

Synthesizes a day of 9-axis samples (one synthetic hour, headmon.fuse.synth, tiled with a
continuous clock), then on the same samples in the same run:

- ours: ``headmon.fuse.Fuser`` with the default method (online 9-axis VQF through its C++
  batch path) fed as ``fuse_file`` does (1 M-sample reads cut into ``Fuser.SUB_BATCH`` pieces), including everything fuse_file computes
  per sample (gap/NaN checks, FIR of all nine channels, rpy, gravity-free ENU acceleration);
- imufusion (xioTechnologies Fusion, C) through its Python API, whose fastest path is one
  ``Ahrs.update(gyro_deg_s, acc_g, mag, dt)`` call per sample (no batch API in 1.3).

The two run batch by batch, interleaved, so that load from other jobs falls on both alike.
Prints samples/s of each, the ratio, and the peak memory of our processing (tracemalloc
peak of numpy/Python allocations, beyond the input arrays) and the process's peak RSS.
"""
from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb  # noqa: E402


def day(hours):
    from headmon.fuse.synth import synthetic_imu

    s = synthetic_imu(3600.0, 100.0, seed=0)
    reps = int(np.ceil(hours))
    n = int(round(hours * 3600 * 100))
    t = s.t_ns[0] + np.arange(n, dtype=np.int64) * 10_000_000
    tile = lambda x: np.concatenate([x] * reps)[:n]
    return t, np.arange(n, dtype=np.int64), tile(s.gyro), tile(s.accel), tile(s.mag)


def make_ours():
    from headmon.fuse.core import Fuser, FuseParams

    return Fuser(FuseParams(), rate_hz=100.0)


def make_imufusion():
    import imufusion

    ahrs = imufusion.Ahrs()
    ahrs.set_settings(imufusion.AhrsSettings(convention=imufusion.CONVENTION_ENU, gain=0.5, gyroscope_range=2000,
                                             acceleration_rejection=10, magnetic_rejection=10,
                                             rejection_timeout=500, sample_rate=100))
    return ahrs


def imufusion_batch(ahrs, gyr, acc, mag):
    g = np.rad2deg(gyr)
    a = acc / 9.80665
    upd = ahrs.update
    for k in range(len(g)):  # no batch API: one C call per sample is imufusion's fastest path
        upd(g[k], a[k], mag[k])
    return ahrs.get_quaternion()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--batch", type=int, default=1_000_000)
    a = ap.parse_args()
    t0 = time.perf_counter()
    t, idx, gyr, acc, mag = day(a.hours)
    n = len(t)
    print(f"synthesized {n:,} samples ({a.hours:g} h at 100 Hz) in {time.perf_counter() - t0:.1f} s")
    import vqf, imufusion  # noqa: F401,E401  (import cost outside the timings)

    # Throughput: the two run batch by batch, interleaved, so that load from other jobs on
    # the machine falls on both alike.
    f, ahrs = make_ours(), make_imufusion()
    sub = f.SUB_BATCH
    w_ours = w_if = c_ours = c_if = 0.0
    n_out = 0
    clocks = (time.perf_counter, time.process_time)
    for s0 in range(0, n, a.batch):
        s1 = s0 + a.batch
        w0, p0 = (c() for c in clocks)
        for u0 in range(s0, min(s1, n), sub):  # as fuse_file feeds the Fuser
            u1 = min(u0 + sub, s1)
            o = f.update(t[u0:u1], idx[u0:u1], gyr[u0:u1], acc[u0:u1], mag[u0:u1])
            n_out += len(o["orientation"]["log_time"])
        w1, p1 = (c() for c in clocks)
        imufusion_batch(ahrs, gyr[s0:s1], acc[s0:s1], mag[s0:s1])
        w2, p2 = (c() for c in clocks)
        w_ours, c_ours, w_if, c_if = w_ours + w1 - w0, c_ours + p1 - p0, w_if + w2 - w1, c_if + p2 - p1
    w0, p0 = (c() for c in clocks)
    n_out += len(f.finish()["orientation"]["log_time"])
    w1, p1 = (c() for c in clocks)
    w_ours, c_ours = w_ours + w1 - w0, c_ours + p1 - p0
    assert n_out == n
    print(f"ours (Fuser, default vqf 9-axis + FIR of 9 channels + rpy + accel_world): "
          f"{w_ours:.1f} s wall, {n / w_ours / 1e6:.2f} M samples/s (CPU {c_ours:.1f} s, {n / c_ours / 1e6:.2f} M/s)")
    print(f"imufusion (Ahrs.update per sample): {w_if:.1f} s wall, {n / w_if / 1e6:.2f} M samples/s "
          f"(CPU {c_if:.1f} s, {n / c_if / 1e6:.2f} M/s)")
    print(f"ratio ours/imufusion samples/s: {w_if / w_ours:.2f}x wall, {c_if / c_ours:.2f}x CPU")

    # The first pass fuse_file makes with --gyro-bias auto (the default): still spans and their
    # bias (headmon.fuse.bias), batch by batch as fuse_file reads /imu
    from headmon.fuse.bias import StillBlocks, bias_schedule, still_spans

    w0, p0 = (c() for c in clocks)
    blocks = StillBlocks(100.0)
    for s0 in range(0, n, a.batch):
        s1 = s0 + a.batch
        blocks.add(t[s0:s1], gyr[s0:s1], acc[s0:s1], mag[s0:s1])
    spans = still_spans(blocks.blocks(), 100.0)
    schedule = bias_schedule(spans)
    w1, p1 = (c() for c in clocks)
    if schedule is not None:  # what the Fuser then subtracts per sample
        for s0 in range(0, n, a.batch):
            schedule.bias_at(t[s0:s0 + a.batch])
    w2, p2 = (c() for c in clocks)
    print(f"still-span pass (--gyro-bias auto): {len(spans)} spans, {w1 - w0:.1f} s wall (CPU {p1 - p0:.1f} s, "
          f"{n / max(p1 - p0, 1e-9) / 1e6:.1f} M samples/s); the schedule's per-sample lookup {p2 - p1:.2f} s CPU")

    # Setting aside steady turns (headmon.fuse.bias.split_turns) on a week of spans without a
    # field to test their heading: 5,000 spans (one every 2 min), every 10th a 9 deg/s turn
    from headmon.fuse.bias import StillSpan, split_turns
    rng = np.random.default_rng(0)
    week = [StillSpan(int(k * 120e9), int(k * 120e9 + 10e9),
                      np.radians([1.0, 0.5, -0.3]) + rng.normal(0, 0.003, 3) + (np.radians([0, 0, 9.0]) if k % 10 == 3 else 0),
                      np.full(3, 0.002), gravity=np.array([0.0, 0.0, 1.0]), heading_tested=False) for k in range(5000)]
    p0 = time.process_time()
    split = split_turns(week)
    print(f"steady turns set aside (split_turns) on {len(week):,} spans without a field: {len(split.turns)} of the "
          f"{len(week) // 10} turns found, {time.process_time() - p0:.2f} s CPU")

    # Memory: what our processing allocates beyond the inputs (numpy registers its buffers
    # with tracemalloc); per batch, so it does not grow with the recording.
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    f = make_ours()
    for s0 in range(0, min(n, 3 * a.batch), f.SUB_BATCH):
        s1 = s0 + f.SUB_BATCH
        f.update(t[s0:s1], idx[s0:s1], gyr[s0:s1], acc[s0:s1], mag[s0:s1])
    f.finish()
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    rss = peak_rss_mb()
    print(f"peak memory of our processing: {peak / 2**20:.1f} MiB beyond the inputs (sub-batches of {f.SUB_BATCH:,}); "
          f"process peak RSS {rss:.0f} MiB including {5 * n * 8 * 2.6 / 2**20:.0f} MiB of synthesized inputs")


if __name__ == "__main__":
    main()
