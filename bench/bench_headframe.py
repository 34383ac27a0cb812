#!/usr/bin/env python3
"""``fuse --head-frame auto`` on simulated sessions worn off: rotation error and per-axis SDs.

    .venv/bin/python bench/bench_headframe.py [--duration 300] [--activities walk] [--uncalibrated]

For each offset (pitch, yaw in deg, ``simulate activities --wear-offset``; one subject, an
ideal device unless ``--uncalibrated``), through the commands a user runs (simulate, ingest,
fuse --head-frame auto and without, stats), prints:

- the estimate's roll/pitch/yaw of the sensor against the head, its confidence and the
  seconds of still and walking data it used;
- its error (deg) against the truth's head frame as held upright and still
  (``headmon.simulate.activities.head_truth(upright=True)``, what auto defines), and the
  yaw error against the offset as worn (pitch against the worn offset differs by the
  simulated head's own pitch while still, printed as ``posture``);
- the largest |SD error| (%) over the six motion axes of stats.parquet's ``all`` scope
  against the truth in those head axes, with the head frame and without it (sensor axes).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

OFFSETS = [(8.0, -7.0), (-5.0, 10.0), (10.0, 5.0), (5.0, -10.0)]


def run(*argv):
    from headmon.cli.main import main
    try:
        main([str(a) for a in argv])
    except SystemExit as e:
        if e.code:
            raise RuntimeError(f"headmon {' '.join(map(str, argv))} exited {e.code}") from None


def one(d: Path, seed, pitch, yaw, args):
    import pyarrow.parquet as pq

    from headmon import quat as Q
    from headmon.mcapio import StageFile
    from headmon.simulate import read_truth
    from headmon.simulate.activities import head_truth
    from headmon.stats.core import N_MOTION, SIGNALS, head_signals

    sim = ["-q", "simulate", "activities", "-o", d / "sim", "--seed", seed, "--subjects", 1, "--activities",
           args.activities, "--duration", args.duration, "--wear-offset", f"{pitch},{yaw}"]
    run(*sim, *([] if args.uncalibrated else ["--ideal"]))
    run("-q", "ingest", d / "sim" / "sd", "-o", d / "raw.mcap")
    run("-q", "fuse", d / "raw.mcap", "-o", d / "auto.fused.mcap", "--head-frame", "auto")
    run("-q", "fuse", d / "raw.mcap", "-o", d / "none.fused.mcap")
    tr, tm = read_truth(d / "sim")
    h = head_truth(tr, tm, upright=True)
    true = head_signals(h["gyro"], tr["accel_world"], h["quat"])[200:].std(axis=0)
    out = {}
    for mode in ("auto", "none"):
        run("-q", "stats", d / f"{mode}.fused.mcap", "-o", d / f"{mode}.stats.parquet")
        rows = {r["signal"]: r for r in pq.read_table(d / f"{mode}.stats.parquet").to_pylist() if r["scope"] == "all"}
        sd = np.array([rows[s]["sd"] for s in SIGNALS])
        rel = 100 * (sd[:N_MOTION] / true[:N_MOTION] - 1)
        out[mode] = (float(np.max(np.abs(rel))), SIGNALS[int(np.argmax(np.abs(rel)))])
    hf = StageFile(d / "auto.fused.mcap").metadata["fusion"]["head_frame"]
    err = float(np.degrees(Q.angle_between(np.asarray(hf["sensor_to_head"])[None], h["sensor_to_head"][None]))[0])
    print(f"{pitch:+5.1f} {yaw:+6.1f} | {hf['roll_deg']:+5.1f} {hf['pitch_deg']:+6.1f} {hf['yaw_deg']:+6.1f} "
          f"{hf['confidence']:>13s} {hf['vertical_from_s']:5g} {hf['forward_from_s']:5g} | {err:5.2f} "
          f"{hf['yaw_deg'] - yaw:+6.2f} {h['posture_rpy_deg'][1]:+6.2f} | {out['auto'][0]:5.2f} ({out['auto'][1]}) "
          f"{out['none'][0]:6.2f} ({out['none'][1]})", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--activities", default="walk")
    ap.add_argument("--uncalibrated", action="store_true", help="the simulated device's errors, not calibrated")
    args = ap.parse_args()
    print(f"simulate activities --activities {args.activities} --duration {args.duration:g} --subjects 1 "
          f"{'(uncalibrated device)' if args.uncalibrated else '--ideal'}; seeds 1..{len(OFFSETS)}")
    print("worn (deg)   | estimate: roll  pitch    yaw    confidence still  walk | err(upright) yaw-err posture "
          "| max |SD err| % auto   none")
    with tempfile.TemporaryDirectory() as tmp:
        for k, (p, y) in enumerate(OFFSETS, start=1):
            d = Path(tmp) / f"s{k}"
            d.mkdir()
            one(d, k, p, y, args)


if __name__ == "__main__":
    main()
