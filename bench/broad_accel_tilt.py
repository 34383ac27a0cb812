#!/usr/bin/env python3
"""Accelerometer-only tilt (headmon.fuse.tilt, ``fuse`` on a recording without a gyroscope) on
the BROAD trials: inclination RMSE in degrees over the movement samples, the gyroscope and
magnetometer ignored, scored as BROAD's evaluation code does (headmon.fuse.evaluate; the
heading is not observed, so only the inclination means anything).

Each trial goes through the command users run: its accelerometer written to an /imu MCAP with
no gyroscope or magnetometer (``device.has_gyro`` false), ``headmon fuse`` on it with each
setting's options, the written /orientation scored.

    .venv/bin/python bench/broad_accel_tilt.py

The figures are in pipeline/fuse/ACCURACY.md ("Accelerometer only").
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "broad"
SETTINGS = {"defaults (thesis FIR, 6 Hz, causal)": (),
            "--fir-order 600 --fir-cutoff-hz 0.8 --fir-mode zero_phase": ("--fir-order", "600", "--fir-cutoff-hz",
                                                                          "0.8", "--fir-mode", "zero_phase")}


def _accel_only_mcap(path: Path, d: dict) -> Path:
    """Trial ``d``'s accelerometer as an /imu MCAP of a device without gyroscope or magnetometer."""
    from headmon.mcapio import StageWriter

    n = len(d["acc"])
    t = 1_000_000_000 + (np.arange(n) / d["rate_hz"] * 1e9).astype(np.int64)
    nan = np.full((n, 3), np.nan)
    with StageWriter(path, command="bench/broad_accel_tilt.py") as w:
        w.write("/imu", "Imu", t, sample_index=np.arange(n, dtype=np.uint32), accel=d["acc"], gyro=nan, mag=nan)
        w.add_metadata("device", {"device_id": "BROAD", "sample_rate_hz": d["rate_hz"], "has_gyro": False,
                                  "has_mag": False})
    return path


def main():
    import tempfile
    import warnings

    from headmon.cli.main import main as headmon
    from headmon.fuse.evaluate import broad_rmse, load_broad
    from headmon.mcapio import StageFile

    trials = [load_broad(p) for p in sorted(DATA.glob("*.mat"))]
    print("| accelerometer-only tilt | " + " | ".join(t["name"][:2] for t in trials) + " | mean |")
    print("|---" * (len(trials) + 2) + "|")
    with tempfile.TemporaryDirectory() as tmp:
        srcs = [_accel_only_mcap(Path(tmp) / f"{k}.mcap", d) for k, d in enumerate(trials)]
        for label, opts in SETTINGS.items():
            incl = []
            for src, d in zip(srcs, trials):
                dst = src.with_suffix(".fused.mcap")
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")   # the accelerometer-only warning, every time
                    headmon(["-q", "fuse", str(src), "-o", str(dst), *opts])   # exits non-zero on an error
                f = StageFile(dst)
                assert f.metadata["fusion"]["method"] == "accel-tilt", f.metadata["fusion"]["method"]
                q = np.asarray(f.read("/orientation")["orientation"], float)
                incl.append(broad_rmse(q, d["opt_quat"], d["movement"], six_axis=True)["inclination_rmse_deg"])
            print(f"| {label} | " + " | ".join(f"{v:.2f}" for v in incl) + f" | {np.mean(incl):.2f} |")


if __name__ == "__main__":
    main()
