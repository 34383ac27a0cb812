#!/usr/bin/env python3
"""A study on Snakemake: many simulated recordings on this machine's cores, and a query over
a synthesised 1,000-recording dataset.

    python bench/bench_study.py [--recordings 100] [--hours 1] [--cores 2] [--query-recordings 1000]

Prints, for ``headmon study run --cores N`` over the recordings (one simulated session of
``--hours`` copied per recording, activities analysis, so every recording does the same work):

- wall time and CPU time (of every process the run started);
- parallel efficiency: the sum of the steps' own run times (Snakemake's benchmark files) /
  (cores x wall); goal >= 85 %;
- Snakemake's overhead per job: (cores x wall - sum of step times) / jobs; goal <= 0.5 s;
- a rerun with nothing changed: wall time; goal <= 10 s;

and the "time per activity per subject and condition" query over the tables of
``--query-recordings`` synthesised one-hour recordings (2 s windows); goal <= 1 s.
"""
from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HEADMON = str(Path(sys.executable).with_name("headmon"))


def children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def study_run(sheet, out, cores):
    cpu0, t0 = children_cpu(), time.perf_counter()
    r = subprocess.run([HEADMON, "-q", "study", "run", str(sheet), "-o", str(out), "--cores", str(cores)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"study run failed ({r.returncode}):\n{r.stderr[-3000:]}")
    return wall, children_cpu() - cpu0


def step_seconds(out: Path) -> tuple[float, int]:
    """Sum of the steps' run times from Snakemake's benchmark files, and the number of jobs."""
    total, jobs = 0.0, 0
    for p in out.glob("recordings/*/*/benchmarks/*.tsv"):
        rows = list(csv.DictReader(open(p), delimiter="\t"))
        total += float(rows[-1]["s"])
        jobs += 1
    return total, jobs


def synthesise_tables(root: Path, n_recordings: int, hours: float = 1.0):
    """Activities partitions of ``n_recordings`` recordings (50 subjects, pre/post), 2 s windows."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from headmon.study.tables import ACTIVITY_COLUMNS
    rng = np.random.default_rng(0)
    n = int(hours * 3600 / 2)
    labels = np.array(["walk", "run", "still", "stairs", "unknown"])
    t0 = 1_765_000_000_000_000_000
    for k in range(n_recordings):
        subject, session = f"S{k % 50:03d}", f"x{k // 50:03d}"
        cols = {}
        for name, typ in ACTIVITY_COLUMNS.items():
            if name == "window":
                cols[name] = pa.array(np.arange(n), typ)
            elif name == "t_start_ns":
                cols[name] = pa.array(t0 + np.arange(n) * 2_000_000_000, typ)
            elif name == "t_end_ns":
                cols[name] = pa.array(t0 + (np.arange(n) + 1) * 2_000_000_000, typ)
            elif name == "duration_s":
                cols[name] = pa.array(np.full(n, 2.0), typ)
            elif name == "label":
                cols[name] = pa.array(labels[rng.integers(0, len(labels), n)], typ)
            else:
                cols[name] = pa.array(rng.random(n), typ)
        ids = {"subject": subject, "session": session, "condition": "pre" if (k // 50) % 2 == 0 else "post",
               "recording": f"{subject}/{session}"}
        t = pa.table({**{k2: pa.array([v] * n, pa.string()) for k2, v in ids.items()}, **cols})
        d = root / "tables" / "activities" / f"subject={subject}" / f"session={session}"
        d.mkdir(parents=True, exist_ok=True)
        pq.write_table(t, d / "part-0.parquet", compression="zstd")
    return n * n_recordings


def slurm_probe_seconds():
    """How long `scontrol show config` takes: Snakemake's SLURM executor plugin runs it when it is
    imported, i.e. at every snakemake start, local runs too. With SLURM's tools installed but no
    controller answering it waits about 10 s, which every run here (and a rerun's time) then pays."""
    if shutil.which("scontrol") is None:
        return None
    t = time.perf_counter()
    subprocess.run(["scontrol", "show", "config"], capture_output=True, timeout=60)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--recordings", type=int, default=100)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--query-recordings", type=int, default=1000)
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep the files")
    args = ap.parse_args()

    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-study-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        print(f"study: {args.recordings} simulated recordings of {args.hours:g} h, --cores {args.cores}", flush=True)
        probe = slurm_probe_seconds()
        if probe is not None and probe > 1:
            print(f"  note: `scontrol show config` took {probe:.1f} s (SLURM tools without a controller): the SLURM "
                  "plugin's import-time probe adds that to every snakemake start; start the controller "
                  "(.ci/slurm-up.sh here) for figures without it", flush=True)
        sim = work / "sim"
        if not (sim / "sd").is_dir():
            r = subprocess.run([HEADMON, "-q", "simulate", "activities", "-o", str(sim), "--seed", "1",
                                "--duration", str(args.hours * 3600)], capture_output=True, text=True)
            if r.returncode:
                sys.exit(r.stderr)
        rows = ["subject,session,source,condition,kind"]
        for k in range(args.recordings):
            src = work / "src" / f"r{k:03d}"
            if not src.exists():
                src.mkdir(parents=True)
                for f in (sim / "sd").iterdir():
                    os.link(f, src / f.name)   # the same bytes, another recording
            rows.append(f"S{k // 2:03d},{'pre' if k % 2 == 0 else 'post'},src/r{k:03d},"
                        f"{'pre' if k % 2 == 0 else 'post'},activities")
        sheet = work / "study.csv"
        sheet.write_text("\n".join(rows) + "\n")
        out = work / "out"
        shutil.rmtree(out, ignore_errors=True)
        wall, cpu = study_run(sheet, out, args.cores)
        steps, jobs = step_seconds(out)
        eff = steps / (args.cores * wall)
        overhead = (args.cores * wall - steps) / max(jobs, 1)
        print(f"  wall time                                       {wall:8.1f} s")
        print(f"  CPU time (all processes)                        {cpu:8.1f} s")
        print(f"  sum of step times                               {steps:8.1f} s over {jobs} jobs")
        print(f"  parallel efficiency                             {100 * eff:8.1f} %   (goal >= 85 %)")
        print(f"  Snakemake overhead per job                      {overhead:8.2f} s   (goal <= 0.5 s)")
        rerun, _ = study_run(sheet, out, args.cores)
        print(f"  rerun, nothing changed                          {rerun:8.2f} s   (goal <= 10 s)", flush=True)

        print(f"query: {args.query_recordings} synthesised one-hour recordings' activity tables", flush=True)
        q = work / "query"
        shutil.rmtree(q, ignore_errors=True)
        n = synthesise_tables(q, args.query_recordings)
        from headmon.study.query import query
        sql = ("SELECT subject, condition, label, sum(duration_s) / 3600 AS hours FROM activities "
               "GROUP BY ALL ORDER BY ALL")
        # the function `headmon study query` calls: the views, the query and the aligned table it prints
        t0 = time.perf_counter()
        text = query(q, sql, "table")
        dt = time.perf_counter() - t0
        print(f"  time per activity per subject and condition     {dt:8.3f} s   ({n / 1e6:.1f} M windows, "
              f"{text.splitlines()[-1].strip('()')}; goal <= 1 s)")
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
