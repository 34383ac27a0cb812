"""Step events, cadence and window features on signals with known answers."""
from __future__ import annotations

import numpy as np
import pytest

from headmon.classify.features import FeatureParams, detect_events, extract, window_starts
from headmon.errors import DegenerateInput, InputError

G = 9.80665


def sine_walk(cadence_spm=110.0, depth_mg=350.0, fs=100.0, seconds=20.0):
    t = np.arange(int(seconds * fs)) / fs
    az = -depth_mg * 1e-3 * G * np.cos(2 * np.pi * cadence_spm / 60 * t)
    a = np.column_stack([np.zeros_like(t), np.zeros_like(t), az])
    return (np.round(t * 1e9).astype(np.int64) + 10**18), a


@pytest.mark.parametrize("cadence", [70.0, 100.0, 118.0, 165.0, 200.0])
def test_cadence_and_events_of_a_pure_step_oscillation(cadence):
    t, a = sine_walk(cadence)
    w, e = extract(t, a, np.zeros_like(a))
    np.testing.assert_allclose(w["cadence_spm"], cadence, rtol=0.02)  # 2 s windows
    assert np.all(w["step_regularity"] > 0.95)
    # one event per step, period = 60000/cadence ms, peak = the depth of the minima
    np.testing.assert_allclose(e["period_ms"][1:-1], 60000 / cadence, atol=10.1)  # 100 Hz: 10 ms steps
    np.testing.assert_allclose(e["peak_mg"][1:-1], 350, rtol=0.05)  # the 8 Hz low-pass takes 3 % at 3.3 Hz
    n_steps = 20 * cadence / 60
    assert abs(len(e["t_ns"]) - (n_steps - 1)) <= 1.5


def test_step_not_stride_when_left_and_right_differ():
    # alternate steps of different depth: the stride peak (2 steps) is the highest
    # autocorrelation, the cadence must still be the step rate
    fs, cad = 100.0, 96.0
    t = np.arange(2000) / fs
    f = cad / 60
    az = -G * 0.3 * np.cos(2 * np.pi * f * t) * (1 + 0.25 * np.cos(np.pi * f * t))
    a = np.column_stack([np.zeros_like(t), np.zeros_like(t), az])
    w, _ = extract((t * 1e9).astype(np.int64), a, np.zeros_like(a))
    np.testing.assert_allclose(np.median(w["cadence_spm"]), cad, rtol=0.02)


def test_energy_turn_rate_and_jerk_in_their_units():
    fs = 100.0
    t = np.arange(1000) / fs
    a = np.column_stack([np.sin(2 * np.pi * t), np.zeros_like(t), 2 * np.sin(2 * np.pi * 2 * t)])
    g = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, np.radians(30.0))])
    w, _ = extract((t * 1e9).astype(np.int64), a, g)
    np.testing.assert_allclose(w["acc_rms_e"], 1 / np.sqrt(2), rtol=0.01)
    np.testing.assert_allclose(w["acc_rms_u"], 2 / np.sqrt(2), rtol=0.01)
    np.testing.assert_allclose(w["acc_rms_h"], 1 / np.sqrt(2), rtol=0.01)
    np.testing.assert_allclose(w["turn_rate_dps"], 30.0, rtol=1e-9)
    np.testing.assert_allclose(w["gyro_rms_z"], np.radians(30), rtol=1e-9)
    jerk = np.sqrt((2 * np.pi) ** 2 / 2 + (2 * 2 * 2 * np.pi) ** 2 / 2)  # m/s^3
    np.testing.assert_allclose(w["jerk_rms"], jerk, rtol=0.02)


def test_turn_rate_uses_the_world_vertical_when_orientation_is_given():
    from headmon import quat

    fs = 100.0
    n = 500
    t = (np.arange(n) / fs * 1e9).astype(np.int64)
    q = np.tile(quat.from_axis_angle([1.0, 0, 0], np.pi / 2), (n, 1))  # body y points up
    g = np.tile([0.0, 0.5, 0.0], (n, 1))
    w, _ = extract(t, np.zeros((n, 3)), g, q)
    np.testing.assert_allclose(w["turn_rate_dps"], np.degrees(0.5))
    np.testing.assert_allclose(w["gyro_rms_h"], 0, atol=1e-12)


def test_windows_are_two_seconds_and_gaps_drop_windows():
    t, a = sine_walk(seconds=10)
    ts, te, i0, n = window_starts(t)
    assert len(ts) == 5 and n == 200 and np.all(te - ts == 2_000_000_000)
    keep = (t < t[0] + 3_000_000_000) | (t > t[0] + 5_500_000_000)  # 2.5 s gap
    ts2, *_ = window_starts(t[keep])
    assert len(ts2) == 3
    ts3, te3, *_ = window_starts(t, FeatureParams(window_s=2.0, hop_s=1.0))
    assert len(ts3) == 9


def test_session_shorter_than_one_window_is_a_clear_error():
    t, a = sine_walk(seconds=1.5)
    with pytest.raises(DegenerateInput, match=r"1\.50 s long, shorter than one 2 s window"):
        extract(t, a, np.zeros_like(a))


def test_shape_mismatch_is_a_clear_error():
    t, a = sine_walk(seconds=4)
    with pytest.raises(InputError, match="must both be"):
        extract(t, a, np.zeros((3, 3)))


def test_offset_in_gravity_free_data_does_not_change_events():
    t, a = sine_walk(seconds=10)
    e0 = detect_events(t, a)
    e1 = detect_events(t, a + [0, 0, 0.3])  # 30 mg left over from an imperfect orientation
    assert len(e0["t_ns"]) == len(e1["t_ns"])
    np.testing.assert_allclose(e0["peak_mg"], e1["peak_mg"], atol=3)


def test_events_are_upward_peaks_one_per_step(synth_fn):
    walk = synth_fn("walk", 30, seed=1, cadence_spm=110)
    run = synth_fn("run", 30, seed=2, cadence_spm=170)
    ew = detect_events(walk["t_ns"], walk["accel_world"])
    er = detect_events(run["t_ns"], run["accel_world"])
    assert np.median(ew["period_ms"]) == pytest.approx(60000 / 110, abs=15)
    assert np.median(er["period_ms"]) == pytest.approx(60000 / 170, abs=15)
    assert np.mean(er["peak_mg"]) > 2 * np.mean(ew["peak_mg"])
    # "down" finds the minima instead: free fall between running steps is close to -1 g
    ed = detect_events(run["t_ns"], run["accel_world"], FeatureParams(polarity="down"))
    assert 900 < np.median(ed["peak_mg"]) < 1200
