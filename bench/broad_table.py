#!/usr/bin/env python3
"""Make the accuracy table of pipeline/fuse/ACCURACY.md: every fuse method on the BROAD trials.

    .venv/bin/python bench/broad_table.py            # print the markdown table
    .venv/bin/python bench/broad_table.py --write    # also rewrite pipeline/fuse/ACCURACY.md's table

Scored as BROAD's own evaluation code does (headmon.fuse.evaluate): total / heading /
inclination RMSE in degrees over the movement samples; 6-axis after removing one constant
heading offset. "vqf package" is `vqf.VQF` (online, default parameters) run here on the same
samples, the reference the default method must match (+0.1 deg).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "broad"
DOC = ROOT / "pipeline" / "fuse" / "ACCURACY.md"
BEGIN, END = "<!-- broad-table:begin -->", "<!-- broad-table:end -->"


def rows():
    from vqf import VQF

    from headmon.fuse.core import FuseParams, fuse
    from headmon.fuse.evaluate import broad_rmse, load_broad

    configs = [
        ("vqf package (online, 9-axis)", None, False),
        ("**default** (`vqf`, 9-axis)", FuseParams(), False),
        ("`vqf --no-mag` (6-axis)", FuseParams(use_mag=False), True),
        ("`vqf --offline` (9-axis)", FuseParams(offline=True), False),
        ("`vqf --offline --no-mag`", FuseParams(offline=True, use_mag=False), True),
        ("`kalman` (9-axis)", FuseParams(method="kalman"), False),
        ("`kalman --no-mag`", FuseParams(method="kalman", use_mag=False), True),
        ("`complementary` (9-axis)", FuseParams(method="complementary"), False),
        ("`complementary --no-mag`", FuseParams(method="complementary", use_mag=False), True),
    ]
    trials = sorted(DATA.glob("*.mat"))
    if not trials:
        sys.exit(f"no BROAD trials in {DATA}")
    table = {}
    for path in trials:
        d = load_broad(path)
        t = np.round(np.arange(len(d["gyr"])) * 1e9 / d["rate_hz"]).astype(np.int64)
        for label, p, six in configs:
            t0 = time.perf_counter()
            if p is None:
                q = VQF(1.0 / d["rate_hz"]).updateBatch(d["gyr"], d["acc"], d["mag"])["quat9D"]
            else:
                q = fuse(t, d["gyr"], d["acc"], d["mag"], rate_hz=d["rate_hz"], params=p).orientation
            r = broad_rmse(q, d["opt_quat"], d["movement"], six_axis=six)
            table.setdefault(label, {})[path.stem[:2]] = r
            print(f"{path.stem[:2]} {label}: {r['total_rmse_deg']:.2f} ({time.perf_counter() - t0:.2f} s)",
                  file=sys.stderr)
    return [p.stem for p in trials], table


def markdown(names, table):
    ids = [n[:2] for n in names]
    head = "| method | " + " | ".join(f"{i} total / head / incl" for i in ids) + " | mean total |"
    sep = "|---|" + "---|" * (len(ids) + 1)
    lines = [head, sep]
    for label, per in table.items():
        cells = [f"{per[i]['total_rmse_deg']:.2f} / {per[i]['heading_rmse_deg']:.2f} / "
                 f"{per[i]['inclination_rmse_deg']:.2f}" for i in ids]
        mean = np.mean([per[i]["total_rmse_deg"] for i in ids])
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {mean:.2f} |")
    lines.append("")
    lines.append("Trials: " + ", ".join(names) + ". RMSE in degrees.")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help=f"rewrite the table in {DOC.relative_to(ROOT)}")
    a = ap.parse_args()
    names, table = rows()
    md = markdown(names, table)
    print(md)
    if a.write:
        text = DOC.read_text()
        i, j = text.index(BEGIN) + len(BEGIN), text.index(END)
        DOC.write_text(text[:i] + "\n" + md + "\n" + text[j:])
        print(f"wrote {DOC}", file=sys.stderr)


if __name__ == "__main__":
    main()
