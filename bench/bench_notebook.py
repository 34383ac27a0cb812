#!/usr/bin/env python3
"""The notebook API: a day's /imu (8.64 M samples at 100 Hz) from imu.mcap to an Arrow table
with `headmon.open(path).to_arrow("/imu")`, its time and peak memory, against the way there
was before it, `headmon export imu.mcap -o imu.parquet` + `pyarrow.parquet.read_table`; and the
same table on to pandas and polars, and `StageFile.read` (numpy, float64) for comparison.

    .venv/bin/python bench/bench_notebook.py [--hours 24] [--repeat 5]

Each measurement runs in a fresh Python process (common.run_isolated), so its peak RSS is its
own; "start" is that process's RSS after its imports, before the read; the files are read from
the page cache (imu.mcap is read once before the first run); each runs ``--repeat`` times: the
best and the median wall time, the least CPU time (threads included) and the largest
peak are printed. On this 2-core VM first touching fresh memory is slow (104 MB took 0.24 s),
a large share of any figure that allocates the day's table. The synthetic day is
bench_stats.py's head-motion-like signals (written as `fuse`'s input, imu.mcap, float32 on the
format's steps), a 3 s gap every two hours.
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
from common import peak_rss_mb, run_isolated  # noqa: E402

T0 = 1_765_555_200_000_000_000


def write_imu(path, hours):
    """A day (``hours``) of /imu at 100 Hz in ``path``; returns the sample count."""
    from bench_stats import _chunk

    from headmon import quat as Q
    from headmon.mcapio import StageWriter

    n = int(hours * 3600 * 100)
    rng = np.random.default_rng(0)
    step = 360_000
    with StageWriter(path, command="bench_notebook") as w:
        for i0 in range(0, n, step):
            m = min(step, n - i0)
            t, g, acc_w, q = _chunk(i0, m, rng)
            t = t + 3_000_000_000 * (i0 // 720_000)   # a 3 s gap every two hours
            mag = Q.rotate_inverse(q, np.tile([0.0, 20.0, -40.0], (m, 1))) + 0.3 * rng.standard_normal((m, 3))
            w.write("/imu", "Imu", t, sample_index=(i0 + np.arange(m)).astype(np.uint32),
                    accel=Q.rotate_inverse(q, acc_w + [0, 0, 9.80665]), gyro=g, mag=mag)
        w.add_metadata("device", {"device_id": "BENCH", "sample_rate_hz": 100.0})
    return n


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _report(t0, rows, nbytes, start_mb, c0):
    print(f"{time.perf_counter() - t0:.3f} {rows} {nbytes} {start_mb:.0f} {peak_rss_mb():.0f} "
          f"{time.process_time() - c0:.3f}")


def run(what, path, parquet=None):
    """One measurement, in a fresh process: prints seconds, rows, bytes held, start and peak RSS."""
    import pyarrow as pa  # noqa: F401 (imported before the start RSS, as in a notebook)
    import pyarrow.parquet as pq

    import headmon
    import headmon.inspect  # noqa: F401 (the imports are not the read's time)
    import headmon.notebook  # noqa: F401
    from headmon.mcapio import StageFile
    if what in ("pandas", "to_pandas"):
        import pandas  # noqa: F401
    if what == "polars":
        import polars  # noqa: F401
    if what in ("arrow", "pandas", "polars"):   # one-time costs (lazy imports, the summary) left out
        headmon.open(path).to_arrow("/imu", start=1, end=0)
    elif what == "read":
        StageFile(path).read("/imu", 1, 0)
    elif what in ("read_table", "to_pandas"):
        pq.read_schema(parquet)
    start = _rss_mb()
    t0, c0 = time.perf_counter(), time.process_time()
    if what == "arrow":
        tb = headmon.open(path).to_arrow("/imu")
        _report(t0, tb.num_rows, tb.nbytes, start, c0)
    elif what == "pandas":
        df = headmon.open(path).to_pandas("/imu")
        _report(t0, len(df), int(df.memory_usage(index=False).sum()), start, c0)
    elif what == "polars":
        df = headmon.open(path).to_polars("/imu")
        _report(t0, df.height, int(df.estimated_size()), start, c0)
    elif what == "read":
        d = StageFile(path).read("/imu")
        _report(t0, len(d["log_time"]), sum(v.nbytes for v in d.values()), start, c0)
    elif what == "export":
        from headmon.inspect import export
        s = export(path, parquet, topic="/imu")
        _report(t0, s["rows"], Path(parquet).stat().st_size, start, c0)
    elif what == "read_table":
        tb = pq.read_table(parquet)
        _report(t0, tb.num_rows, tb.nbytes, start, c0)
    elif what == "to_pandas":   # the exported table on to pandas, for the same comparison
        df = pq.read_table(parquet).to_pandas()
        _report(t0, len(df), int(df.memory_usage(index=False).sum()), start, c0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--repeat", type=int, default=5, help="runs of each (a fresh process each): the best and "
                    "median time, the largest peak RSS")
    args = ap.parse_args()
    print("headmon notebook API: a day's /imu to Arrow / pandas / polars, vs export -o imu.parquet + read_table")
    with tempfile.TemporaryDirectory() as d:
        imu, parquet = Path(d) / "day.imu.mcap", Path(d) / "imu.parquet"
        t0 = time.perf_counter()
        n = write_imu(imu, args.hours)
        print(f"  {args.hours:g} h: wrote {n / 1e6:.2f} M samples (imu.mcap {imu.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - t0:.0f} s; the machine's load average {os.getloadavg()[0]:.1f}")
        rows = [("headmon.open(imu.mcap).to_arrow('/imu')", "arrow"),
                ("headmon.open(imu.mcap).to_pandas('/imu')", "pandas"),
                ("headmon.open(imu.mcap).to_polars('/imu')", "polars"),
                ("StageFile(imu.mcap).read('/imu') (numpy, float64)", "read"),
                ("headmon export imu.mcap -o imu.parquet", "export"),
                ("pyarrow.parquet.read_table(imu.parquet)", "read_table"),
                ("read_table(imu.parquet).to_pandas()", "to_pandas")]
        with open(imu, "rb") as fh:   # every run reads it from the page cache, the first too
            while fh.read(1 << 24):
                pass
        got = {}
        for label, what in rows:
            try:
                runs = [run_isolated("bench_notebook:run", what, imu, parquet).split() for _ in range(args.repeat)]
            except SystemExit as e:   # pandas or polars not installed
                print(f"  {label:<52} skipped ({str(e).strip().splitlines()[-1]})")
                continue
            out = runs[0]
            times = [float(r[0]) for r in runs]
            dt, med = min(times), float(np.median(times))   # the best: the others' work on the machine only adds
            cpu = min(float(r[5]) for r in runs)
            nrows, nbytes, start = int(out[1]), int(out[2]), float(out[3])
            peak = max(float(r[4]) for r in runs)
            got[what] = dt
            held = "file" if what == "export" else "holds"
            print(f"  {label:<52} {dt:6.2f} s (median {med:5.2f}, CPU {cpu:5.2f}) = {nrows / dt / 1e6:5.2f} M samples/s; "
                  f"peak RSS {peak:5.0f} MB "
                  f"(start {start:.0f}); {held} {nbytes / 1e6:.0f} MB")
        if "arrow" in got and "export" in got and "read_table" in got:
            before = got["export"] + got["read_table"]
            print(f"  to Arrow: {got['arrow']:.2f} s against export + read_table {before:.2f} s "
                  f"({before / got['arrow']:.1f}x), no Parquet file in between")


if __name__ == "__main__":
    main()
