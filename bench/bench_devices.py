#!/usr/bin/env python3
"""A week's Axivity AX6 file through headmon: ingest, then fuse, classify predict,
stats --daily and report, each stage's wall time, CPU time and peak memory (its own process).

    .venv/bin/python bench/bench_devices.py [--days 7] [--rate 100] [--ingest-only]

The .cwa (100 Hz: 60.5 M samples in 1.51 M sectors, 774 MB for 7 days) is written in chunks by
headmon.ingest.cwa_writer from bench_daily's synthetic week (sleep with the device on, an
hour off on a table each morning, walking and sitting by turns; the last afternoon off), as
g and deg/s in AX6 sectors with fractional time stamps. Each stage runs as a user runs it
(the installed ``headmon`` script, common.time_command), in its own process, so the peak RSS
printed is that stage's.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import time_command  # noqa: E402


def write_cwa_week(path, days, rate):
    from bench_daily import T0, _chunk

    from headmon.ingest.cwa_writer import CwaWriter
    n = int(days * 86400 * rate)
    rng = np.random.default_rng(0)
    step = 360_000
    with CwaWriter(path, rate_hz=rate, gyro=True, start_s=T0 // 10**9, device_id=70001, session_id=7) as w:
        for i0 in range(0, n, step):
            m = min(step, n - i0)
            _t, g, a, _acc_w, _q = _chunk(i0, m, rate, days, rng)
            w.write(a / 9.80665, np.degrees(g))
    return n


def stage(label, n, *argv):
    dt, cpu, rss = time_command(*argv)
    print(f"  {label:<34} {dt:8.1f} s ({cpu:.1f} s CPU) = {n / dt / 1e6:5.2f} M samples/s, peak RSS {rss:.0f} MB",
          flush=True)
    return dt, int(rss)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--days", type=float, default=7)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--ingest-only", action="store_true", help="time ingest alone")
    args = ap.parse_args()
    print(f"Axivity AX6 .cwa, {args.days:g} days at {args.rate:g} Hz (load average {os.getloadavg()[0]:.1f})")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        cwa = d / "week.cwa"
        t0 = time.perf_counter()
        n = write_cwa_week(cwa, args.days, args.rate)
        print(f"  wrote {cwa.name}: {n / 1e6:.1f} M samples, {cwa.stat().st_size / 1e6:.0f} MB in "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        raw, fused = d / "week.raw.mcap", d / "week.fused.mcap"
        acts, stats, daily = d / "week.activities.parquet", d / "week.stats.parquet", d / "week.daily.parquet"
        stage("ingest (.cwa -> raw.mcap)", n, "-q", "ingest", cwa, "-o", raw)
        print(f"    raw.mcap {raw.stat().st_size / 1e6:.0f} MB")
        if args.ingest_only:
            return
        stage("fuse", n, "-q", "fuse", raw, "-o", fused)
        stage("classify predict", n, "-q", "classify", "predict", fused, "-o", acts)
        stage("stats --daily", n, "-q", "stats", fused, "--activities", acts, "--daily", daily, "--tz", "UTC",
              "-o", stats)
        stage("report", n, "-q", "report", fused, acts, stats, daily, "-o", d / "week.report.html")
        print(f"    report.html {(d / 'week.report.html').stat().st_size / 1e6:.1f} MB")
        import pyarrow.parquet as pq
        day = pq.read_table(daily).to_pydict()
        print("  date        wear_h  non_wear_h  valid  walk_bouts")
        for i in range(len(day["date"])):
            print(f"  {day['date'][i]}  {day['wear_h'][i]:6.2f}  {day['non_wear_h'][i]:10.2f}  "
                  f"{str(day['valid_day'][i]):5}  {day['walk_bouts_n'][i]:10d}")


if __name__ == "__main__":
    main()
