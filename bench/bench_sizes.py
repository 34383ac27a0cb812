"""Bytes per stage file per hour of recording, and raw.mcap + fused.mcap against the SD log.

Simulates an activities session (default one day, as `make bench` runs it), then runs the
commands users run (ingest, fuse, classify predict, stats) and prints each file's size, its
bytes per hour of recording, and the ratio (raw.mcap + fused.mcap) / SD log bytes (issue 19's
goal: <= 4; the tables are small beside them and printed for completeness), and what
`headmon export fused.mcap -o per-sample.mcap` (a message per sample, for Foxglove's plots) costs.

    python bench/bench_sizes.py [--duration 3600] [--keep DIR]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def run(*args):
    headmon = Path(sys.executable).with_name("headmon")
    t = time.perf_counter()
    r = subprocess.run([str(headmon), *map(str, args)], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"headmon {' '.join(map(str, args))} failed:\n{r.stderr}")
    return time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=86400.0, help="session length, s (default a day)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", help="write the files here and keep them (default: a temporary folder)")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="headmon-sizes-") as tmp:
        d = Path(a.keep or tmp)
        d.mkdir(parents=True, exist_ok=True)
        hours = a.duration / 3600.0
        print(f"activities, {a.duration:g} s ({hours:g} h), seed {a.seed}; folder {d}")
        times = {"simulate": run("simulate", "activities", "--duration", a.duration, "--seed", a.seed, "-o", d / "sim")}
        times["ingest"] = run("ingest", d / "sim" / "sd", "-o", d / "raw.mcap")
        times["fuse"] = run("fuse", d / "raw.mcap", "-o", d / "fused.mcap")
        times["classify"] = run("classify", "predict", d / "fused.mcap", "-o", d / "activities.parquet")
        times["stats"] = run("stats", d / "fused.mcap", "--activities", d / "activities.parquet", "-o", d / "stats.parquet")
        times["export"] = run("export", d / "fused.mcap", "-o", d / "per-sample.mcap")
        sd = sum(p.stat().st_size for p in (d / "sim" / "sd").glob("*.hmlog"))
        rows = [("SD log (sd/*.hmlog)", sd, None), ("raw.mcap", os.path.getsize(d / "raw.mcap"), "ingest"),
                ("fused.mcap", os.path.getsize(d / "fused.mcap"), "fuse")]
        tables = [("activities.parquet", os.path.getsize(d / "activities.parquet"), "classify"),
                  ("stats.parquet", os.path.getsize(d / "stats.parquet"), "stats"),
                  # for Foxglove's Plot panel: every topic, a message per sample, /imu written out
                  ("export -o per-sample.mcap", os.path.getsize(d / "per-sample.mcap"), "export")]
        print(f"  {'file':<22} {'bytes':>14} {'bytes/hour':>14} {'x SD log':>9} {'stage s':>8}")
        for name, b, stage in rows:
            st = f"{times[stage]:8.1f}" if stage else ""
            print(f"  {name:<22} {b:>14,} {b / hours:>14,.0f} {b / sd:>9.2f} {st}")
        both = rows[1][1] + rows[2][1]
        print(f"  {'raw + fused':<22} {both:>14,} {both / hours:>14,.0f} {both / sd:>9.2f}")
        for name, b, stage in tables:
            print(f"  {name:<22} {b:>14,} {b / hours:>14,.0f} {b / sd:>9.2f} {times[stage]:8.1f}")
        print(f"ratio (raw.mcap + fused.mcap) / SD log = {both / sd:.2f} (goal <= 4)")


if __name__ == "__main__":
    main()
