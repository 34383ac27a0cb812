"""Turntable (eq. 24), magnetometer fit and heading check, noise figures — synthetic data."""
import numpy as np
import pytest

from headmon import quat
from headmon.calibrate import (allan_deviation, compass_heading, heading_check, mag_fit, noise, pearson_kurtosis,
                               turntable)
from headmon.calibrate.noise import allan_readouts
from headmon.errors import DegenerateInput, HeadmonWarning

DEG = np.pi / 180


def _turntable_session(synth, truth, axes="xyz"):
    fs = 100.0
    ws = []
    for ax in axes:
        for f, amp, dur in ((1.0, 38.0, 15.0), (2.0, 35.0, 15.0), (10.0, 90.0, 10.0)):
            t = np.arange(int(dur * fs)) / fs
            w = np.zeros((len(t), 3))
            w["xyz".index(ax)] = 0
            w[:, "xyz".index(ax)] = amp * DEG * np.sin(2 * np.pi * f * t)
            ws.append(w)
            ws.append(np.zeros((300, 3)))
    w = np.vstack(ws)
    rng = np.random.default_rng(5)
    g = w @ np.linalg.inv(truth.Mg).T + truth.bg + rng.normal(0, truth.gyro_noise, w.shape)
    g = np.rint(g / synth.GYRO_LSB) * synth.GYRO_LSB
    return g, w


def test_turntable_recovers_gain_and_bias(synth, truth):
    g, ref = _turntable_session(synth, truth)
    sc = turntable(g, ref)
    assert np.max(np.abs(np.diag(sc.matrix) / np.diag(truth.Mg) - 1)) <= 0.002
    assert np.max(np.abs(np.degrees(sc.bias - truth.bg))) <= 0.05
    np.testing.assert_allclose(sc.matrix, truth.Mg, atol=2e-3)
    # the thesis's eq. (24) offset form
    np.testing.assert_allclose(sc.extra["offset_eq24"], -sc.matrix @ sc.bias)


def test_turntable_unexcited_axis_is_degenerate(synth, truth):
    g, ref = _turntable_session(synth, truth, axes="xy")
    with pytest.raises(DegenerateInput, match="axis z"):
        turntable(g, ref)


def test_turntable_saturated(synth, truth):
    g, ref = _turntable_session(synth, truth)
    fs = np.array([1200, 1200, 60.0]) * DEG
    with pytest.raises(DegenerateInput, match="saturated"):
        turntable(np.clip(g, -fs, fs), ref, full_scale=fs)


def _turn_session(truth, axes_3d=True, seed=0):
    rng = np.random.default_rng(seed)
    fs = 100.0
    n = 6000
    t = np.arange(n) / fs
    if axes_3d:
        rv = np.stack([np.sin(0.21 * t) * 2.5, np.cos(0.13 * t) * 2.0, 0.7 * t], axis=1)
        q = quat.from_rotvec(rv)
    else:
        yaw = np.radians(130) + np.radians(300) * np.sin(2 * np.pi * t / 60)
        q = quat.from_axis_angle(np.array([0, 0, 1.0]), yaw)
    inc = np.radians(truth.inclination_deg)
    m_w = truth.field_uT * np.array([0.0, np.cos(inc), -np.sin(inc)])
    m = quat.rotate_inverse(q, m_w)
    raw = m @ np.linalg.inv(truth.Mm).T + truth.bm + rng.normal(0, truth.mag_noise, (n, 3))
    return raw, m, q


def test_mag_ellipsoid_fit(truth):
    raw, m, _ = _turn_session(truth)
    sc = mag_fit(raw, field_uT=truth.field_uT)
    assert sc.fit_quality["fit"] == "ellipsoid"
    cal = sc.apply(raw)
    # calibrated readings on the sphere within the noise; hard iron within 0.5 uT
    assert np.std(np.linalg.norm(cal, axis=1)) < 0.5
    np.testing.assert_allclose(sc.bias, truth.bm, atol=0.5)
    # the soft-iron matrix is recovered up to a rotation: M^T M equal
    np.testing.assert_allclose(sc.matrix.T @ sc.matrix, truth.Mm.T @ truth.Mm, atol=0.01)


def test_mag_planar_rotation_and_heading(truth):
    raw, m, q = _turn_session(truth, axes_3d=False)
    with pytest.warns(HeadmonWarning, match="one axis only"):
        sc = mag_fit(raw)
    assert sc.fit_quality["fit"] == "planar ellipse"
    assert sc.extra["observed"] == "plane" and sc.extra["unobservable_axis"] == "z"
    # z is not observable: kept nominal (no offset, unit gain, no coupling), never set to the mean
    assert sc.bias[2] == 0.0
    np.testing.assert_array_equal(sc.matrix[2], [0, 0, 1])
    np.testing.assert_array_equal(sc.matrix[:, 2], [0, 0, 1])
    cal = sc.apply(raw)
    np.testing.assert_array_equal(cal[:, 2], raw[:, 2])
    # the in-plane hard iron is the truth's (the vertical field does not leak: the device is level)
    np.testing.assert_allclose(sc.bias[:2], truth.bm[:2] + (np.linalg.inv(truth.Mm) @ [0, 0, m[0, 2]])[:2], atol=0.3)
    up = np.tile([0.0, 0, 9.81], (len(raw), 1))
    true_h = (90 - np.degrees(quat.to_rpy(q)[:, 2])) % 360
    err = (compass_heading(up, cal) - true_h + 180) % 360 - 180
    assert np.sqrt(np.mean(err ** 2)) < 1.0
    raw_err = (compass_heading(up, raw) - true_h + 180) % 360 - 180
    assert np.sqrt(np.mean(raw_err ** 2)) > 5.0


def test_mag_planar_keeps_the_prior_axis(truth):
    """A planar session on top of a full fit: calibrated z exactly as before, the norm stays right."""
    raw3, _, _ = _turn_session(truth)
    full = mag_fit(raw3, field_uT=truth.field_uT)
    raw, m, q = _turn_session(truth, axes_3d=False, seed=1)
    with pytest.warns(HeadmonWarning, match="kept from the previous magnetometer calibration"):
        sc = mag_fit(raw, prior=full, up=[0, 0, 9.81])
    assert sc.extra["unobservable_kept"].startswith("the previous") and sc.extra["field_uT"] == truth.field_uT
    np.testing.assert_allclose(sc.apply(raw)[:, 2], full.apply(raw)[:, 2], atol=1e-9)
    assert abs(np.mean(np.linalg.norm(sc.apply(raw), axis=1)) / truth.field_uT - 1) < 0.01
    assert isinstance(sc.fit_quality["vertical_field_leakage_removed_uT"], float)


def test_mag_planar_about_another_axis(truth):
    """The device on its side (x up) turned about the vertical: x is the unobservable axis."""
    rng = np.random.default_rng(2)
    n = 4000
    yaw = np.radians(300) * np.sin(2 * np.pi * np.arange(n) / 100 / 40)
    side = quat.from_axis_angle(np.array([0, 1.0, 0]), -np.pi / 2)        # sensor x -> world up
    q = quat.mul(quat.from_axis_angle(np.array([0, 0, 1.0]), yaw), side)
    inc = np.radians(truth.inclination_deg)
    m = quat.rotate_inverse(q, truth.field_uT * np.array([0.0, np.cos(inc), -np.sin(inc)]))
    raw = m @ np.linalg.inv(truth.Mm).T + truth.bm + rng.normal(0, truth.mag_noise, (n, 3))
    a = quat.rotate_inverse(q, np.array([0, 0, 9.81]))
    with pytest.warns(HeadmonWarning, match="sensor x axis"):
        sc = mag_fit(raw, up=a.mean(axis=0))
    assert sc.extra["unobservable_axis"] == "x" and sc.bias[0] == 0.0
    np.testing.assert_array_equal(sc.apply(raw)[:, 0], raw[:, 0])
    # (the x axis points up, so its compass heading is undefined): the calibrated field seen in
    # the world frame points north, within the noise
    w = quat.rotate(q, sc.apply(raw))
    err = np.degrees(np.arctan2(w[:, 0], w[:, 1]))
    assert np.sqrt(np.mean(err ** 2)) < 2.0


def test_mag_ellipsoid_mean_near_the_surface(truth):
    """Long still periods in one pose pull the readings' mean onto the ellipsoid's surface; the
    fit (free constant term) does not depend on where the mean lies."""
    raw, m, _ = _turn_session(truth)
    still = np.repeat(raw[:1], 60_000, axis=0) + np.random.default_rng(7).normal(0, truth.mag_noise, (60_000, 3))
    sc = mag_fit(np.vstack([raw, still]), field_uT=truth.field_uT)
    assert sc.fit_quality["fit"] == "ellipsoid"
    np.testing.assert_allclose(sc.bias, truth.bm, atol=0.5)


def test_mag_ellipsoid_default_scale(truth):
    raw, m, _ = _turn_session(truth)
    sc = mag_fit(raw)
    r = np.linalg.norm(sc.apply(raw), axis=1)
    # without field_uT: the ellipsoid's mean radius, i.e. the field times the nominal-gain error
    assert abs(r.mean() - sc.extra["field_uT"]) < 0.1
    assert abs(sc.extra["field_uT"] / (truth.field_uT / np.linalg.det(truth.Mm) ** (1 / 3)) - 1) < 0.005


def test_compass_heading_conventions():
    # x axis pointing north -> 0 deg, east -> 90 deg (clockwise from north), level device
    inc = np.radians(60)
    m_w = 50 * np.array([0.0, np.cos(inc), -np.sin(inc)])
    for compass in (0.0, 90.0, 130.0, 270.0):
        q = quat.from_axis_angle(np.array([0, 0, 1.0]), np.radians(90 - compass))
        m = quat.rotate_inverse(q, m_w)
        a = quat.rotate_inverse(q, np.array([0, 0, 9.81]))
        assert abs(((compass_heading(a, m) - compass) + 180) % 360 - 180) < 1e-9
    # tilted device: the tilt compensation (eqs. 13-14) keeps the heading
    q = quat.mul(quat.from_axis_angle(np.array([0, 0, 1.0]), np.radians(-40)),
                 quat.from_axis_angle(np.array([1.0, 0.3, 0]), np.radians(25)))
    h_true = (90 - np.degrees(quat.to_rpy(q)[2])) % 360
    h = compass_heading(quat.rotate_inverse(q, np.array([0, 0, 9.81])), quat.rotate_inverse(q, m_w))
    assert abs(((h - h_true) + 180) % 360 - 180) < 1e-9


def test_heading_check_against_gyro(truth):
    fs = 100.0
    n = 4000
    t = np.arange(n) / fs
    rate = np.radians(45) * np.sin(2 * np.pi * t / 40)
    w = np.zeros((n, 3))
    w[:, 2] = rate
    q = quat.integrate_gyro(quat.from_axis_angle(np.array([0, 0, 1.0]), np.radians(-40)), w, 1 / fs)[:-1]
    inc = np.radians(60)
    m = quat.rotate_inverse(q, 50 * np.array([0.0, np.cos(inc), -np.sin(inc)]))
    raw = m @ np.linalg.inv(truth.Mm).T + truth.bm
    a = quat.rotate_inverse(q, np.array([0, 0, 9.81]))
    with pytest.warns(HeadmonWarning, match="one axis only"):
        sc = mag_fit(raw, up=a.mean(axis=0))
    hc = heading_check(a, w, raw, sc.apply(raw), fs)
    assert hc["calibrated_vs_gyro_rms_deg"] < 0.5 < 5 < hc["raw_vs_gyro_rms_deg"]
    assert abs(hc["start_heading_deg"] - 130) < 0.5


def test_mag_degenerate():
    with pytest.raises(DegenerateInput, match="barely change"):
        mag_fit(np.tile([20.0, 5, -40], (500, 1)) + np.random.default_rng(0).normal(0, 0.1, (500, 3)))
    with pytest.raises(DegenerateInput, match="at least 50"):
        mag_fit(np.zeros((10, 3)))


def test_allan_white_noise_and_random_walk():
    rng = np.random.default_rng(3)
    fs, n = 100.0, 200_000
    sigma = 0.01
    x = rng.normal(0, sigma, (n, 1))
    taus, ad = allan_deviation(x, fs)
    ro = allan_readouts(taus, ad[:, 0])
    assert abs(ro["white_noise_density"] / (sigma / np.sqrt(fs)) - 1) < 0.05
    # a rate random walk K appears on the +1/2 slope
    K = 2e-4
    y = x[:, 0] * 0.1 + np.cumsum(rng.normal(0, K / np.sqrt(fs), n))
    taus, ad = allan_deviation(y, fs)
    ro = allan_readouts(taus, ad)
    assert ro["rate_random_walk"] is not None and abs(ro["rate_random_walk"] / K - 1) < 0.35


def test_kurtosis_and_noise_result():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 1, (100_000, 3))
    assert np.allclose(pearson_kurtosis(x), 3.0, atol=0.1)
    # noise below one LSB: mostly one value, very peaked (the thesis's gyro figures)
    q = np.rint(rng.normal(0, 0.2, 100_000))
    assert pearson_kurtosis(q) > 10
    r = noise(x * 0.01, x * 0.001, x, 100.0, min_duration_s=60)
    assert set(r["sensors"]) == {"accel", "gyro", "mag"}
    f = r["filter"]
    np.testing.assert_allclose(f["gyro_noise_std"], 0.001, rtol=0.05)
    assert f["gyro_bias_rw_source"] in ("rate random walk", "bias instability bound")
    with pytest.raises(DegenerateInput, match="needs at least 60 s"):
        noise(x[:1000], None, None, 100.0)
