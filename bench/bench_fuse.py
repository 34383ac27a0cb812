#!/usr/bin/env python3
"""Fuse throughput on one day of samples (8.64 M at 100 Hz) beside imufusion, and peak memory.

    .venv/bin/python bench/bench_fuse.py [--hours 24] [--batch 1000000]

Synthesizes a day of 9-axis samples (one synthetic hour, headmon.fuse.synth, tiled with a
continuous clock), then on the same samples in the same run:

- ours: ``headmon.fuse.Fuser`` with the default method (online 9-axis VQF through its C++
  batch path) fed in batches as ``fuse_file`` does, including everything fuse_file computes
  per sample (gap/NaN checks, FIR of all nine channels, rpy, gravity-free ENU acceleration);
- imufusion (xioTechnologies Fusion, C) through its Python API, whose fastest path is one
  ``Ahrs.update(gyro_deg_s, acc_g, mag, dt)`` call per sample (no batch API in 1.3).

Prints samples/s of each, the ratio, and the peak memory of our processing (tracemalloc
peak of numpy/Python allocations during the run, beyond the input arrays) and the process's
peak RSS.
"""
from __future__ import annotations

import argparse
import resource
import time
import tracemalloc

import numpy as np


def day(hours):
    from headmon.fuse.synth import synthetic_imu

    s = synthetic_imu(3600.0, 100.0, seed=0)
    reps = int(np.ceil(hours))
    n = int(round(hours * 3600 * 100))
    t = s.t_ns[0] + np.arange(n, dtype=np.int64) * 10_000_000
    tile = lambda x: np.concatenate([x] * reps)[:n]
    return t, np.arange(n, dtype=np.int64), tile(s.gyro), tile(s.accel), tile(s.mag)


def ours(t, idx, gyr, acc, mag, batch):
    from headmon.fuse.core import Fuser, FuseParams

    f = Fuser(FuseParams(), rate_hz=100.0)
    n_out = 0
    for a in range(0, len(t), batch):
        b = a + batch
        o = f.update(t[a:b], idx[a:b], gyr[a:b], acc[a:b], mag[a:b])
        n_out += len(o["orientation"]["log_time"])
    n_out += len(f.finish()["orientation"]["log_time"])
    return n_out


def imufusion_run(gyr, acc, mag):
    import imufusion

    ahrs = imufusion.Ahrs()
    ahrs.set_settings(imufusion.AhrsSettings(convention=imufusion.CONVENTION_ENU, gain=0.5, gyroscope_range=2000,
                                             acceleration_rejection=10, magnetic_rejection=10,
                                             rejection_timeout=500, sample_rate=100))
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

    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    t0 = time.perf_counter()
    n_out = ours(t, idx, gyr, acc, mag, a.batch)
    dt_ours = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    assert n_out == n
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"ours (fuse, vqf 9-axis, + FIR, rpy, accel_world): {dt_ours:.1f} s, {n / dt_ours / 1e6:.2f} M samples/s; "
          f"peak memory of the run {peak / 2**20:.0f} MiB (batch {a.batch:,}); process peak RSS {rss:.0f} MiB "
          f"(inputs {5 * n * 8 * 2.6 / 2**20:.0f} MiB)")
    t0 = time.perf_counter()
    imufusion_run(gyr, acc, mag)
    dt_if = time.perf_counter() - t0
    print(f"imufusion (Ahrs.update per sample): {dt_if:.1f} s, {n / dt_if / 1e6:.2f} M samples/s")
    print(f"ratio ours/imufusion: {dt_if / dt_ours:.2f}x")


if __name__ == "__main__":
    main()
