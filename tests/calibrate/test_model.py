"""The calibration model and file: apply, JSON round trip, merging, bad files."""
import json

import numpy as np
import pytest

from headmon.calibrate import Calibration, SensorCalibration, apply_calibration
from headmon.errors import ConfigError, InputError


def _cal(rng):
    M = np.eye(3) + rng.normal(0, 0.02, (3, 3))
    return Calibration(device_id="HM-0001", sensors={
        "accel": SensorCalibration("accel", "six-pose", M, rng.normal(0, 0.1, 3), residuals={"rms_mg": 0.5}),
        "gyro": SensorCalibration("gyro", "turntable", np.eye(3) * 1.01, rng.normal(0, 0.01, 3),
                                  g_sensitivity=rng.normal(0, 1e-4, (3, 3))),
        "mag": SensorCalibration("mag", "mag", np.eye(3) * 0.9, [10.0, -5, 3], extra={"field_uT": 50.0}),
    })


def test_apply_matches_formula_and_chunks_equal_whole():
    rng = np.random.default_rng(0)
    cal = _cal(rng)
    a, g, m = (rng.normal(0, 5, (1000, 3)) for _ in range(3))
    A, G, Mg = apply_calibration(a, g, m, cal)
    ac, gc, mc = cal.sensors["accel"], cal.sensors["gyro"], cal.sensors["mag"]
    np.testing.assert_allclose(A, (ac.matrix @ (a - ac.bias).T).T)
    np.testing.assert_allclose(G, (gc.matrix @ (g - gc.bias - (gc.g_sensitivity @ A.T).T).T).T)
    np.testing.assert_allclose(Mg, (mc.matrix @ (m - mc.bias).T).T)
    parts = [apply_calibration(a[i:i + 137], g[i:i + 137], m[i:i + 137], cal) for i in range(0, 1000, 137)]
    for k, whole in enumerate((A, G, Mg)):
        np.testing.assert_array_equal(np.vstack([p[k] for p in parts]), whole)
    # inputs untouched, missing sensors pass through
    a2, g2, m2 = apply_calibration(a, None, m, Calibration(sensors={"accel": ac}))
    assert g2 is None and np.array_equal(m2, m)


def test_json_round_trip():
    cal = _cal(np.random.default_rng(1))
    d = json.loads(cal.to_json())
    assert d["format"] == "headmon-calibration" and d["version"] == 1
    assert d["method"] == "six-pose+turntable+mag"
    assert d["residuals"]["accel"] == {"rms_mg": 0.5}
    back = Calibration.from_json(cal.to_json())
    for s in ("accel", "gyro", "mag"):
        np.testing.assert_array_equal(back.sensors[s].matrix, cal.sensors[s].matrix)
        np.testing.assert_array_equal(back.sensors[s].bias, cal.sensors[s].bias)
    assert back.sensors["mag"].extra["field_uT"] == 50.0
    assert back.to_json() == cal.to_json()


def test_merge_replaces_only_new_sensors():
    rng = np.random.default_rng(2)
    base = _cal(rng)
    new = Calibration(device_id="HM-0001", sensors={"gyro": SensorCalibration("gyro", "ferraris", np.eye(3), [0, 0, 0])})
    m = base.merged(new)
    assert m.sensors["gyro"].method == "ferraris"
    assert m.sensors["accel"].method == "six-pose" and m.method == "six-pose+ferraris+mag"
    with pytest.raises(ConfigError, match="device 'HM-0002'"):
        base.merged(Calibration(device_id="HM-0002"))


@pytest.mark.parametrize("text,msg", [
    ("not json", "not valid JSON"),
    ('{"format": "other"}', "not a headmon calibration file"),
    ('{"format": "headmon-calibration", "version": 9}', "version 9 is not supported"),
    ('{"cal_type": "Ferraris", "K_a": []}', "imucal calibration file; convert it"),
    ('{"format": "headmon-calibration", "version": 1, "sensors": {"accel": {"matrix": [1, 2]}}}', "malformed"),
])
def test_bad_calibration_files(text, msg):
    with pytest.raises((InputError, ConfigError), match=msg):
        Calibration.from_json(text, "cal.json")
