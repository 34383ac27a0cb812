#!/usr/bin/env python3
"""``headmon laps`` accuracy on simulated skating and its speed on a long session.

    .venv/bin/python bench/bench_laps.py [--seeds 6] [--laps 4] [--long-laps 60] [--no-accuracy]

Accuracy (the figures of pipeline/laps/ACCURACY.md), for ``headmon.simulate`` skate sessions
(ideal device: ``errors=False``), seeds 1..N, three noise variants (clean: quantisation only;
noisy: the simulator's sensor noise; heavy: plus 0.5 m/s^2 and 0.02 rad/s white noise):

- half laps found / true, half-lap speed error (mean and max, %),
- Kalman speed RMSE against the true speed (m/s), and the RMSE of integrating the forward
  acceleration alone (corrected, and the general filter's),
- inclination RMSE (deg, after the first 5 s) of the general filter (first pass, VQF with
  headmon fuse's defaults) and of the skating-aware pass,
- track position error (median and 95th percentile, m).

Speed: :func:`headmon.laps.analyse` on one long session (``--long-laps`` laps), split into
its parts (orientation passes, detection, Kalman filter), in samples/s, and peak RSS.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb  # noqa: E402


def _session(seed, variant, laps):
    from headmon.device import counts_to_si
    from headmon.simulate import simulate

    s = simulate("skate", seed=seed, errors=False, noise=variant != "clean", laps=laps)
    a, g, m = counts_to_si(np.asarray(s.raw), s.descriptor)
    if variant == "heavy":
        rng = np.random.default_rng(1000 + seed)
        a = a + 0.5 * rng.standard_normal(a.shape)
        g = g + 0.02 * rng.standard_normal(g.shape)
    return s, a, g, m


def accuracy(seeds, laps):
    from headmon import quat as Q
    from headmon.laps import analyse

    print(f"accuracy: skate sessions of {laps} laps, seeds 1-{seeds}")
    print(f"{'variant':8s} {'found':>9s} {'v err mean%':>11s} {'max%':>6s} {'Kalman RMSE':>11s} {'int corr':>8s} "
          f"{'int 1st':>8s} {'incl 1st':>8s} {'incl 2nd':>8s} {'pos med':>7s} {'pos 95%':>7s}")
    for variant in ("clean", "noisy", "heavy"):
        found = total = 0
        errs, kal, vi, vi1, i1, i2, pm, p95 = [], [], [], [], [], [], [], []
        for seed in range(1, seeds + 1):
            s, a, g, m = _session(seed, variant, laps)
            r = analyse(s.t_ns, g, a, m, sample_index=s.sample_index)
            hl = s.truth_meta["half_laps"]
            vt = np.array([h["mean_speed_mps"] for h in hl])
            ve = np.array(r.table["speed_mps"])
            total += len(vt)
            if len(ve) == len(vt):
                found += len(vt)
                errs.append(np.abs(ve / vt - 1) * 100)
            v = s.truth["speed"]
            kal.append(np.sqrt(np.mean((r.speed - v) ** 2)))
            vi.append(np.sqrt(np.mean((r.speed_integrated - v) ** 2)))
            vi1.append(np.sqrt(np.mean((r.speed_integrated_first - v) ** 2)))
            sl = slice(int(5 * r.rate_hz), None)
            q = s.truth["quat"]
            i1.append(np.degrees(np.sqrt(np.mean(Q.heading_inclination_error(r.orientation_first, q)[2][sl] ** 2))))
            i2.append(np.degrees(np.sqrt(np.mean(Q.heading_inclination_error(r.orientation, q)[2][sl] ** 2))))
            L = r.track.length_m
            d = np.abs(np.angle(np.exp(2j * np.pi * (r.track_position - s.truth["track_position"]) / L))) * L / (2 * np.pi)
            mv = v > 3
            pm.append(np.median(d[mv]))
            p95.append(np.percentile(d[mv], 95))
        e = np.concatenate(errs) if errs else np.array([np.nan])
        print(f"{variant:8s} {found:4d}/{total:<4d} {e.mean():11.2f} {e.max():6.2f} {np.mean(kal):7.3f} max {np.max(kal):.2f}"
              f" {np.mean(vi):8.2f} {np.mean(vi1):8.1f} {np.mean(i1):8.2f} {np.mean(i2):8.2f} {np.mean(pm):7.2f}"
              f" {np.mean(p95):7.2f}")


def speed(long_laps):
    from headmon import quat as Q
    from headmon.laps import core
    from headmon.laps.halflaps import detect_half_laps

    s, a, g, m = _session(1, "noisy", long_laps)
    n = len(a)
    print(f"speed: one session of {long_laps} laps, {n} samples ({n / 100 / 60:.1f} min at 100 Hz)")
    t0 = time.perf_counter()
    q1, bias, _ = core.orientation_pass(s.t_ns, g, a, m, s.sample_index, None, 100.0)
    t_fuse = time.perf_counter() - t0
    t = (s.t_ns - s.t_ns[0]) / 1e9
    t0 = time.perf_counter()
    aw = Q.rotate(q1, a) + core.GRAVITY_ENU
    yaw = Q.to_rpy(q1)[:, 2]
    lat = -np.sin(yaw) * aw[:, 0] + np.cos(yaw) * aw[:, 1]
    b = detect_half_laps(t, lat, Q.rotate(q1, g - bias)[:, 2], 100.0, 8.5, 28.856)
    t_det = time.perf_counter() - t0
    from headmon.laps.speed import distance_fixes, kalman_speed
    t0 = time.perf_counter()
    ft, fd, fs, rs = distance_fixes(b.t_s, np.arange(len(b.t_s)) * 55.56, b.bout, b.entry_t_s, np.pi * 8.5)
    kalman_speed(t, np.cos(yaw) * aw[:, 0] + np.sin(yaw) * aw[:, 1], ft, fd, fs, reset_t_s=rs)
    t_kal = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    r = core.analyse(s.t_ns, g, a, m, sample_index=s.sample_index)
    t_all, c_all = time.perf_counter() - t0, time.process_time() - c0
    print(f"  one orientation pass (headmon.fuse VQF): {t_fuse:6.2f} s  {n / t_fuse / 1e6:6.2f} M samples/s")
    print(f"  half-lap detection:                      {t_det:6.2f} s  {n / t_det / 1e6:6.2f} M samples/s")
    print(f"  Kalman filter + smoother (5 Hz steps):  {t_kal:6.2f} s  {n / t_kal / 1e6:6.2f} M samples/s")
    print(f"  analyse (3 passes, all of the above):    {t_all:6.2f} s  {n / t_all / 1e6:6.2f} M samples/s"
          f"  ({r.n_half_laps} half laps; CPU time {c_all:.2f} s)")
    print(f"  peak RSS {peak_rss_mb():.0f} MiB")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--laps", type=int, default=4)
    ap.add_argument("--long-laps", type=int, default=60)
    ap.add_argument("--no-accuracy", action="store_true")
    args = ap.parse_args()
    if not args.no_accuracy:
        accuracy(args.seeds, args.laps)
    speed(args.long_laps)


if __name__ == "__main__":
    main()
