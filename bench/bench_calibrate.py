#!/usr/bin/env python3
"""Calibration throughput on one day of samples (8.64 M at 100 Hz), and peak memory.

    .venv/bin/python bench/bench_calibrate.py [--hours 24] [--batch 1000000] [--no-file]

Prints, for the same synthetic day of 9-axis raw samples:

- ``apply_calibration`` on the arrays (samples/s): the per-sample work of ``calibrate apply``;
- ``apply_file`` raw.mcap -> imu.mcap through headmon.mcapio, batch by batch (samples/s,
  including reading, decoding, encoding and writing; the raw file is written first);
- ``mag_fit`` (ellipsoid and planar ellipse) on up to 1 M samples of a turning session;
- ``noise`` (variances, kurtosis, overlapping Allan deviation at 60 cluster times) on the
  whole day;
- peak RSS of the process.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--batch", type=int, default=1_000_000)
    ap.add_argument("--no-file", action="store_true", help="skip the MCAP round trip")
    args = ap.parse_args()

    from headmon.calibrate import Calibration, SensorCalibration, apply_calibration, noise
    from headmon.calibrate.files import apply_file
    from headmon.mcapio import StageWriter

    n = int(round(args.hours * 3600 * 100))
    rng = np.random.default_rng(0)
    a = rng.normal(0, 0.02, (n, 3)) + [0, 0, 9.81]
    g = rng.normal(0, 0.004, (n, 3))
    m = rng.normal(0, 0.3, (n, 3)) + [20, 5, -40]
    cal = Calibration(device_id="BENCH", sensors={
        "accel": SensorCalibration("accel", "six-pose", np.eye(3) * 1.01 + 0.002, [0.1, -0.1, 0.2]),
        "gyro": SensorCalibration("gyro", "turntable", np.eye(3) * 0.98, [0.01, 0.02, -0.01],
                                  g_sensitivity=np.full((3, 3), 1e-5)),
        "mag": SensorCalibration("mag", "mag", np.eye(3) * 0.95, [10, -5, 3]),
    })
    print(f"samples: {n:,} ({args.hours:g} h at 100 Hz)")

    t0 = time.perf_counter()
    for i in range(0, n, args.batch):
        apply_calibration(a[i:i + args.batch], g[i:i + args.batch], m[i:i + args.batch], cal)
    dt = time.perf_counter() - t0
    print(f"apply_calibration (arrays, batches of {args.batch:,}): {dt:.2f} s, {n / dt / 1e6:.1f} M samples/s")

    if not args.no_file:
        with tempfile.TemporaryDirectory() as d:
            raw = Path(d) / "raw.mcap"
            t = 1_600_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
            t0 = time.perf_counter()
            with StageWriter(raw, command="bench") as w:
                for i in range(0, n, args.batch):
                    s = slice(i, i + args.batch)
                    w.write("/imu", "Imu", t[s], sample_index=np.arange(n)[s], accel=a[s], gyro=g[s], mag=m[s])
                w.add_metadata("device", {"device_id": "BENCH", "sample_rate_hz": 100.0})
            print(f"(writing raw.mcap: {time.perf_counter() - t0:.2f} s, {raw.stat().st_size / 1e6:.0f} MB)")
            t0 = time.perf_counter()
            s = apply_file(raw, cal, Path(d) / "imu.mcap", command="bench", batch_size=args.batch)
            dt = time.perf_counter() - t0
            print(f"apply_file raw.mcap -> imu.mcap: {dt:.2f} s, {s.samples / dt / 1e6:.2f} M samples/s")

    # mag fit on a long turning session (field directions over the sphere): the ellipsoid least squares
    import warnings

    from headmon import quat
    from headmon.calibrate import mag_fit
    nm = min(n, 1_000_000)
    tt = np.arange(nm) / 100.0
    qm = quat.from_rotvec(np.stack([np.sin(0.21 * tt) * 2.5, np.cos(0.13 * tt) * 2.0, np.sin(0.07 * tt) * 3.0], axis=1))
    mm = quat.rotate_inverse(qm, np.array([-4.65, 17.49, -51.36])) * [1.03, 0.97, 1.0] + [12, -28, 8]
    mm += rng.normal(0, 0.3, mm.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        sc = mag_fit(mm, field_uT=54.46)
        dt = time.perf_counter() - t0
        flat = quat.rotate_inverse(quat.from_axis_angle(np.array([0, 0, 1.0]), tt), np.array([-4.65, 17.49, -51.36]))
        t1 = time.perf_counter()
        mag_fit(flat + rng.normal(0, 0.3, flat.shape), up=[0, 0, 9.81])
    print(f"mag_fit on {nm:,} samples: ellipsoid {dt:.2f} s (hard iron error "
          f"{np.abs(sc.bias - [12, -28, 8]).max():.2f} uT), planar ellipse {time.perf_counter() - t1:.2f} s")

    t0 = time.perf_counter()
    r = noise(a, g, m, 100.0)
    dt = time.perf_counter() - t0
    print(f"noise (variance, kurtosis, Allan deviation at {len(r['sensors']['gyro']['allan']['tau_s'])} taus, "
          f"9 channels): {dt:.2f} s")
    print(f"peak RSS: {peak_rss_mb():.0f} MB "
          f"(input arrays alone: {3 * a.nbytes / 1e6:.0f} MB)")


if __name__ == "__main__":
    main()
