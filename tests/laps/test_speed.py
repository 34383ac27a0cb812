"""Speed per half lap and the Kalman filter on known signals."""
import numpy as np
import pytest

from headmon.laps.speed import SpeedParams, distance_fixes, half_lap_speeds, integrate_speed, kalman_speed


def test_half_lap_speeds():
    assert np.allclose(half_lap_speeds([0.0, 5.0, 12.0], 55.56), [55.56 / 5, 55.56 / 7])
    assert len(half_lap_speeds([1.0], 55.56)) == 0


def _profile(seed=0, bias=0.15, noise=0.5):
    rng = np.random.default_rng(seed)
    rate = 100.0
    t = np.arange(0, 80, 1 / rate)
    v = 7.5 + 0.8 * np.sin(2 * np.pi * t / 23) + 0.3 * np.sin(2 * np.pi * t / 7)
    a = np.gradient(v, t)
    d = np.concatenate([[0], np.cumsum(0.5 * (v[1:] + v[:-1]) / rate)])
    L2 = 55.56
    tb = np.interp(np.arange(1, int(d[-1] // L2) + 1) * L2, d, t)
    a_meas = a + bias + noise * rng.standard_normal(len(t))
    return t, v, a_meas, tb, L2


def test_kalman_speed_beats_integration_and_tracks_truth():
    t, v, a_meas, tb, L2 = _profile()
    ft, fd, fs, resets = distance_fixes(tb, np.arange(len(tb)) * L2, np.zeros(len(tb), int), None, 26.7)
    est = kalman_speed(t, a_meas, ft, fd, fs, params=SpeedParams())
    m = t > tb[0]
    rmse = np.sqrt(np.mean((est.speed[m] - v[m]) ** 2))
    v_int = integrate_speed(t, a_meas, v0=v[0])
    rmse_int = np.sqrt(np.mean((v_int[m] - v[m]) ** 2))
    assert rmse < 0.25
    assert rmse < rmse_int / 5
    # the distance fixes are met and the variance is positive and bounded
    assert np.allclose(np.interp(tb, t, est.distance), np.arange(len(tb)) * L2, atol=1.0)
    assert np.all(est.variance[m] > 0) and np.all(est.variance[m] < 1.0)
    # the bias is learnt
    assert np.median(est.bias[m]) == pytest.approx(0.15, abs=0.1)


def test_causal_filter_is_worse_than_smoothed_but_sane():
    t, v, a_meas, tb, L2 = _profile(seed=1)
    ft, fd, fs, _ = distance_fixes(tb, np.arange(len(tb)) * L2, np.zeros(len(tb), int), None, 26.7)
    m = t > tb[3]  # the causal filter needs a few half laps to learn speed and bias
    smooth = kalman_speed(t, a_meas, ft, fd, fs)
    causal = kalman_speed(t, a_meas, ft, fd, fs, params=SpeedParams(causal=True))
    e_s = np.sqrt(np.mean((smooth.speed[m] - v[m]) ** 2))
    e_c = np.sqrt(np.mean((causal.speed[m] - v[m]) ** 2))
    print(e_s, e_c)
    assert e_s < e_c < 1.0


def test_zero_speed_updates_hold_a_still_skater_at_zero():
    rate = 100.0
    t = np.arange(0, 30, 1 / rate)
    a = 0.3 + 0.2 * np.random.default_rng(2).standard_normal(len(t))  # biased, noisy, no motion
    est = kalman_speed(t, a, [], [], [], still=np.ones(len(t), bool))
    assert np.max(np.abs(est.speed)) < 0.1
    assert np.max(np.abs(integrate_speed(t, a))) > 5


def test_bout_reset_releases_the_distance():
    L2 = 55.56
    tb = np.array([10.0, 17.0, 24.0, 60.0, 67.0])
    bout = np.array([0, 0, 0, 1, 1])
    ft, fd, fs, resets = distance_fixes(tb, np.arange(5) * L2, bout, None, 26.7)
    assert list(resets) == [60.0]
    t = np.arange(0, 80, 0.01)
    v = np.where((t > 24) & (t < 60), 2.0, L2 / 7)  # slow between bouts: distance there unknown
    est = kalman_speed(t, np.zeros(len(t)), ft, fd, fs, reset_t_s=resets)
    assert np.mean(est.speed[(t > 61) & (t < 66)]) == pytest.approx(L2 / 7, rel=0.05)
    assert np.mean(est.speed[(t > 11) & (t < 23)]) == pytest.approx(L2 / 7, rel=0.05)
    del v
