"""The Ferraris method against the imucal library's own result on its real example session.

imucal's snapshot ``example_cal_reference.json`` (upstream tests/snapshots/example_cal.json) is
what imucal's regression test computes from ``annotated_session.csv`` (raw counts, 204.8 Hz,
gravity 9.81, expected angle -360; see imucal tests/test_calibration_calculation.py). It is
*not* computed from ``example_ferraris_session.csv`` (102.4 Hz, m/s^2 and deg/s, a different
recording already in physical units: its Ferraris matrices are near identity while the
reference's K_a is ~208 counts per m/s^2), so that file is used to check the automatic
detection of the sections against imucal's hand-made section list instead.
"""
import csv
import json

import numpy as np
import pytest

from headmon.calibrate import (apply_calibration, detect_ferraris_regions, ferraris,
                               ferraris_from_regions, from_imucal, to_imucal)
from headmon.calibrate.accel import FERRARIS_SECTIONS

DEG = np.pi / 180


@pytest.fixture(scope="module")
def annotated(real_data):
    with open(real_data / "imucal" / "annotated_session.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    reg = {}
    for part in FERRARIS_SECTIONS:
        sel = [r for r in rows if r["part"] == part]
        acc = np.array([[float(r[c]) for c in ("acc_x", "acc_y", "acc_z")] for r in sel])
        gyr = np.array([[float(r[c]) for c in ("gyr_x", "gyr_y", "gyr_z")] for r in sel])
        reg[part] = (acc, gyr)
    return reg


@pytest.fixture(scope="module")
def reference(real_data):
    return json.loads((real_data / "imucal" / "example_cal_reference.json").read_text())


def test_matches_imucal_reference(annotated, reference):
    pa, pg = ferraris_from_regions(annotated, 204.8, gravity=9.81, rotation_deg=-360)
    for k, v in {**pa, **pg}.items():
        if k in reference:
            # same equations in the same order: equal to float rounding (rtol 1e-9)
            np.testing.assert_allclose(v, np.array(reference[k]), rtol=1e-9, atol=1e-12, err_msg=k)


def test_imported_reference_calibrates_like_imucal(annotated, reference):
    """Import the counts-based reference for a device with given sensitivities; applying it to
    that device's SI readings equals imucal's formula applied to the counts."""
    sa = np.array([0.0047, 0.0048, 0.0046])       # m/s^2 per count (any device)
    sg = np.array([0.0011, 0.0010, 0.0012])       # rad/s per count
    cal = from_imucal(reference, device_id="DEV", accel_sens=sa, gyro_sens=sg)
    acc_c = np.vstack([annotated[s][0] for s in FERRARIS_SECTIONS])
    gyr_c = np.vstack([annotated[s][1] for s in FERRARIS_SECTIONS])
    a, g, _ = apply_calibration(acc_c * sa, gyr_c * sg, None, cal)
    # imucal (FerrarisCalibrationInfo.calibrate), written out independently
    K_a, R_a, b_a = (np.array(reference[k]) for k in ("K_a", "R_a", "b_a"))
    K_g, R_g, K_ga, b_g = (np.array(reference[k]) for k in ("K_g", "R_g", "K_ga", "b_g"))
    acc_ref = (np.linalg.inv(R_a) @ np.linalg.inv(K_a) @ (acc_c - b_a).T).T
    gyr_ref = (np.linalg.inv(R_g) @ np.linalg.inv(K_g) @ (gyr_c - (K_ga @ acc_ref.T).T - b_g).T).T
    np.testing.assert_allclose(a, acc_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(g, gyr_ref * DEG, rtol=1e-9, atol=1e-11)
    # at rest the calibrated norm is about g
    assert abs(np.median(np.linalg.norm(a, axis=1)) - 9.81) < 0.1


def test_imucal_export_import_round_trip(annotated, reference):
    cal = from_imucal(reference, accel_sens=np.full(3, 0.005), gyro_sens=np.full(3, 0.001))
    back = from_imucal(to_imucal(cal))
    for s in ("accel", "gyro"):
        np.testing.assert_allclose(back.sensors[s].matrix, cal.sensors[s].matrix, rtol=1e-12)
        np.testing.assert_allclose(back.sensors[s].bias, cal.sensors[s].bias, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.sensors["gyro"].g_sensitivity, cal.sensors["gyro"].g_sensitivity, rtol=1e-12)
    d = to_imucal(cal)
    assert d["cal_type"] == "Ferraris" and d["_format_version"] == "2.0"
    # K diagonal, rows of R unit length (the Ferraris decomposition)
    assert np.allclose(np.linalg.norm(np.array(d["R_a"]), axis=1), 1)


def test_counts_import_needs_sensitivities(reference):
    from headmon.errors import ConfigError
    with pytest.raises(ConfigError, match="sensitivities"):
        from_imucal(reference)


def test_example_session_sections_found_automatically(real_data):
    d = np.loadtxt(real_data / "imucal" / "example_ferraris_session.csv", delimiter=",", skiprows=1)
    acc, gyr = d[:, 4:7], d[:, 1:4] * DEG
    fs = 102.4
    listed = json.loads((real_data / "imucal" / "example_ferraris_session_list.json").read_text())
    found, _ = detect_ferraris_regions(acc, gyr, fs)
    for k in FERRARIS_SECTIONS:
        a, b = found[k]
        la, lb = listed[k]["start"], listed[k]["end"]
        if k.endswith("_rot"):
            # the automatic turn covers imucal's hand-made section
            overlap = max(0, min(b, lb) - max(a, la))
            assert overlap >= 0.9 * (lb - la), (k, found[k], (la, lb))
        else:
            # a still period in the same pose (the longest; the session has several z-up ones)
            assert np.allclose(acc[a:b].mean(0), acc[la:lb].mean(0), atol=0.05), k
            assert b - a >= 0.9 * (lb - la)
    auto_a, auto_g = ferraris(acc, gyr, fs, rotation_rad=-2 * np.pi, local_bias=False)
    man_a, man_g = ferraris(acc, gyr, fs, {k: (v["start"], v["end"]) for k, v in listed.items()},
                            rotation_rad=-2 * np.pi, local_bias=False)
    # same calibration within 0.1 % (gains), 0.01 m/s^2 and 0.05 deg/s (biases)
    assert np.allclose(np.diag(auto_a.matrix), np.diag(man_a.matrix), rtol=1e-3)
    assert np.allclose(auto_a.bias, man_a.bias, atol=0.01)
    assert np.allclose(np.diag(auto_g.matrix), np.diag(man_g.matrix), rtol=2e-3)
    assert np.allclose(auto_g.bias, man_g.bias, atol=0.05 * DEG)
    # the imucal convention: the example's turns are clockwise (negative), the measured sign agrees
    signed_a, signed_g = ferraris(acc, gyr, fs, local_bias=False)
    assert np.allclose(signed_g.matrix, auto_g.matrix)


def test_reference_is_not_from_the_102hz_session(real_data, reference):
    """Documents the provenance finding above (so nobody 'fixes' the test to that file)."""
    d = np.loadtxt(real_data / "imucal" / "example_ferraris_session.csv", delimiter=",", skiprows=1)
    a, _ = ferraris(d[:, 4:7], d[:, 1:4] * DEG, 102.4, rotation_rad=-2 * np.pi, local_bias=False)
    K_a = np.array(reference["K_a"])
    assert np.all(np.diag(K_a) > 100)            # counts per m/s^2
    assert np.allclose(np.diag(a.matrix), 1, atol=0.05)
