"""`headmon calibrate pair` (issue 23, part 4) on synthetic pairs and bad input: a known rotation
between two sensors on one head comes back, a mirror is named with the axes to negate, and what
cannot be fitted is one line and exit 1. The real two-ear case is in test_pair_eargait.py.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from headmon import quat as Q
from headmon.calibrate.pair import PairResult, fit_pair_rotation, pair_files


def _angle(Ra, Rb):
    return float(np.degrees(np.arccos(np.clip((np.trace(np.asarray(Ra).T @ np.asarray(Rb)) - 1) / 2, -1, 1))))


# --- (c) synthetic pairs: a known rotation comes back ---------------------------------------------

def _head(seconds=30.0, fs=200.0, seed=0):
    """Head motion with known angular rate (sinusoids at 0.2-2 Hz, 10-40 deg/s each, on every
    axis), and the accelerometer of a sensor on it (gravity turned by the orientation, plus
    0.3 m/s^2 of movement)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    w = np.zeros((len(t), 3))
    for i in range(3):
        for f, amp in zip(rng.uniform(0.2, 2.0, 3), rng.uniform(10, 40, 3)):
            w[:, i] += np.radians(amp) * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    q = Q.integrate_gyro(np.array([1.0, 0, 0, 0]), w[:-1], 1 / fs)
    acc = Q.rotate_inverse(q, np.array([0, 0, Q.GRAVITY])) + rng.normal(0, 0.3, (len(t), 3))
    return (t * 1e9).astype(np.int64), w, acc


R_TRUE = Q.to_matrix(Q.from_axis_angle(np.array([1.0, 2.0, 3.0]) / np.sqrt(14), np.radians(30)))


def _pair(seed=1):
    """Sensor A and sensor B (rotated 30 deg about (1, 2, 3) from A) on one head, each with its
    own gyroscope bias and 0.5 deg/s of noise."""
    t, w, acc = _head()
    rng = np.random.default_rng(seed)
    wa = w + np.radians([1.0, -2.0, 0.5]) + rng.normal(0, np.radians(0.5), w.shape)
    wb = w @ R_TRUE.T + np.radians([3.0, 1.0, -1.0]) + rng.normal(0, np.radians(0.5), w.shape)
    return t, wa, wb, acc, acc @ R_TRUE.T + rng.normal(0, 0.05, acc.shape)


def test_a_known_rotation_is_recovered_within_a_tenth_of_a_degree():
    """Measured: 0.035 deg off, the bias difference within 0.01 deg/s. Tolerance 0.1 deg."""
    t, wa, wb, aa, ab = _pair()
    r = fit_pair_rotation(wa, wb, aa, ab, fs=200.0)
    assert r["verdict"] == "rotated" and abs(r["rotation"]["angle_deg"] - 30) < 0.1
    assert _angle(r["rotation"]["matrix"], R_TRUE) < 0.1
    expected = np.array([3.0, 1.0, -1.0]) - R_TRUE @ [1.0, -2.0, 0.5]
    np.testing.assert_allclose(r["bias_difference_dps"], expected, atol=0.05)
    assert min(r["correlation_after"]) > 0.99 and r["residual_share"] < 0.05
    np.testing.assert_allclose(Q.to_matrix(np.array(r["rotation"]["quaternion_wxyz"])), r["rotation"]["matrix"],
                               atol=1e-9)


@pytest.mark.parametrize("accel_signs,gyro_signs,named", [
    ([1, -1, 1], [1, -1, 1], (["y"], ["y"])),       # one axis wrong in --columns for both sensors
    ([1, -1, 1], [-1, 1, -1], (["y"], ["x", "z"])),  # a mirror image (eargait's body frame)
    ([1, 1, 1], [1, 1, -1], ([], ["z"])),            # the gyroscope's z only
])
def test_a_mirror_is_named_with_the_axes_to_negate(accel_signs, gyro_signs, named):
    t, wa, wb, aa, ab = _pair()
    r = fit_pair_rotation(wa, wb * gyro_signs, aa, ab * accel_signs, fs=200.0)
    assert r["verdict"] == "mirrored"
    fb = r["fix"]["B"]
    assert (fb["negate_accel"], fb["negate_gyro"]) == named
    assert _angle(fb["remaining_rotation"]["matrix"], R_TRUE) < 0.1       # the fix leaves the true rotation
    # the gyroscope alone: a reflection of it is named from the rates
    if np.prod(gyro_signs) < 0:
        g = fit_pair_rotation(wa, wb * gyro_signs, fs=200.0)
        assert g["verdict"] == "mirrored" and g["fix"]["B"]["negate_gyro"] == named[1]
        assert g["reflection"]["residual_dps"] < 0.2 * g["proper"]["residual_dps"]


def test_different_rates_and_a_clock_offset_through_the_command(run_main, tmp_path, same_output):
    """A at 100 Hz, B at 50 Hz between A's samples, B's stamps 30 ms early: A is interpolated
    at B's times (the lower rate), the offset found (measured 29.4 ms) and shifted, the
    rotation within 0.1 deg. The command with no options writes what pair_files
    writes with default parameters."""
    from headmon.mcapio import StageWriter

    t, wa, wb, aa, ab = _pair()
    t = t + 1_765_000_000_000_000_000
    for name, sl, shift in (("a", slice(0, None, 2), 0), ("b", slice(1, None, 4), -30_000_000)):
        w_, a_ = (wa, aa) if name == "a" else (wb, ab)
        n = len(t[sl])
        with StageWriter(tmp_path / f"{name}.mcap", command="test") as w:
            w.write("/imu", "Imu", t[sl] + shift, sample_index=np.arange(n, dtype=np.uint32), accel=a_[sl],
                    gyro=w_[sl], mag=np.full((n, 3), np.nan))
            w.add_metadata("device", {"device_id": f"SIM-{name}", "sample_rate_hz": 100.0 if name == "a" else 50.0})
    r = run_main("calibrate", "pair", tmp_path / "a.mcap", tmp_path / "b.mcap", "-o", tmp_path / "cli.json")
    assert r.code == 0, r.output
    assert "rotated by 30.0 deg" in r.out and "time offset: B's rates lead A's by 0.029 s" in r.out, r.out
    p = json.loads((tmp_path / "cli.json").read_text())
    assert p["common"]["grid"] == "B" and p["common"]["interpolated"] == "A" and p["common"]["rate_hz"] == 50.0
    assert abs(p["time_offset"]["offset_s"] + 0.030) < 0.002 and p["time_offset"]["applied"]
    assert _angle(p["rotation"]["matrix"], R_TRUE) < 0.1
    with pytest.warns(UserWarning, match="lead A's by 0.029 s"):
        res = pair_files(tmp_path / "a.mcap", tmp_path / "b.mcap", tmp_path / "lib.json")
    same_output(tmp_path / "cli.json", tmp_path / "lib.json")
    # the typed result: its fields are the document's figures, as_dict the document as written
    assert isinstance(res, PairResult)
    assert res.as_dict() == json.loads((tmp_path / "lib.json").read_text())
    assert res.as_dict()["format"] == "headmon-pair" and res.as_dict()["version"] == 1
    assert (res.a, res.b) == (str(tmp_path / "a.mcap"), str(tmp_path / "b.mcap"))
    assert (res.device_a, res.device_b) == ("SIM-a", "SIM-b")
    assert res.verdict == "rotated" and res.fix is None and _angle(res.rotation["matrix"], R_TRUE) < 0.1
    assert res.common["grid"] == "B" and res.time_offset["applied"] and res.rate_rms_dps > 10
    assert res.residual_share == pytest.approx(res.residual_dps / res.rate_rms_dps)
    assert 20 <= res.samples_used <= res.common["samples"] and res.seconds_used == pytest.approx(res.samples_used / 50)
    assert res.accel is not None and res.accel["residual_m_s2"] < 0.5 and res.params["same_frame_deg"] == 5.0
    assert len(res.notes) == 1 and "lead A's by 0.029 s" in res.notes[0]


def test_the_typed_pair_result_of_a_mirror_names_the_fix_on_each_side(tmp_path):
    """B recorded with its y axis negated in both sensors: pair_files' PairResult says mirrored,
    with B's fix (accelerometer y and gyroscope y) in words, and the document it wrote."""
    t, wa, wb, aa, ab = _pair()
    a = _write(tmp_path / "a.mcap", t, wa, aa)
    b = _write(tmp_path / "b.mcap", t, wb * [1, -1, 1], ab * [1, -1, 1])
    res = pair_files(a, b, tmp_path / "pair.json")
    assert res.verdict == "mirrored" and res.as_dict() == json.loads((tmp_path / "pair.json").read_text())
    assert res.fix is not None and set(res.fix) == {"A", "B"}
    fb = res.fix["B"]
    assert (fb["negate_accel"], fb["negate_gyro"]) == (["y"], ["y"])
    assert fb["words"] == "accelerometer y and gyroscope y" and fb["columns"] is None   # no CSV column mapping
    assert _angle(fb["remaining_rotation"]["matrix"], R_TRUE) < 0.1
    assert res.accel is not None and res.accel["residual_m_s2"] < res.accel["residual_as_recorded_m_s2"]
    assert (res.device_a, res.device_b) == ("a", "b") and res.time_offset["larger_than_a_sample"] is False
    assert abs(res.time_offset["offset_s"]) < res.time_offset["step_s"] and res.notes == []   # one clock


def test_two_heads_are_no_fit_and_say_so(run_main, tmp_path):
    t, wa, _, aa, _ = _pair()
    _, w2, a2 = _head(seed=7)                                   # another head's motion
    r = run_main("calibrate", "pair", _write(tmp_path / "a.mcap", t, wa, aa), _write(tmp_path / "b.mcap", t, w2, a2))
    assert r.code == 0 and "verdict: NO FIT" in r.out and "Warning: NO FIT" in r.err, r.output


# --- (d) bad input: one line, exit 1 ------------------------------------------------------------

def _write(path, t, w, a):
    from headmon.mcapio import StageWriter
    n = len(t)
    with StageWriter(path, command="test") as wr:
        wr.write("/imu", "Imu", t, sample_index=np.arange(n, dtype=np.uint32), accel=a, gyro=w,
                 mag=np.full((n, 3), np.nan))
        wr.add_metadata("device", {"device_id": path.stem, "sample_rate_hz": 200.0})
    return path


def _one_line_error(r, *words):
    assert r.code == 1, r.output
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), r.err
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_bad_input_is_one_line_and_exit_1(run_main, tmp_path):
    t, wa, wb, aa, ab = _pair()
    a = _write(tmp_path / "a.mcap", t, wa, aa)
    late = _write(tmp_path / "late.mcap", t + 100_000_000_000, wb, ab)
    _one_line_error(run_main("calibrate", "pair", a, late), "no common time", "--start-time")
    still = _write(tmp_path / "still.mcap", t, np.radians(np.random.default_rng(0).normal(0, 0.3, wb.shape)),
                   np.tile([0, 0, Q.GRAVITY], (len(t), 1)))
    _one_line_error(run_main("calibrate", "pair", _write(tmp_path / "still_a.mcap", t, np.zeros_like(wa), aa),
                             still), "too little rotation", "record 10 s or more")
    yaw = wa * [0, 0, 1]                                                     # turned about z only
    _one_line_error(run_main("calibrate", "pair", _write(tmp_path / "ya.mcap", t, yaw, aa),
                             _write(tmp_path / "yb.mcap", t, yaw @ R_TRUE.T, ab)), "about one axis only")
    from headmon.mcapio import StageWriter
    with StageWriter(tmp_path / "events.mcap", command="test") as w:
        w.write("/orientation", "Orientation", t[:10], sample_index=np.arange(10, dtype=np.uint32),
                orientation=np.tile([1.0, 0, 0, 0], (10, 1)), gyro_bias=np.zeros((10, 3)),
                flags=np.zeros(10, np.uint8))
    _one_line_error(run_main("calibrate", "pair", a, tmp_path / "events.mcap"), "no /imu topic")
    _one_line_error(run_main("calibrate", "pair", a, tmp_path / "missing.mcap"), "missing.mcap")
    # a short overlap with motion is a warning, not an error
    short = _write(tmp_path / "short.mcap", t[:1200], wb[:1200], ab[:1200])
    r = run_main("calibrate", "pair", a, short)
    assert r.code == 0 and "Warning: " in r.err and "s of common time with motion (>= 10 s recommended)" in r.err, r.output


def test_the_fix_is_given_in_the_recorded_column_names_through_the_mount():
    from headmon.calibrate.pair import columns_fix
    dev = {"columns": {"time": {"column": "t", "unit": "s"},
                       **{f"gyro_{a}": {"column": f"g{a}", "unit": "deg/s"} for a in "xyz"},
                       **{f"accel_{a}": {"column": f"a{a}", "unit": "g", **({"negated": True} if a == "z" else {})}
                          for a in "xyz"}},
           "mount": {"matrix_sensor_to_flu": [[0, -1, 0], [1, 0, 0], [0, 0, 1]]}}   # imu x = -col y, imu y = col x
    assert columns_fix(dev, {"accel": ["x"], "gyro": ["y", "z"]}) == "time=t@s,accel=ax;-ay;-az@g,gyro=-gx;gy;-gz@deg/s"
    assert columns_fix(dev, {"accel": ["z"]}) == "time=t@s,accel=ax;ay;az@g,gyro=gx;gy;gz@deg/s"
    dev["mount"]["matrix_sensor_to_flu"] = Q.to_matrix(Q.from_axis_angle(np.array([0, 0, 1.0]), 0.3)).tolist()
    assert columns_fix(dev, {"accel": ["x"]}) is None                    # no single column is /imu x
    assert columns_fix({}, {"accel": ["x"]}) is None                     # an SD log: no columns


def test_the_summary_prints_a_figure_that_is_none_as_a_nan_printed():
    """The PairResult holds the document as written, where a non-finite figure is None (no
    realistic pair gives one: the fit needs 20 finite turning samples); the summary prints it
    as the dict with NaN printed before the typed result, 'nan', instead of failing on None."""
    import dataclasses

    from headmon.cli.calibrate import _pair_lines
    from headmon.jsonvalues import jsonable
    t, wa, wb, aa, ab = _pair()
    fit = fit_pair_rotation(wa, wb, aa, ab, fs=200.0)
    doc = {"a": "a.mcap", "b": "b.mcap", "device_a": None, "device_b": None,
           "common": {"overlap_s": 30.0, "samples": 6000, "rate_hz": 200.0, "interpolated": "B"},
           "time_offset": {"offset_s": None}, **fit}
    r = PairResult.from_record(jsonable(doc))
    lines = _pair_lines(r)
    assert "nan" not in "\n".join(lines) and r.residual_dps is not None and r.accel is not None

    def spoilt(bad):
        assert r.accel is not None
        return dataclasses.replace(r, residual_dps=bad, rate_rms_dps=bad, residual_share=bad, seconds_used=bad,
                                   weakest_rate_spread_dps=bad, reflection=dict(r.reflection, residual_dps=bad),
                                   accel=dict(r.accel, residual_m_s2=bad, residual_as_recorded_m_s2=bad))
    none, nan = _pair_lines(spoilt(None)), _pair_lines(spoilt(float("nan")))
    assert none == nan and len(none) == len(lines)
    text = "\n".join(none)
    assert "angular-rate residual: nan deg/s RMS, nan % of the rate RMS (nan deg/s); best reflection nan deg/s" \
        in text, text
    assert "samples with rotation (nan s) used" in text and "0.5 s averages): nan m/s^2 RMS (as recorded nan)" in text
    no_fit = _pair_lines(dataclasses.replace(spoilt(None), verdict="no fit"))
    assert no_fit[-1].startswith("verdict: NO FIT: the rates disagree (nan % of their RMS left")
