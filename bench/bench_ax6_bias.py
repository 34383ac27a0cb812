#!/usr/bin/env python3
"""The gyroscope bias of examples/ax6_day.cwa (no magnetometer) through the commands, against the truth.

    .venv/bin/python bench/bench_ax6_bias.py [--keep DIR]

Remakes the example's simulated session (`headmon simulate activities --seed 5 --subjects 1`,
examples/README.md) for its truth, runs `headmon ingest examples/ax6_day.cwa` and `headmon fuse`
as a user does, and prints what pipeline/fuse/ACCURACY.md ("Uncalibrated gyroscopes") quotes:
the still spans kept and set aside as steady turns, the drift, and the orientation's errors against the truth after the first 5 s
(heading in 6-axis has no reference: its offset at 5 s is taken out; inclination as BROAD splits
it, headmon.quat.heading_inclination_error). The same session with its magnetometer
(`headmon ingest sim/sd` then `headmon fuse`) is printed beside it.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
HEADMON = str(Path(sys.executable).with_name("headmon"))


def run(*args):
    subprocess.run([HEADMON, "-q", *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def score(fused: Path, truth) -> dict:
    """Bias record and errors (deg) of a fused file against the truth (nearest sample in time)."""
    from headmon import quat as Q
    from headmon.mcapio import StageFile

    f = StageFile(fused)
    o = f.read("/orientation")
    t, q = np.asarray(o["log_time"], np.int64), np.asarray(o["orientation"], float)
    tt = np.asarray(truth["t_ns"], np.int64)
    i = np.clip(np.searchsorted(tt, t), 0, len(tt) - 1)
    qt = np.asarray(truth["quat"], float)[i]
    keep = t >= t[0] + 5_000_000_000
    e = Q.canonical(Q.normalize(Q.mul(q, Q.conj(qt))))             # the error in the world frame
    k0 = int(np.argmax(keep))
    psi0 = 2 * np.arctan2(e[k0, 3], e[k0, 0])                     # its heading part at 5 s
    q = Q.mul(Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), -psi0), q)
    _, heading, incl = Q.heading_inclination_error(q, qt)
    gb = f.metadata["fusion"]["gyro_bias"]
    rms = lambda x: float(np.degrees(np.sqrt(np.mean(x[keep] ** 2))))
    return {"spans": gb["still_spans"], "set_aside": gb.get("spans_rejected_as_turns", 0),
            "drift": gb["drift_dps"], "drift_se": gb["drift_se_dps"],
            "heading_rms": rms(heading), "heading_end": float(np.degrees(heading[-1])), "incl_rms": rms(incl)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, help="work in this folder (kept) instead of a temporary one")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        d = a.keep or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        run("simulate", "activities", "-o", d / "sim", "--seed", 5, "--subjects", 1)
        run("ingest", ROOT / "examples" / "ax6_day.cwa", "-o", d / "ax6.raw.mcap")
        run("fuse", d / "ax6.raw.mcap", "-o", d / "ax6.fused.mcap")
        run("ingest", d / "sim" / "sd", "-o", d / "mag.raw.mcap")
        run("fuse", d / "mag.raw.mcap", "-o", d / "mag.fused.mcap")
        from headmon.simulate import read_truth
        tr, _ = read_truth(d / "sim")
        truth = {k: tr[k] for k in ("t_ns", "quat")}
        for name in ("ax6", "mag"):
            s = score(d / f"{name}.fused.mcap", truth)
            what = "examples/ax6_day.cwa (6-axis)" if name == "ax6" else "the same session with its magnetometer"
            print(f"{what}: {s['spans']} still spans kept, {s['set_aside']} set aside as turns; drift "
                  f"{s['drift']:.2f} ± {s['drift_se']:.2f} deg/s; heading error RMS {s['heading_rms']:.1f} deg, at the end "
                  f"{s['heading_end']:.1f} deg; inclination RMS {s['incl_rms']:.2f} deg")


if __name__ == "__main__":
    main()
