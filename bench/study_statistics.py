#!/usr/bin/env python3
"""What the study report's statistics change, on a study's dataset: over subjects, the t-based
CI of each key measure's mean paired change against the percentile bootstrap the report used
to show, and Hedges' g_z against the uncorrected d_z; per subject, the moving-block bootstrap
CI of the change in a per-window measure against one resampling single windows.

    python bench/study_statistics.py OUT [--scope all] [--signal angvel_x] [--window-measure gyro_rms_h]

Prints one line per figure (headmon.study.statistics has the formulas and references).
"""
from __future__ import annotations

import argparse

import numpy as np

from headmon.study import statistics as S
from headmon.study.query import connect
from headmon.study.report import _windows, phases


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--scope", default="all")
    ap.add_argument("--signal", default="angvel_x")
    ap.add_argument("--window-measure", default="gyro_rms_h")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    con = connect(a.out)
    recs = [dict(zip(("subject", "session", "condition", "recording", "date"), r)) for r in con.execute(
        "SELECT subject, session, coalesce(condition, ''), recording, coalesce(date, '') FROM recordings "
        "WHERE status <> 'failed'").fetchall()]
    plan = {}
    for r in recs:
        plan.setdefault(r["subject"], []).append(r)
    plan = {s: phases(v)[1] for s, v in plan.items()}
    plan = {s: (ph[0][1], ph[-1][1]) for s, ph in plan.items() if len(ph) >= 2}
    sd = dict(((r, ), v) for r, v in con.execute(
        "SELECT recording, sd FROM stats WHERE scope = ? AND signal = ?", [a.scope, a.signal]).fetchall())
    first = np.array([np.mean([sd[(r,)] for r in ids[0] if (r,) in sd]) for ids in plan.values()])
    last = np.array([np.mean([sd[(r,)] for r in ids[1] if (r,) in sd]) for ids in plan.values()])
    rng = np.random.default_rng(a.seed)
    p = S.paired(first, last)
    d = last - first
    boot = d[rng.integers(0, len(d), (S.BOOTSTRAP, len(d)))].mean(axis=1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    print(f"over subjects, {a.scope} {a.signal} sd: n = {p['n']}, mean change {p['change']:.3g}")
    print(f"  t-based 95% CI {p['ci_low']:.3g} to {p['ci_high']:.3g} (width {p['ci_high'] - p['ci_low']:.3g}); "
          f"percentile bootstrap {lo:.3g} to {hi:.3g} (width {hi - lo:.3g}): the t interval is "
          f"{(p['ci_high'] - p['ci_low']) / (hi - lo):.2f} x as wide")
    print(f"  d_z {p['d_z']:.3g}, Hedges' g_z {p['g_z']:.3g} (J = {S.hedges_j(p['n'] - 1):.3f})")
    w = _windows(con, [a.window_measure])
    ratios = []
    for s, (ids_a, ids_b) in sorted(plan.items()):
        labels = sorted({lab for (rid, lab) in w if rid in ids_a + ids_b and lab is not None})
        for lab in labels:
            xa = [w[(r, lab)][:, 0] for r in ids_a if (r, lab) in w]
            xb = [w[(r, lab)][:, 0] for r in ids_b if (r, lab) in w]
            if not xa or not xb:
                continue
            xa, xb = np.concatenate(xa), np.concatenate(xb)
            mlo, mhi, bl = S.block_bootstrap_diff(xa, xb, rng)
            if not np.isfinite(mlo):
                print(f"  {s} {lab}: {len(xa)} / {len(xb)} windows, block {bl}: too few for a moving-block CI")
                continue
            ia = xa[rng.integers(0, len(xa), (S.BOOTSTRAP, len(xa)))].mean(axis=1)
            ib = xb[rng.integers(0, len(xb), (S.BOOTSTRAP, len(xb)))].mean(axis=1)
            ilo, ihi = np.quantile(ib - ia, [0.025, 0.975])
            ratios.append((mhi - mlo) / (ihi - ilo))
            print(f"  {s} {lab} {a.window_measure}: {len(xa)} / {len(xb)} windows, block {bl}: moving-block CI "
                  f"{ratios[-1]:.2f} x as wide as the single-window one")
    if ratios:
        print(f"per subject: moving-block / single-window CI width, median {np.median(ratios):.2f} "
              f"over {len(ratios)} subject-activity pairs")


if __name__ == "__main__":
    main()
