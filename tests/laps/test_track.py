"""Track geometry: dimensions, curvature, tangent, map coordinates, options."""
import numpy as np
import pytest

from headmon.errors import ConfigError
from headmon.laps.track import Track, make_track


def test_short_track_dimensions_match_isu_and_simulator():
    t = make_track("short")
    assert t.length_m == pytest.approx(111.12)
    assert t.radius_m == 8.5
    assert t.straight_m == pytest.approx(28.856, abs=1e-3)
    assert 2 * t.straight_m + 2 * np.pi * t.radius_m == pytest.approx(111.12)
    assert t.half_lap_m == pytest.approx(55.56)
    try:  # the simulator's own constants, when it is installed
        from headmon.simulate import skate
    except ImportError:
        return
    assert t.radius_m == skate.RADIUS_M and t.straight_m == pytest.approx(skate.STRAIGHT_M)


def test_long_and_custom_tracks():
    lt = make_track("long")
    assert lt.length_m == 400 and lt.radius_m == 26.5
    assert lt.straight_m == pytest.approx((400 - 2 * np.pi * 26.5) / 2)
    c = make_track("150")
    assert c.length_m == 150 and c.radius_m == 8.5
    assert make_track("250m").radius_m == 26.5
    assert make_track("short", radius_m=8.0).straight_m == pytest.approx((111.12 - 2 * np.pi * 8) / 2)


@pytest.mark.parametrize("bad", ["fast", "-5", "0", "20"])
def test_bad_track_specs_are_config_errors(bad):
    with pytest.raises(ConfigError):
        make_track(bad)


def test_curvature_and_tangent_over_one_lap():
    t = Track()
    s = np.linspace(0, t.length_m, 20001)[:-1]
    k = t.curvature(s)
    # half the lap is curve (pi r of each half lap), curvature 1/r there
    assert np.mean(k > 0) == pytest.approx(2 * t.curve_m / t.length_m, abs=1e-3)
    assert set(np.round(np.unique(k), 6)) == {0.0, round(1 / 8.5, 6)}
    th = t.tangent_angle(s)
    assert th[0] == 0 and th[-1] == pytest.approx(2 * np.pi, abs=1e-3)
    assert np.all(np.diff(th) >= -1e-12)
    # curve exits: origin and half lap
    assert not t.in_curve(np.array([0.01, t.half_lap_m + 0.01])).any()
    assert t.in_curve(np.array([-0.01, t.half_lap_m - 0.01])).all()


def test_xy_is_a_closed_oval_with_the_right_length():
    t = Track()
    s = np.linspace(0, t.length_m, 100001)
    xy = t.xy(s)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert seg.sum() == pytest.approx(t.length_m, rel=1e-6)
    assert np.max(seg) < 1e-2  # continuous
    assert np.allclose(xy[0], xy[-1])
    # direction of the path equals the tangent angle
    d = np.diff(xy, axis=0)
    ang = np.arctan2(d[:, 1], d[:, 0])
    ref = t.tangent_angle(s[:-1] + np.diff(s) / 2)
    assert np.allclose(np.angle(np.exp(1j * (ang - ref))), 0, atol=1e-3)


def test_start_offset_positions():
    t = make_track("short", start_offset_m=10.0)
    assert t.from_start(10.0) == 0
    assert t.from_start(5.0) == pytest.approx(111.12 - 5)
    assert np.allclose(t.curve_exits_m, [101.12, 45.56])
