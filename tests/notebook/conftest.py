"""One real chain for the notebook API's tests, made once per test session in this process:
a 60 s simulated activity session through ingest, calibrate apply (a hand-written calibration
of its device), fuse, classify, stats (with spectra) and an export; a 2-lap skating session
through ingest, fuse and laps (with its speed file); and a study dataset of those recordings
written by the study's own table writer."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

CAL = {"format": "headmon-calibration", "version": 1, "device_id": "SIM-00000003", "date": "2026-12-01T10:00:00Z",
       "model": "accel_cal = Ma (a - ba)",
       "sensors": {"accel": {"method": "six-pose", "date": "2026-12-01T10:00:00Z", "unit": "m/s^2",
                             "matrix": [[1.01, 0, 0], [0, 0.99, 0], [0, 0, 1.0]], "bias": [0.1, -0.05, 0.02]},
                   "gyro": {"method": "static", "date": "2026-12-01T10:00:00Z", "unit": "rad/s",
                            "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "bias": [0.01, 0.0, -0.01]}}}


@pytest.fixture(scope="session")
def chain(tmp_path_factory, run_main_ok) -> dict:
    """{kind: path} of every stage file and table kind, named as a study's recording folder
    names them (``day/raw.mcap``, ``day/fused.mcap``, ``sk/laps.parquet``, ...); ``study``: OUT."""
    root = tmp_path_factory.mktemp("notebook")
    day, sk = root / "day", root / "sk"
    run_main_ok("-q", "simulate", "activities", "-o", root / "sim-day", "--seed", 3, "--duration", 60, "--subjects", 1)
    run_main_ok("-q", "simulate", "skate", "-o", root / "sim-sk", "--seed", 3, "--laps", 2)
    day.mkdir()
    sk.mkdir()
    (root / "cal.json").write_text(json.dumps(CAL))
    run_main_ok("-q", "ingest", root / "sim-day" / "sd", "-o", day / "raw.mcap")
    run_main_ok("-q", "calibrate", "apply", day / "raw.mcap", "--cal", root / "cal.json", "-o", day / "imu.mcap")
    run_main_ok("-q", "fuse", day / "imu.mcap", "-o", day / "fused.mcap")
    run_main_ok("-q", "classify", "predict", day / "fused.mcap", "-o", day / "activities.parquet")
    run_main_ok("-q", "stats", day / "fused.mcap", "--activities", day / "activities.parquet", "-o",
                day / "stats.parquet", "--spectra", day / "spectra.parquet", "--daily", day / "daily.parquet", "--tz", "UTC")
    run_main_ok("-q", "export", day / "fused.mcap", "--topic", "/orientation", "-o", day / "orientation.parquet")
    run_main_ok("-q", "ingest", root / "sim-sk" / "sd", "-o", sk / "raw.mcap")
    run_main_ok("-q", "fuse", sk / "raw.mcap", "-o", sk / "fused.mcap")
    run_main_ok("-q", "laps", sk / "fused.mcap", "-o", sk / "laps.parquet", "--speed-out", sk / "speed.mcap")

    from headmon.study.sheet import Recording
    from headmon.study.tables import tables_root, write_recording_tables
    out = root / "study"
    for subject, session, condition, d in (("P01", "pre", "pre", day), ("P02", "pre", "pre", day),
                                           ("K01", "s1", "", sk)):
        rec = Recording(subject, session, d, 1, condition=condition)
        write_recording_tables(rec, d, tables_root(out))
    return {"raw": day / "raw.mcap", "imu": day / "imu.mcap", "fused": day / "fused.mcap",
            "activities": day / "activities.parquet", "stats": day / "stats.parquet",
            "spectra": day / "spectra.parquet", "export": day / "orientation.parquet",
            "skate_raw": sk / "raw.mcap", "skate_fused": sk / "fused.mcap", "laps": sk / "laps.parquet",
            "speed": sk / "speed.mcap", "study": out, "root": Path(root)}
