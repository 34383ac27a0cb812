"""Benchmark of headmon simulate: samples/s and peak memory for long sessions.

Run: ``python bench/bench_simulate.py [--hours 24] [--scenario static activities]``. Each
scenario runs in a fresh subprocess (so peak RSS is its own) and writes a full session folder
(SD log, serial capture, truth.parquet, truth.json) to a temporary directory, deleted after.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile

CHILD = r"""
import json, resource, sys, time
from headmon.simulate import simulate, write_session
name, hours, out, f32 = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4] == "1"
t0 = time.perf_counter()
sess = simulate(name, seed=1, duration=hours * 3600)
res = write_session(sess, out, truth_float32=f32)
dt = time.perf_counter() - t0
import os
size = sum(os.path.getsize(f) for f in res["files"])
ru = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"scenario": name, "samples": sess.n, "seconds": dt, "samples_per_s": sess.n / dt,
                  "cpu_s": ru.ru_utime + ru.ru_stime,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "bytes_written": size}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0, help="session length, h [24]")
    ap.add_argument("--scenario", nargs="+", default=["static", "activities"])
    ap.add_argument("--truth-float32", action="store_true", help="write truth.parquet floats as float32")
    a = ap.parse_args(argv)
    for name in a.scenario:
        with tempfile.TemporaryDirectory() as tmp:
            r = subprocess.run([sys.executable, "-c", CHILD, name, str(a.hours), tmp, "1" if a.truth_float32 else "0"], capture_output=True, text=True)
            if r.returncode != 0:
                print(r.stderr, file=sys.stderr)
                return 1
            d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"simulate {name:10s} {a.hours:g} h: {d['samples']:>9,d} samples in {d['seconds']:6.1f} s "
              f"= {d['samples_per_s'] / 1e3:7.1f} k samples/s (CPU {d['cpu_s']:.1f} s), peak RSS {d['peak_rss_mb']:6.0f} MB, "
              f"{d['bytes_written'] / 1e6:7.0f} MB written")
    return 0


if __name__ == "__main__":
    sys.exit(main())
