"""`headmon calibrate pair`: two sensors on one head (issue 23, part 4).

The real case is the eargait export (tests/data/eargait), both ears of one walk. Its "ear
body frame" (eargait's docs/user_guide/coordinate_systems.rst and the FSF_FBF conversion in
eargait/utils/helper_gaitmap.py) is not a proper frame: the medio-lateral axis points to the
left on the left ear and to the right on the right ear, and the gyroscope signs are chosen so
that one anatomical movement gives one signal on both ears. The README's recipe before this
issue (one --columns for both ears, --mount ear-pa-ml-si) gave the left ear a mirrored
accelerometer (ML) and roll rate, and the right ear a yaw rate of the wrong sign; the
README's corrected recipe is read from the README itself here, so the test follows it.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from headmon.calibrate.pair import PairParams, pair_recordings

EAR_CSV = "aligned_calibrated_earframe_50Hz_walking_data_single_walkingbout.csv"
OLD_COLUMNS = "time=n_samples@samples,accel=acc_pa;acc_ml;acc_si@m/s^2,gyro=gyr_pa;gyr_ml;gyr_si@deg/s"
# what `calibrate pair` tells B (the right ear) to use after the old recipe: B's accelerometer y
# and gyroscope x, z negated relative to A (the left ear)
OLD_FIX_B = "time=n_samples@samples,accel=acc_pa;-acc_ml;acc_si@m/s^2,gyro=-gyr_pa;gyr_ml;-gyr_si@deg/s"


@pytest.fixture
def ear(real_data):
    return real_data / "eargait" / EAR_CSV


def _ingest(run_main, ear, columns, side, out, *extra):
    code, _, err = run_main("ingest", ear, "--columns", columns, "--rate", "50", "--where", f"side={side}",
                            "--mount", "ear-pa-ml-si", "--device-id", f"EAR-{side}", *extra, "-o", out)
    assert code == 0, err
    return out


# --- (a) the old recipe: the mirror is found and named -------------------------------------------

def test_the_old_eargait_recipe_is_reported_mirrored_with_the_columns_to_use(run_main, ear, tmp_path):
    # (ingest's own gyroscope consistency test refuses these mirrored columns: --trust-units keeps them,
    # with a warning, so that `calibrate pair` can be shown to find the same)
    code, _, err = run_main("ingest", ear, "--columns", OLD_COLUMNS, "--rate", "50", "--split-by", "side",
                            "--mount", "ear-pa-ml-si", "--trust-units", "-o", tmp_path / "ear_{value}.mcap")
    assert code == 0 and "mirrored axis set" in err, err
    left, right = tmp_path / "ear_left.mcap", tmp_path / "ear_right.mcap"
    r = run_main("calibrate", "pair", left, right, "-o", tmp_path / "pair.json")
    assert r.code == 0, r.output                     # a mirror is a finding, not an error
    assert "verdict: MIRRORED: negate B's accelerometer y and gyroscope x, z in --columns: " + OLD_FIX_B in r.out
    warn = [ln for ln in r.err.splitlines() if ln.startswith("Warning: MIRRORED")]
    assert len(warn) == 1 and f"--columns '{OLD_FIX_B}' (B)" in warn[0], r.err
    p = json.loads((tmp_path / "pair.json").read_text())
    assert p["verdict"] == "mirrored" and p["fix"]["B"]["columns"] == OLD_FIX_B
    assert p["fix"]["B"]["negate_accel"] == ["y"] and p["fix"]["B"]["negate_gyro"] == ["x", "z"]
    # the gyroscopes alone fit a rotation (180 deg about y) as well as after the fix; the
    # accelerometers say that is no rotation (gravity is down on both), so only both together
    # show the mirror
    assert p["proper"]["rotation"]["angle_deg"] > 170
    assert p["accel"]["residual_as_recorded_m_s2"] > 15 > 1 > p["accel"]["residual_m_s2"]
    assert np.all(np.array(p["correlation_before"]) * [1, -1, 1] < -0.95)   # x, z anti-correlated
    # the same with the ears' 34 ms clock offset left in (the accelerometers are compared as
    # 0.5 s averages, which the offset hardly changes)
    r = run_main("calibrate", "pair", left, right, "--no-align-time", "-o", tmp_path / "pair0.json")
    p0 = json.loads((tmp_path / "pair0.json").read_text())
    assert r.code == 0 and p0["verdict"] == "mirrored" and p0["fix"]["B"]["columns"] == OLD_FIX_B, r.output
    # the fix it names, applied: the pair is one head (both ears now in the left ear's mirror
    # image, where the ears' 9 deg heading difference turns about -z; the README's recipe,
    # right-handed on both ears, gives +z)
    _ingest(run_main, ear, OLD_FIX_B, "right", tmp_path / "fixed.mcap", "--trust-units")
    r = run_main("calibrate", "pair", left, tmp_path / "fixed.mcap")
    assert r.code == 0 and "verdict: rotated by 9.1 deg about -z" in r.out, r.output


# --- (b) the README's corrected recipe: both ears give one head motion ---------------------------

def test_the_readme_eargait_recipe_gives_both_ears_one_head_motion(run_main, ear, tmp_path, eargait_columns):
    """Measured: rate correlation x, y, z +0.980, +0.985, +0.999 (after the 34 ms clock offset
    between the ears that the command finds and shifts; with the stamps as they are 0.94,
    0.81, 0.994: the pitch rate's step-frequency content is out of step), residual 3.1 deg/s
    (5.9 % of the rate RMS; the best reflection leaves 18.5), rotation 9.1 deg about the
    vertical with its tilt part 0.6 deg. The ears' headings differ by 9 deg: eargait aligned
    each ear to gravity only, so their vertical axes agree and their forward axes need not.
    Tolerances: correlation > 0.95 (the issue's target), rotation < 12 deg, tilt < 1.5 deg."""
    LEFT, RIGHT = eargait_columns
    left = _ingest(run_main, ear, LEFT, "left", tmp_path / "left.mcap")
    right = _ingest(run_main, ear, RIGHT, "right", tmp_path / "right.mcap")
    r = run_main("calibrate", "pair", left, right, "-o", tmp_path / "pair.json")
    assert r.code == 0 and "MIRRORED" not in r.output, r.output
    p = json.loads((tmp_path / "pair.json").read_text())
    assert p["verdict"] == "rotated" and p["fix"] is None
    assert min(p["correlation_before"]) > 0.95, p["correlation_before"]
    R = np.array(p["rotation"]["matrix"])
    tilt = np.degrees(np.arccos(np.clip(R[2, 2], -1, 1)))        # how far B's z is from A's
    assert p["rotation"]["angle_deg"] < 12 and tilt < 1.5, (p["rotation"], tilt)
    assert p["residual_share"] < 0.1 and p["reflection"]["residual_dps"] > 4 * p["residual_dps"]
    lag = p["time_offset"]
    assert lag["applied"] and lag["larger_than_a_sample"] and -0.04 < lag["offset_s"] < -0.028, lag
    assert "ingest B again with --start-time 33749481" in r.err
    # the clock put right at ingest, as the warning says: the stamps alone then agree
    right2 = _ingest(run_main, ear, RIGHT, "right", tmp_path / "right2.mcap", "--start-time", "33749481")
    r = run_main("calibrate", "pair", left, right2, "--no-align-time", "-o", tmp_path / "pair2.json")
    assert r.code == 0 and "Warning" not in r.err, r.output
    p2 = json.loads((tmp_path / "pair2.json").read_text())
    assert min(p2["correlation_before"]) > 0.95 and not p2["time_offset"]["applied"], p2["correlation_before"]


def test_each_ear_of_the_readme_recipe_is_a_rotation_of_its_own_hearing_aid_sensor(real_data, eargait_columns):
    """Which ear was wrong, from the data: each ear's CSV against the same ear's raw sensor
    (mat_files/normal, 200 Hz, the hearing aid's right-handed frame; the CSV is its walking
    bout 0 at 50 Hz). With the README's columns accelerometer and gyroscope agree on one
    rotation for both ears; with the old ones each ear needs a reflection. (The right ear's
    residual is larger: its sensor clock runs 0.5 % off the CSV's 50 Hz.)"""
    import pandas as pd

    from headmon.classify.tilt import load_eargait
    from headmon.ingest.csvin import parse_columns_option

    d = pd.read_csv(real_data / "eargait" / EAR_CSV)
    M = np.diag([1.0, -1.0, -1.0])                       # --mount ear-pa-ml-si
    LEFT, RIGHT = eargait_columns
    for side, new in (("left", LEFT), ("right", RIGHT)):
        rows = d[d.side == side]
        m = load_eargait(real_data / "eargait", "normal", side)
        sensor = {k: m[k][13000:19000] for k in ("accel", "gyro")}
        sensor["log_time"] = m["t_ns"][13000:19000]
        for columns, verdict in ((OLD_COLUMNS, "mirrored"), (new, "rotated")):
            spec = parse_columns_option(columns, list(d.columns), "ears.csv")
            rec = {"log_time": rows.n_samples.to_numpy(np.int64) * 20_000_000}
            for q, unit in (("accel", 1.0), ("gyro", np.pi / 180)):
                v = np.column_stack([rows[spec[f"{q}_{a}"].column] * spec[f"{q}_{a}"].sign for a in "xyz"]) * unit
                rec[q] = v @ M.T
            with pytest.warns(UserWarning, match="more than a sample") if side == "right" else _nothing():
                _, _, r = pair_recordings(sensor, rec, params=PairParams())
            assert r["verdict"] == verdict, (side, columns, r["verdict"])
            if verdict == "rotated":
                assert r["residual_share"] < (0.05 if side == "left" else 0.25), (side, r["residual_share"])
                assert r["accel"]["residual_m_s2"] < 1.5


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


