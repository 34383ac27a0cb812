"""Calibration against headmon.simulate's truth (its device error model: the thesis's
matrices jittered per device, MEMS noise, gyro bias drift, hard/soft iron, quantisation).

Pose precision is a property of the procedure, not of the sensor: the simulator's
``calibration`` six-pose part levels each pose within sd 0.2 deg (a spirit level, as the
thesis did). Six poses cannot tell a 0.2 deg levelling error (3.5 mg of gravity on the other
axes) from cross-talk, so on that session the 45 deg validation pose is off by 0.1-0.6 %
(the thesis measured 0.39/0.69 %); the gains and the bias (norm refinement) are not affected.
The <= 0.1 % check is therefore run on a session from the simulator's own blocks and sensor
model with a machined cube on a levelled plate (``fixture_session``, level_sd_deg=0).
"""
import numpy as np
import pytest

from headmon import quat
from headmon.calibrate import ferraris, heading_check, mag_fit, multi_pose, noise, six_pose, turntable
from headmon.errors import HeadmonWarning
from headmon.quat import GRAVITY

DEG = np.pi / 180
SEEDS = (1, 2, 3)


def _mg(x):
    return np.asarray(x) / GRAVITY * 1000


@pytest.mark.parametrize("seed", SEEDS)
def test_six_pose_and_ferraris_on_a_levelled_fixture(sim, synth, seed):
    sess = sim.fixture_session(seed)
    a, g, m = sim.arrays(sess)
    t = sim.truth(sess)
    sp = six_pose(a, sess.rate_hz, g)
    fa, fg = ferraris(a, g, sess.rate_hz)
    for cal in (sp, fa):
        ex, ey, ez = synth.validation_error_pct(cal.matrix, cal.bias, t)
        assert ex <= 0.1 and ey <= 0.1, (cal.method, ex, ey)
        assert np.max(np.abs(_mg(cal.bias - t.ba))) <= 2.0
    # gyro: scale within 0.2 %, bias within 0.05 deg/s of the true (drifting) bias averaged over the poses
    still = np.zeros(sess.n, bool)
    for k, (i, j) in fg.fit_quality["sections"].items():
        if not k.endswith("_rot"):
            still[i:j] = True
    b_true = sess.truth["gyro_bias"][still].mean(axis=0)
    assert np.max(np.abs(np.diag(fg.matrix) / np.diag(t.Mg) - 1)) <= 0.002
    assert np.max(np.abs(np.degrees(fg.bias - b_true))) <= 0.05


def test_six_pose_on_the_spirit_levelled_session(sim, synth):
    worst = []
    for seed in SEEDS:
        sess = sim.simulate("calibration", seed=seed, part="six-pose")
        a, g, m = sim.arrays(sess)
        t = sim.truth(sess)
        sc = six_pose(a, sess.rate_hz, g)
        ex, ey, _ = synth.validation_error_pct(sc.matrix, sc.bias, t)
        worst.append(max(ex, ey))
        assert np.max(np.abs(_mg(sc.bias - t.ba))) <= 2.0                    # norm refinement
        assert np.max(np.abs(np.diag(sc.matrix) / np.diag(t.Ma) - 1)) <= 0.001
        # pure eq. (5): the levelling errors leak into the bias (it is what the thesis computed)
        raw5 = six_pose(a, sess.rate_hz, g, refine_norm=False)
        assert np.max(np.abs(_mg(raw5.bias - t.ba))) > np.max(np.abs(_mg(sc.bias - t.ba)))
    assert max(worst) <= 1.0    # within the thesis's 0.4-0.7 % class, limited by 0.2 deg levelling


@pytest.mark.parametrize("seed", SEEDS)
def test_turntable(sim, seed):
    sess = sim.simulate("calibration", seed=seed, part="turntable")
    a, g, m = sim.arrays(sess)
    t = sim.truth(sess)
    tr = sess.truth
    ref = np.full((sess.n, 3), np.nan)
    for k, ax in enumerate("xyz"):
        sel = tr["reference_axis"] == ax
        ref[sel] = 0.0
        ref[sel, k] = tr["reference_rate"][sel]
    sc = turntable(g, ref)
    used = np.isfinite(ref[:, 0])
    assert np.max(np.abs(np.diag(sc.matrix) / np.diag(t.Mg) - 1)) <= 0.002
    assert np.max(np.abs(np.degrees(sc.bias - tr["gyro_bias"][used].mean(axis=0)))) <= 0.05


@pytest.mark.parametrize("seed", SEEDS)
def test_multi_pose(sim, synth, seed):
    sess = sim.simulate("calibration", seed=seed, part="multi-pose")
    a, g, m = sim.arrays(sess)
    t = sim.truth(sess)
    acc, gyr = multi_pose(a, g, sess.rate_hz)
    # no known orientations: remove the (unobservable) housing-to-accelerometer rotation first
    U, _, Vt = np.linalg.svd(acc.matrix @ np.linalg.inv(t.Ma))
    R = U @ Vt
    ex, ey, _ = synth.validation_error_pct(R.T @ acc.matrix, acc.bias, t)
    assert ex <= 0.2 and ey <= 0.2
    assert np.max(np.abs(_mg(acc.bias - t.ba))) <= 2.0
    assert np.max(np.abs(np.diag(R.T @ gyr.matrix @ R) / np.diag(t.Mg) - 1)) <= 0.01


@pytest.mark.parametrize("seed", SEEDS)
def test_mag_heading_within_2_deg(sim, seed):
    sess = sim.simulate("calibration", seed=seed, part="mag")
    a, g, m = sim.arrays(sess)
    t = sim.truth(sess)
    tr = sess.truth
    a_cal = (a - t.ba) @ t.Ma.T
    g_cal = (g - tr["gyro_bias"].mean(axis=0)) @ t.Mg.T
    # one rotation axis: the plane only, warned; the up direction frees the in-plane hard iron of
    # the vertical field (the table is tilted ~1 deg), as `calibrate fit` passes it
    with pytest.warns(HeadmonWarning, match="one axis only"):
        sc = mag_fit(m, up=a_cal.mean(axis=0))
    assert sc.fit_quality["fit"] == "planar ellipse" and sc.bias[2] == 0.0
    E = sess.truth_meta["earth_field_enu_uT"]
    decl = np.degrees(np.arctan2(E[0], E[1]))
    true_mag_heading = (90 - np.degrees(quat.to_rpy(tr["quat"])[:, 2]) - decl) % 360
    hc = heading_check(a_cal, g_cal, m, sc.apply(m), sess.rate_hz, true_heading_deg=true_mag_heading)
    assert hc["calibrated_vs_truth_rms_deg"] <= 2.0
    assert hc["calibrated_vs_gyro_rms_deg"] <= 2.0
    assert hc["raw_vs_truth_rms_deg"] > hc["calibrated_vs_truth_rms_deg"]
    # the thesis's turns: 300 deg clockwise, 600 counter-clockwise, back
    assert hc["gyro_turned_deg"]["min"] == pytest.approx(-300, abs=5)
    assert hc["gyro_turned_deg"]["max"] == pytest.approx(300, abs=5)


def test_noise_density_with_a_fine_adc(sim):
    """Allan deviation recovers the simulated densities within 10 % when quantisation is negligible."""
    import dataclasses

    from headmon.device import DEFAULT_DESCRIPTOR
    from headmon.simulate.procedures import Static
    from headmon.simulate.session import Session

    fine = dataclasses.replace(DEFAULT_DESCRIPTOR, device_id="SIM-FINE",
                               accel_sens=tuple(v / 16 for v in DEFAULT_DESCRIPTOR.accel_sens),
                               gyro_sens=tuple(v / 16 for v in DEFAULT_DESCRIPTOR.gyro_sens),
                               mag_sens=tuple(v / 16 for v in DEFAULT_DESCRIPTOR.mag_sens))
    sess = Session(Static(seed=4, duration=500.0), seed=4, descriptor=fine)
    a, g, m = sim.arrays(sess)
    r = noise(a, g, m, sess.rate_hz)
    sm = sess.truth_meta["sensor"]
    for s in ("accel", "gyro"):
        got = np.array(r["sensors"][s]["noise_density_one_sided"])
        np.testing.assert_allclose(got, sm[s]["noise_density"], rtol=0.10, err_msg=s)
    np.testing.assert_allclose(r["sensors"]["mag"]["std"], sm["mag"]["noise_sd"], rtol=0.10)


def test_noise_on_the_thesis_board(sim):
    """The real board's LSBs: the de-quantised density where the noise is >= 0.5 LSB. The gyro
    x/y noise (0.16 deg/s) is a quarter of their 0.59 deg/s LSB: flagged quantisation-limited,
    their kurtosis (Table 4.2's 1240 and 5199) then depends on where the bias falls between two
    steps, not on the sensor; the magnetometer's several-LSB noise has kurtosis near 3."""
    sess = sim.simulate("static", seed=2)
    a, g, m = sim.arrays(sess)
    d = sess.descriptor
    r = noise(a, g, m, sess.rate_hz, lsb={"accel": d.accel_sens, "gyro": d.gyro_sens, "mag": d.mag_sens})
    sm = sess.truth_meta["sensor"]
    checked = 0
    for s in ("accel", "gyro"):
        for i, v in enumerate(r["sensors"][s]["noise_density_dequantised"]):
            if v is not None:
                assert abs(v / sm[s]["noise_density"][i] - 1) <= 0.10, (s, i)
                checked += 1
    assert checked >= 2      # accel z and gyro z (x, y are below half a step)
    k = r["sensors"]
    assert k["gyro"]["quantisation_limited"] == [True, True, False]
    assert k["accel"]["quantisation_limited"][2] is False
    assert abs(np.mean(k["mag"]["kurtosis"]) - 3) < 0.3
    assert r["filter"]["gyro_bias_rw_var_per_s"][0] > 0
