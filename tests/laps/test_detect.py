"""Half-lap detector on constructed signals: exits, noise, spurious dips, a missed curve,
a look around while standing, no skating."""
import numpy as np
import pytest

from headmon.laps.halflaps import DetectParams, detect_half_laps, lowpass
from headmon.laps.track import Track, make_track

TRACK = Track()
RATE = 100.0


def signals(n_half=8, v=8.0, seed=0, noise=0.0, stroke=1.5, pre_s=5.0, track=None):
    """Yaw rate and lateral acceleration of a skater at constant speed, with true exit times."""
    TRACK = track or globals()["TRACK"]
    rng = np.random.default_rng(seed)
    L2 = TRACK.half_lap_m
    dur = pre_s + n_half * L2 / v + 5.0
    t = np.arange(0, dur, 1 / RATE)
    d = np.clip(t - pre_s, 0, None) * v
    d = np.minimum(d, n_half * L2)
    s = np.mod(d, TRACK.length_m)
    moving = (t > pre_s) & (d < n_half * L2)
    kappa = lowpass(TRACK.curvature(s) * moving, RATE, 1.0)
    yaw = v * kappa + noise * 0.05 * rng.standard_normal(len(t))
    lat = v * v * kappa + stroke * np.sin(2 * np.pi * 0.8 * t) * moving + noise * rng.standard_normal(len(t))
    exits = pre_s + np.arange(1, n_half + 1) * L2 / v
    return t, lat, yaw, exits


def detect(t, lat, yaw, **kw):
    return detect_half_laps(t, lat, yaw, RATE, TRACK.radius_m, TRACK.straight_m, DetectParams(**kw))


@pytest.mark.parametrize("noise", [0.0, 0.5, 2.0])
def test_every_exit_found_once(noise):
    t, lat, yaw, exits = signals(noise=noise, seed=3)
    b = detect(t, lat, yaw)
    assert len(b.t_s) == len(exits)
    assert np.max(np.abs(b.t_s - exits)) < 0.1
    assert b.direction == 1
    assert len(b.pairs()) == len(exits) - 1
    assert b.period_s == pytest.approx(TRACK.half_lap_m / 8.0, rel=0.02)


def test_long_track():
    lt = make_track("long")
    t, lat, yaw, exits = signals(v=12.0, track=lt, noise=0.5)
    b = detect_half_laps(t, lat, yaw, RATE, lt.radius_m, lt.straight_m, DetectParams())
    assert len(b.t_s) == len(exits) and np.max(np.abs(b.t_s - exits)) < 0.15
    assert b.curve_radius_m == pytest.approx(26.5, rel=0.1)
    # the curves' radius tells a wrong --track (laps.core warns)
    assert detect(t, lat, yaw).curve_radius_m == pytest.approx(26.5, rel=0.1)


def test_clockwise_skating_is_detected_too():
    t, lat, yaw, exits = signals()
    b = detect(t, -lat, -yaw)
    assert b.direction == -1 and len(b.t_s) == len(exits)


def test_spurious_dips_on_the_straights_do_not_add_boundaries():
    t, lat, yaw, exits = signals(stroke=0.5)
    for e in exits[:-1]:  # deep dips in the middle of every straight
        m = np.abs(t - (e + 1.8)) < 0.3
        lat[m] -= 6.0
    for ev in ("lateral_exit", "lateral_min", "yaw_exit"):
        b = detect(t, lat, yaw, event=ev)
        assert len(b.t_s) == len(exits), ev


def test_missing_lateral_drop_falls_back_to_the_yaw_exit():
    t, lat, yaw, exits = signals()
    k = 3
    m = (t > exits[k] - 1.2) & (t < exits[k] + 2)
    lat[m] = 8.0 ** 2 / 8.5  # no lateral drop within the search window (e.g. a stuck axis)
    b = detect(t, lat, yaw)
    assert len(b.t_s) == len(exits)
    assert b.source[k] == "yaw_exit"
    assert abs(b.t_s[k] - exits[k]) < 0.3


def test_a_curve_split_by_a_pause_in_the_turning_is_filled_from_the_heading():
    t, lat, yaw, exits = signals()
    # in curve 4 the head's turning stops twice for 0.6 s (at a low rate the heading still
    # turns pi overall): with merge_s=0.3 and a 2 Hz yaw low-pass (so the pauses survive) the
    # pieces are separate runs, none half a turn: the fill logic must restore the boundary
    k = 3
    c0 = exits[k] - TRACK.curve_m / 8.0
    seg = (t >= c0 - 0.5) & (t < exits[k] + 0.5)
    total = np.sum(yaw[seg]) / RATE
    tt = t[seg] - t[seg][0]
    pattern = np.where(np.mod(tt, 1.4) < 0.8, 1.0, 0.0)
    lowpart = 0.1 * (1 - pattern)
    yaw[seg] = lowpart + pattern * (total - np.sum(lowpart) / RATE) / (np.sum(pattern) / RATE)
    b = detect(t, lat, yaw, merge_s=0.3, turn_cutoff_hz=2.0)
    assert len(b.t_s) == len(exits)
    assert list(b.source).count("filled") == 1
    assert abs(b.t_s[k] - exits[k]) < 0.5
    assert len(b.pairs()) == len(exits) - 1


def test_looking_around_while_standing_is_not_a_curve():
    t, lat, yaw, exits = signals(pre_s=20.0)
    # a quarter turn of the head and back while standing at t = 5..7 s, and a full pirouette at 10 s
    m = (t > 5) & (t < 6)
    yaw[m] += np.pi / 2
    yaw[(t > 6) & (t < 7)] -= np.pi / 2
    yaw[(t > 10) & (t < 12)] += np.pi  # 2 pi in 2 s
    b = detect(t, lat, yaw)
    assert len(b.t_s) == len(exits)
    assert b.t_s[0] > 20


def test_no_skating_gives_no_boundaries():
    t = np.arange(0, 60, 1 / RATE)
    rng = np.random.default_rng(1)
    b = detect(t, rng.standard_normal(len(t)) * 0.3, 0.3 * np.sin(0.5 * t))
    assert len(b.t_s) == 0 and len(b.pairs()) == 0


def test_too_short_input_is_empty_not_an_error():
    b = detect(np.arange(10) / RATE, np.zeros(10), np.zeros(10))
    assert len(b.t_s) == 0
