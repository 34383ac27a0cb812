"""The whole pipeline on a day-long recording, stage by stage, as a user runs it.

Simulates 24 h (default) of daily activities in the device's own format, then runs the
command line: ingest -> calibrate apply -> fuse -> classify predict -> report, each in its
own process, and prints wall time, CPU time and peak RSS per stage (os.wait4's rusage of
that process alone), so memory that grows with the recording's length shows up here.

    python bench/bench_pipeline.py [--hours 24] [--keep DIR]
"""
import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import time_command  # noqa: E402


def run(label, args, rows, n_samples):
    wall, cpu, rss = time_command("-q", *args)
    rows.append((label, wall, cpu, rss))
    rate = f"{n_samples / wall / 1e6:5.2f} M samples/s" if n_samples else ""
    print(f"  {label:<34} {wall:7.1f} s wall {cpu:7.1f} s CPU  peak RSS {rss:6.0f} MB  {rate}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--keep", type=Path, default=None, help="Work in this folder and keep the files.")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-pipeline-"))
    work.mkdir(parents=True, exist_ok=True)
    n = int(args.hours * 3600 * 100)
    rows = []
    print(f"whole pipeline on {args.hours:g} h of simulated daily activities at 100 Hz ({n:,} samples), in {work}")
    run("simulate calibration", ["simulate", "calibration", "-o", work / "cal", "--seed", 1], rows, 0)
    run("ingest calibration (six-pose)", ["ingest", work / "cal/six-pose/sd", "-o", work / "six.mcap"], rows, 0)
    run("calibrate fit six-pose", ["calibrate", "fit", "--method", "six-pose", work / "six.mcap", "-o",
                                   work / "cal.json"], rows, 0)
    run(f"simulate activities {args.hours:g} h", ["simulate", "activities", "-o", work / "day", "--seed", 1,
                                                  "--duration", args.hours * 3600], rows, n)
    run("ingest (SD log -> raw.mcap)", ["ingest", work / "day/sd", "-o", work / "raw.mcap"], rows, n)
    run("calibrate apply", ["calibrate", "apply", work / "raw.mcap", "--cal", work / "cal.json", "-o",
                            work / "imu.mcap"], rows, n)
    run("fuse (vqf)", ["fuse", work / "imu.mcap", "-o", work / "fused.mcap"], rows, n)
    run("classify predict (headmon-default)", ["classify", "predict", work / "fused.mcap",
                                               "-o", work / "activities.parquet"], rows, n)
    run("report", ["report", work / "raw.mcap", work / "fused.mcap", work / "activities.parquet", "-o",
                   work / "report.html"], rows, n)
    stages = [r for r in rows if not r[0].startswith(("simulate", "ingest calibration", "calibrate fit"))]
    wall = sum(r[1] for r in stages)
    print(f"  {'ingest .. report, total':<34} {wall:7.1f} s wall {sum(r[2] for r in stages):7.1f} s CPU  "
          f"peak RSS {max(r[3] for r in stages):6.0f} MB (largest stage)")
    sizes = {p.name: p.stat().st_size for p in work.iterdir() if p.is_file()}
    print("  files: " + json.dumps({k: f"{v / 1e6:.0f} MB" for k, v in sorted(sizes.items())}))
    if args.keep is None:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
