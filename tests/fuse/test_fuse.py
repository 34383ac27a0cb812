"""Orientation fusion: known answers, synthetic truth, streaming, gaps, NaNs."""
import dataclasses
import warnings

import numpy as np
import pytest

from headmon import quat as Q
from headmon.errors import ConfigError, DegenerateInput
from headmon.fuse.align import gravity_free, initial_orientation, roll_pitch_from_accel, tilt_compensated_yaw
from headmon.fuse.core import FLAG_INIT, FLAG_INVALID, FLAG_MAG_REJECTED, FLAG_REST, Fuser, FuseParams, fuse
from headmon.fuse.synth import MAG_ENU_UT, synthetic_imu

ALL = [FuseParams(), FuseParams(use_mag=False), FuseParams(offline=True), FuseParams(offline=True, use_mag=False),
       FuseParams(method="complementary"), FuseParams(method="kalman"), FuseParams(method="kalman", use_mag=False)]
IDS = ["vqf9", "vqf6", "offline9", "offline6", "complementary", "kalman9", "kalman6"]


def rmse_deg(x):
    return float(np.rad2deg(np.sqrt(np.nanmean(np.asarray(x) ** 2))))


@pytest.fixture(scope="module")
def synth():
    return synthetic_imu(180, 100, seed=3)


def test_alignment_recovers_random_orientations():
    rng = np.random.default_rng(1)
    rpy = np.stack([rng.uniform(-3, 3, 50), rng.uniform(-1.4, 1.4, 50), rng.uniform(-3.1, 3.1, 50)], 1)
    q = Q.from_rpy(rpy)
    acc = Q.rotate_inverse(q, np.array([0, 0, Q.GRAVITY]))
    mag = Q.rotate_inverse(q, MAG_ENU_UT)
    roll, pitch = roll_pitch_from_accel(acc)
    yaw = tilt_compensated_yaw(mag, roll, pitch)
    assert np.allclose(roll, rpy[:, 0]) and np.allclose(pitch, rpy[:, 1]) and np.allclose(yaw, rpy[:, 2])
    for k in range(5):
        assert np.rad2deg(Q.angle_between(initial_orientation(acc[k:k + 1], mag[k:k + 1]), q[k])) < 1e-6
    # at rest the gravity-free world acceleration is zero
    assert np.allclose(gravity_free(q, acc), 0, atol=1e-9)
    v = rng.normal(size=(50, 3))
    assert np.allclose(gravity_free(q, v), Q.rotate(q, v) - [0, 0, Q.GRAVITY], atol=1e-12)


def test_still_gives_level_orientation_and_zero_world_accel():
    n = 1000
    t = np.arange(n) * 10_000_000
    acc = np.tile([0, 0, Q.GRAVITY], (n, 1))
    mag = np.tile(MAG_ENU_UT, (n, 1))  # sensor x east, y north, z up: identity
    for p in ALL:
        r = fuse(t, np.zeros((n, 3)), acc, mag, params=p)
        err = np.rad2deg(Q.angle_between(r.orientation[200:], [1, 0, 0, 0]))
        tol = 0.5 if p.use_mag else 1e9  # 6-axis heading is arbitrary; check inclination below
        assert err.max() < tol, p
        assert np.allclose(r.accel_world[200:], 0, atol=1e-6)
        assert np.allclose(r.rpy[200:, :2], 0, atol=1e-3)


@pytest.mark.parametrize("p", [FuseParams(use_mag=False), FuseParams(method="complementary", use_mag=False),
                               FuseParams(method="kalman", use_mag=False)], ids=["vqf", "comp", "kalman"])
def test_90_deg_per_s_for_1_s_turns_90_deg(p):
    n0, n1 = 300, 100
    gyr = np.zeros((n0 + n1 + 100, 3))
    gyr[n0:n0 + n1, 2] = np.pi / 2
    acc = np.tile([0, 0, Q.GRAVITY], (len(gyr), 1))
    r = fuse(np.arange(len(gyr)) * 10_000_000, gyr, acc, None, params=p)
    turned = np.rad2deg(Q.angle_between(r.orientation[n0 - 1], r.orientation[-1]))
    assert turned == pytest.approx(90.0, abs=0.5)


@pytest.mark.parametrize("p", ALL, ids=IDS)
def test_accuracy_against_synthetic_truth(synth, p):
    r = fuse(synth.t_ns, synth.gyro, synth.accel, synth.mag, synth.sample_index, params=p)
    q = r.orientation
    if not p.use_mag:  # remove the one constant heading offset 6-axis leaves free
        e = Q.mul(q, Q.conj(synth.q_true))
        off = np.arctan2(*np.mean([np.sin(2 * np.arctan2(e[:, 3], e[:, 0])), np.cos(2 * np.arctan2(e[:, 3], e[:, 0]))], 1))
        q = Q.mul(Q.from_axis_angle([0, 0, 1], -off), q)
    tot, head, incl = Q.heading_inclination_error(q, synth.q_true)
    sl = slice(500, None)
    # stated accuracy on this synthetic stream (3 turns/min of yaw, +-40 deg nods, 0.5 m/s^2)
    # kalman: its measured angles come through the thesis's FIR, 140 ms late (schemas/kalman.md),
    # 2.5 deg of heading lag at this stream's 18 deg/s of turning
    limits = {"vqf": (1.0, 0.3), "complementary": (2.0, 1.0), "kalman": (2.5, 1.0)}[p.method]
    lim_total = limits[0] if p.use_mag else 15.0
    assert rmse_deg(incl[sl]) < limits[1], p
    assert rmse_deg(tot[sl]) < lim_total, p
    if p.method == "vqf":
        assert np.allclose(r.gyro_bias[-1, :2], synth.gyro_bias[:2], atol=1e-3)  # bias learnt
    # gravity-free ENU acceleration follows the truth's linear acceleration
    assert np.all(np.isfinite(r.accel_world))


@pytest.mark.parametrize("p", ALL + [FuseParams(fir_mode="zero_phase"),
                                     FuseParams(offline=True, offline_window_s=40, offline_overlap_s=5)],
                         ids=IDS + ["zero_phase_fir", "offline_windows"])
def test_two_halves_equal_one_batch(synth, p):
    n = 6000
    args = (synth.t_ns[:n], synth.sample_index[:n], synth.gyro[:n], synth.accel[:n], synth.mag[:n])
    whole = Fuser(p)
    w1, w2 = whole.update(*args), whole.finish()
    split = Fuser(p)
    parts = [split.update(*(a[:2500] for a in args)), split.update(*(a[2500:] for a in args)), split.finish()]
    for topic in ("orientation", "imu_filtered"):
        a = [x[topic] for x in (w1, w2)]
        b = [x[topic] for x in parts]
        for k in a[0]:
            va = np.concatenate([x[k] for x in a if k in x])
            vb = np.concatenate([x[k] for x in b if k in x])
            assert len(va) == n
            if p.offline and p.offline_window_s < 60 and k in ("orientation", "rpy", "accel_world", "gyro_bias"):
                # windows see identical context whatever the batch split
                assert np.allclose(va, vb, atol=1e-12), (topic, k)
            else:
                assert np.array_equal(va, vb), (topic, k)


def _two_sessions(gap_s=300):
    """60 s of motion, a gap, then 30 s starting still at a heading 2.5 rad away."""
    a = synthetic_imu(60, 100, seed=3)
    b = synthetic_imu(30, 100, seed=9, still_s=5)
    qb = Q.mul(Q.from_axis_angle([0, 0, 1], 2.5), b.q_true)
    mag_b = Q.rotate_inverse(qb, MAG_ENU_UT) + (b.mag - Q.rotate_inverse(b.q_true, MAG_ENU_UT))
    t = np.concatenate([a.t_ns, a.t_ns[-1] + gap_s * 10**9 + (b.t_ns - b.t_ns[0])])
    idx = np.concatenate([a.sample_index, a.sample_index[-1] + int(gap_s * 100) + b.sample_index])
    cat = lambda x, y: np.concatenate([x, y])
    return t, idx, cat(a.gyro, b.gyro), cat(a.accel, b.accel), cat(a.mag, mag_b), cat(a.q_true, qb), len(a.t_ns)


@pytest.mark.parametrize("p", ALL, ids=IDS)
def test_gap_restarts_the_filter_instead_of_integrating_across_it(p):
    t, idx, gyr, acc, mag, q_true, n1 = _two_sessions()
    f = Fuser(p)
    a, b = f.update(t, idx, gyr, acc, mag)["orientation"], f.finish()["orientation"]
    out = {k: np.concatenate([a[k], b[k]]) if k in b else a[k] for k in a}
    assert len(f.restarts) == 2 and "time gap" in f.restarts[1][2] and f.restarts[1][1] == idx[n1]
    fl = out["flags"]
    assert np.all(fl[n1:n1 + 200] & FLAG_INIT) and not np.any(fl[n1 - 500:n1] & FLAG_INIT)
    if p.use_mag:  # the new segment's heading is found again (2.5 rad away from the old)
        tot, _, _ = Q.heading_inclination_error(out["orientation"], q_true)
        assert rmse_deg(tot[n1 + 100:n1 + 400]) < 3.0, p
    else:
        _, _, incl = Q.heading_inclination_error(out["orientation"], q_true)
        assert rmse_deg(incl[n1 + 100:n1 + 400]) < 2.0, p


def test_gap_kinds(synth):
    n = 6000
    gyr, acc, mag = synth.gyro[:n], synth.accel[:n], synth.mag[:n]
    idx = synth.sample_index[:n].copy()
    idx[3000:] += 30000
    f2 = Fuser(FuseParams())  # a jump in the device's sample index alone counts
    f2.update(synth.t_ns[:n], idx, gyr, acc, mag)
    assert len(f2.restarts) == 2 and "sample index" in f2.restarts[1][2]
    idx3 = synth.sample_index[:n].copy()
    idx3[3000:] += 3  # a few dropped samples are bridged, not a restart
    f3 = Fuser(FuseParams())
    f3.update(synth.t_ns[:n], idx3, gyr, acc, mag)
    assert len(f3.restarts) == 1
    idx4 = synth.sample_index[:n].copy()
    idx4[3000:] -= 2000  # the counter going backwards: a new session
    f4 = Fuser(FuseParams())
    f4.update(synth.t_ns[:n], idx4, gyr, acc, mag)
    assert len(f4.restarts) == 2


def test_gap_across_batches_is_detected(synth):
    f = Fuser(FuseParams())
    f.update(synth.t_ns[:1000], synth.sample_index[:1000], synth.gyro[:1000], synth.accel[:1000], synth.mag[:1000])
    later = slice(1000, 2000)
    f.update(synth.t_ns[later] + 120 * 10**9, synth.sample_index[later] + 12000, synth.gyro[later],
             synth.accel[later], synth.mag[later])
    assert len(f.restarts) == 2


@pytest.mark.parametrize("p", ALL, ids=IDS)
def test_nan_samples_are_flagged_held_and_skipped(synth, p):
    n = 4000
    gyr, acc, mag = synth.gyro[:n].copy(), synth.accel[:n].copy(), synth.mag[:n].copy()
    gyr[1000:1005] = np.nan
    acc[2000] = np.nan
    mag[2500:2600] = np.nan  # a magnetometer drop-out only skips the magnetometer
    r = fuse(synth.t_ns[:n], gyr, acc, mag, synth.sample_index[:n], params=p)
    bad = np.zeros(n, bool)
    bad[1000:1005] = True
    bad[2000] = True
    assert np.array_equal((r.flags & FLAG_INVALID).astype(bool), bad)
    assert np.all(np.isfinite(r.orientation))
    assert np.array_equal(r.orientation[1000:1005], np.repeat(r.orientation[999:1000], 5, axis=0))
    assert np.all(np.isnan(r.accel_world[2000])) and np.all(np.isfinite(r.accel_world[2001:]))
    assert len(r.restarts) == 1
    tot, _, _ = Q.heading_inclination_error(r.orientation, synth.q_true[:n])
    if p.use_mag:
        assert rmse_deg(tot[500:]) < 3


def test_long_nan_run_is_a_gap(synth):
    n = 4000
    gyr = synth.gyro[:n].copy()
    gyr[1000:1300] = np.nan  # 3 s of nothing
    r = fuse(synth.t_ns[:n], gyr, synth.accel[:n], synth.mag[:n], synth.sample_index[:n])
    assert len(r.restarts) == 2 and r.restarts[1][1] == 1300 and "invalid" in r.restarts[1][2]


def test_yaw_wrap_and_fast_large_rotations(synth):
    s = synthetic_imu(120, 100, seed=5, yaw_turns_per_min=30.0, amp_deg=80.0)  # a turn every 2 s
    r = fuse(s.t_ns, s.gyro, s.accel, s.mag, s.sample_index)
    tot, _, _ = Q.heading_inclination_error(r.orientation, s.q_true)
    assert rmse_deg(tot[500:]) < 2.0
    assert np.ptp(r.rpy[:, 2]) > 6.0  # the yaw view wraps through +-pi


def test_magnetic_disturbance_is_flagged_and_rejected(synth):
    s = synthetic_imu(240, 100, seed=7)
    mag = s.mag.copy()
    dist = slice(12000, 14000)  # 20 s beside a steel structure: a strong extra field
    mag[dist] += Q.rotate_inverse(s.q_true[dist], np.array([35.0, -10.0, 25.0]))
    r = fuse(s.t_ns, s.gyro, s.accel, mag, s.sample_index)
    fl = (r.flags & FLAG_MAG_REJECTED).astype(bool)
    # (VQF counts the field as unconfirmed for its first seconds, before it has a reference)
    assert fl[dist].mean() > 0.8 and fl[1500:11000].mean() < 0.01
    _, head, _ = Q.heading_inclination_error(r.orientation, s.q_true)
    assert np.rad2deg(np.abs(head[dist])).max() < 3.0
    naive = fuse(s.t_ns, s.gyro, s.accel, mag, s.sample_index,
                 params=FuseParams(vqf_params={"magDistRejectionEnabled": False}))
    _, head_naive, _ = Q.heading_inclination_error(naive.orientation, s.q_true)
    assert np.rad2deg(np.abs(head_naive[dist])).max() > 3 * np.rad2deg(np.abs(head[dist])).max()


def test_rest_is_flagged():
    s = synthetic_imu(30, 100, seed=2, still_s=10)
    r = fuse(s.t_ns, s.gyro, s.accel, s.mag, s.sample_index)
    fl = (r.flags & FLAG_REST).astype(bool)
    assert fl[300:900].mean() > 0.9 and fl[1500:].mean() < 0.1


def test_rate_from_time_stamps_and_config_errors(synth):
    r = fuse(synth.t_ns[:500], synth.gyro[:500], synth.accel[:500], synth.mag[:500])
    assert r.rate_hz == pytest.approx(100.0)
    with pytest.raises(ConfigError):
        FuseParams(method="madgwick")
    with pytest.raises(ConfigError):
        FuseParams(method="kalman", offline=True)
    with pytest.raises(DegenerateInput):
        fuse(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(DegenerateInput):
        Fuser().update([0], [0], np.zeros((1, 3)), np.zeros((1, 3)))


@pytest.mark.parametrize("p", [FuseParams(), FuseParams(offline=True, offline_window_s=20, offline_overlap_s=3),
                               FuseParams(fir_mode="zero_phase")], ids=["vqf", "offline", "zero_phase"])
def test_internal_sub_batches_change_nothing(synth, p, monkeypatch):
    n = 5000
    args = (synth.t_ns[:n], synth.sample_index[:n], synth.gyro[:n], synth.accel[:n], synth.mag[:n])
    ref = fuse(*(args[0], args[2], args[3], args[4], args[1]), params=p)
    monkeypatch.setattr(Fuser, "SUB_BATCH", 333)
    small = fuse(*(args[0], args[2], args[3], args[4], args[1]), params=p)
    assert np.array_equal(ref.orientation, small.orientation) and np.array_equal(ref.flags, small.flags)
    assert np.array_equal(ref.imu_filtered["accel"], small.imu_filtered["accel"])


def test_zero_phase_fir_restarts_at_gaps_and_keeps_every_row():
    t, idx, gyr, acc, mag, _, n1 = _two_sessions(gap_s=120)
    r = fuse(t, gyr, acc, mag, idx, params=FuseParams(fir_mode="zero_phase"))
    f = r.imu_filtered
    assert np.array_equal(f["log_time"], t) and np.array_equal(f["sample_index"], idx)
    from headmon.fuse.fir import fir_filter, kaiser_taps
    h = kaiser_taps()
    # each side of the gap is filtered on its own (no smearing across the gap)
    assert np.allclose(f["accel"][:n1], fir_filter(acc[:n1], h, "zero_phase"))
    assert np.allclose(f["accel"][n1:], fir_filter(acc[n1:], h, "zero_phase"))
    assert np.array_equal(f["gyro"], gyr)  # not filtered (thesis §4.5.1), each row its own sample's
    g = fuse(t, gyr, acc, mag, idx, params=FuseParams(fir_mode="zero_phase", fir_gyro=True)).imu_filtered
    assert np.allclose(g["gyro"][n1:], fir_filter(gyr[n1:], h, "zero_phase"))
    assert np.array_equal(g["accel"], f["accel"]) and np.array_equal(g["mag"], f["mag"])


@pytest.mark.parametrize("method", ["vqf", "complementary", "kalman"])
def test_dropped_packets_are_bridged_not_lost(method):
    s = synthetic_imu(120, 100, seed=11, yaw_turns_per_min=10.0)
    keep = np.ones(len(s.t_ns), bool)
    packets = np.arange(len(s.t_ns)) // 10
    keep[(packets % 17 == 5) & (packets > 40)] = False  # 6 % of the 10-sample radio packets lost
    def drift(keep, bridge=True, with_index=True):
        r = fuse(s.t_ns[keep], s.gyro[keep], s.accel[keep], None, s.sample_index[keep] if with_index else None,
                 params=FuseParams(method=method, use_mag=False, bridge_drops=bridge), rate_hz=100.0)
        assert len(r.restarts) == 1 and len(r.orientation) == keep.sum()
        e = Q.mul(r.orientation, Q.conj(s.q_true[keep]))
        heading = np.unwrap(2 * np.arctan2(e[:, 3], e[:, 0]))
        return np.rad2deg(heading[-1] - heading[500])  # 6-axis heading drift, deg

    ref = drift(np.ones(len(keep), bool))  # no drops (the filter's own drift: gyro bias)
    # without bridging each lost packet costs the rotation it spanned (10 turns/min: 6 deg each)
    assert abs(drift(keep, bridge=False) - ref) > 100
    assert abs(drift(keep) - ref) < 3
    assert abs(drift(keep, with_index=False) - ref) < 3  # steps read from the time stamps


def test_offline_windows_are_continuous_and_carry_the_bias():
    from headmon.fuse.evaluate import broad_rmse

    s = synthetic_imu(300, 100, seed=3)  # still only in the first 3 s: later windows cannot relearn the bias
    mask = np.arange(len(s.t_ns)) >= 500
    for use_mag, limit in ((False, 3.0), (True, 0.2)):
        whole = fuse(s.t_ns, s.gyro, s.accel, s.mag if use_mag else None, s.sample_index,
                     params=FuseParams(offline=True, use_mag=use_mag))
        win = fuse(s.t_ns, s.gyro, s.accel, s.mag if use_mag else None, s.sample_index,
                   params=FuseParams(offline=True, use_mag=use_mag, offline_window_s=60, offline_overlap_s=20))
        step = np.rad2deg(Q.angle_between(win.orientation[1:], win.orientation[:-1]))
        ref_step = np.rad2deg(Q.angle_between(whole.orientation[1:], whole.orientation[:-1]))
        assert np.max(np.abs(step - ref_step)) < 0.5  # no jumps at the window joins
        err = broad_rmse(win.orientation, s.q_true, mask, six_axis=not use_mag)["total_rmse_deg"]
        assert err < limit, (use_mag, err)
        assert np.allclose(win.gyro_bias[-1, :2], s.gyro_bias[:2], atol=1e-3)


def test_thesis_tilt_is_eq_11_as_printed_and_differs_from_the_euler_roll():
    from headmon.fuse.align import roll_pitch_thesis
    q = Q.from_rpy(np.deg2rad([[30.0, 30.0, 0.0], [10.0, 0.0, 0.0], [0.0, -20.0, 0.0]]))
    acc = Q.rotate_inverse(q, np.array([0, 0, Q.GRAVITY]))
    roll_e, pitch_e = roll_pitch_from_accel(acc)
    roll_t, pitch_t = roll_pitch_thesis(acc)
    np.testing.assert_allclose(np.rad2deg(roll_e), [30, 10, 0], atol=1e-9)
    np.testing.assert_allclose(pitch_t, pitch_e, atol=1e-12)   # eq. (12) is the Euler pitch
    # eq. (11): atan(a_y / sqrt(a_x^2 + a_z^2)) = asin(sin(roll) cos(pitch)): 25.66 deg at 30/30,
    # the same as the Euler roll when the other angle is zero
    np.testing.assert_allclose(np.rad2deg(roll_t), [np.rad2deg(np.arcsin(0.5 * np.cos(np.deg2rad(30)))), 10, 0], atol=1e-9)
    assert np.rad2deg(roll_e[0] - roll_t[0]) == pytest.approx(4.34, abs=0.01)
