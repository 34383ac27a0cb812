"""Accelerometer calibration on synthetic sessions with the thesis's own error matrices."""
import numpy as np
import pytest

from headmon.calibrate import (StaticParams, ferraris, find_still_periods, multi_pose, multi_pose_accel, six_pose,
                               six_pose_from_means)
from headmon.errors import DegenerateInput
from headmon.quat import GRAVITY


def test_six_pose_recovers_thesis_matrix(synth, truth):
    s = synth.six_pose_session(truth)
    sc = six_pose(s["accel"], s["fs"], s["gyro"])
    ex, ey, ez_mg = synth.validation_error_pct(sc.matrix, sc.bias, truth)
    assert ex <= 0.1 and ey <= 0.1 and ez_mg <= 1.0          # Table 4.1 check, <= 0.1 %
    assert np.max(np.abs(sc.bias - truth.ba)) / GRAVITY * 1000 <= 2.0   # bias <= 2 mg
    assert np.allclose(sc.matrix, truth.Ma, atol=2e-4)
    assert set(sc.fit_quality["pose_samples"]) == {"+x", "-x", "+y", "-y", "+z", "-z"}


def test_six_pose_is_eq5_least_squares_without_refinement(synth):
    """With exact pose means, eq. (5) is solved exactly: the known matrix and offset come back."""
    t = synth.Truth()
    means = {}
    for p in ("+x", "-x", "+y", "-y", "+z", "-z"):
        v = np.zeros(3)
        v["xyz".index(p[1])] = GRAVITY if p[0] == "+" else -GRAVITY
        means[p] = np.linalg.solve(t.Ma, v) + t.ba
    for refine in (False, True):
        sc = six_pose_from_means(means, refine_norm=refine)
        np.testing.assert_allclose(sc.matrix, t.Ma, atol=1e-10)
        np.testing.assert_allclose(sc.bias, t.ba, atol=1e-9)
        # the thesis's eq. (4) offset form
        np.testing.assert_allclose(sc.extra["offset_eq4"], -t.Ma @ t.ba, atol=1e-9)


def test_six_pose_any_order_and_named_missing_pose(synth, truth):
    s = synth.six_pose_session(truth, order=("-y", "+x", "+z", "-x", "+y", "-z"), seconds=5)
    six_pose(s["accel"], s["fs"], s["gyro"])
    s = synth.six_pose_session(truth, order=("+z", "-z", "+x", "-x", "+y"), seconds=5)
    with pytest.raises(DegenerateInput, match=r"missing: -y \(y axis down\)"):
        six_pose(s["accel"], s["fs"], s["gyro"])


def test_all_poses_the_same_is_degenerate(synth, truth):
    s = synth.six_pose_session(truth, order=("+z", "+z", "+z", "+z", "+z", "+z"), seconds=4)
    with pytest.raises(DegenerateInput, match=r"missing: \+x \(x axis up\), -x .*Found: \+z"):
        six_pose(s["accel"], s["fs"], s["gyro"])
    periods = find_still_periods(s["accel"], s["gyro"], s["fs"])
    periods = (periods * 10)[:12]
    with pytest.raises(DegenerateInput, match="too alike"):
        multi_pose_accel(periods)


def test_too_short_is_degenerate(synth, truth):
    s = synth.six_pose_session(truth, seconds=1.0)
    with pytest.raises(DegenerateInput, match="missing"):
        six_pose(s["accel"], s["fs"], s["gyro"], params=StaticParams(min_still_s=2.0))
    with pytest.raises(DegenerateInput, match="samples"):
        six_pose(s["accel"][:20], s["fs"], s["gyro"][:20])


def test_saturated_pose_is_degenerate(synth, truth):
    s = synth.six_pose_session(truth, seconds=5)
    fs = np.full(3, 1.05 * GRAVITY)  # a +-1.05 g sensor clips gravity on a biased axis
    a = np.clip(s["accel"], -fs, fs)
    with pytest.raises(DegenerateInput, match="saturated"):
        six_pose(a, s["fs"], s["gyro"], full_scale=fs)


def test_ambiguous_pose_is_named(synth, truth):
    from headmon import quat
    sess = synth.Session(100.0, q0=synth.pose_quat("+z")).hold(5)
    for p in ("-z", "+x", "-x", "+y", "-y"):
        sess.move_to(synth.pose_quat(p), 2).hold(5)
    sess.move_to(quat.from_axis_angle(np.array([1.0, 1, 0]), np.radians(45)), 2).hold(5)
    q, w = sess.arrays()
    a, g, m, f = synth.sense(q, w, truth)
    sc = six_pose(a, 100.0, g)
    assert any("ambiguous" in n for n in sc.fit_quality["notes"])


def test_ferraris_synthetic(synth, truth):
    s = synth.six_pose_session(truth, with_rotations=True)
    acc, gyr = ferraris(s["accel"], s["gyro"], s["fs"])
    ex, ey, _ = synth.validation_error_pct(acc.matrix, acc.bias, truth)
    assert ex <= 0.1 and ey <= 0.1
    assert np.max(np.abs(acc.bias - truth.ba)) / GRAVITY * 1000 <= 2.0
    assert np.max(np.abs(np.diag(gyr.matrix) / np.diag(truth.Mg) - 1)) <= 0.002
    assert np.max(np.abs(np.degrees(gyr.bias - truth.bg))) <= 0.05
    # g-sensitivity (rad/s per m/s^2) within 0.002 deg/s per m/s^2
    assert np.max(np.abs(np.degrees(gyr.g_sensitivity - truth.Gga))) <= 0.002


def test_ferraris_missing_rotation_is_named(synth, truth):
    s = synth.six_pose_session(truth)
    with pytest.raises(DegenerateInput, match="missing: x_rot, y_rot, z_rot"):
        ferraris(s["accel"], s["gyro"], s["fs"])


def test_multi_pose_accel_and_gyro(synth, truth):
    r = synth.random_pose_session(truth, n_poses=20)
    acc, gyr = multi_pose(r["accel"], r["gyro"], r["fs"])
    # the rotation between housing and accelerometer is not observable without known poses:
    # remove it (polar decomposition) before the Table 4.1 check
    U, _, Vt = np.linalg.svd(acc.matrix @ np.linalg.inv(truth.Ma))
    R = U @ Vt
    ex, ey, ez = synth.validation_error_pct(R.T @ acc.matrix, acc.bias, truth)
    assert ex <= 0.2 and ey <= 0.2
    assert np.max(np.abs(acc.bias - truth.ba)) / GRAVITY * 1000 <= 2.0
    # gyro in the accelerometer's frame: gains within 0.5 %, bias within 0.05 deg/s
    assert np.max(np.abs(np.diag(R.T @ gyr.matrix @ R) / np.diag(truth.Mg) - 1)) <= 0.005
    assert np.max(np.abs(np.degrees(gyr.bias - truth.bg))) <= 0.05


def test_multi_pose_with_triangular_truth_needs_no_rotation(synth):
    """When the accelerometer's misalignment is of Tedaldi's triangular form, frames coincide."""
    t = synth.Truth()
    Q, U = np.linalg.qr(t.Ma)
    U = U * np.sign(np.diag(U))[:, None]
    t.Ma = U
    r = synth.random_pose_session(t, n_poses=15, seed=3)
    acc, _ = multi_pose(r["accel"], None, r["fs"])
    ex, ey, _ = synth.validation_error_pct(acc.matrix, acc.bias, t)
    assert ex <= 0.2 and ey <= 0.2


def test_multi_pose_needs_nine_poses(synth, truth):
    r = synth.random_pose_session(truth, n_poses=7)
    with pytest.raises(DegenerateInput, match="at least 9 still poses, found 7"):
        multi_pose(r["accel"], r["gyro"], r["fs"])
