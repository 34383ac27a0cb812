"""Accuracy against the simulator's truth (headmon.simulate skate sessions, several seeds,
clean and noisy). Figures are stated in pipeline/laps/ACCURACY.md; the limits here are the
issue's (half-lap speed) or the measured figures with margin (Kalman speed, inclination)."""
import functools

import numpy as np
import pytest

import headmon.simulate as sim
from headmon import quat as Q
from headmon.device import counts_to_si
from headmon.laps.core import LapsParams, analyse

SEEDS = (1, 2, 3, 4, 5, 6)
# noise: "clean" = no white noise (deterministic errors only: quantisation); "noisy" = the
# simulator's sensor noise; "heavy" = plus 0.5 m/s^2 and 0.02 rad/s white noise per sample
# (about 20x the device's accelerometer noise)
VARIANTS = ("clean", "noisy", "heavy")


@functools.lru_cache(maxsize=None)
def session(seed, variant, laps=4):
    s = sim.simulate("skate", seed=seed, errors=False, noise=variant != "clean", laps=laps)
    a, g, m = counts_to_si(np.asarray(s.raw), s.descriptor)
    if variant == "heavy":
        rng = np.random.default_rng(1000 + seed)
        a = a + 0.5 * rng.standard_normal(a.shape)
        g = g + 0.02 * rng.standard_normal(g.shape)
    return s, a, g, m


@functools.lru_cache(maxsize=None)
def result(seed, variant, passes=3):
    s, a, g, m = session(seed, variant)
    return analyse(s.t_ns, g, a, m, sample_index=s.sample_index, params=LapsParams(passes=passes))


def truth_half_laps(seed, variant):
    s = session(seed, variant)[0]
    hl = s.truth_meta["half_laps"]
    return (np.array([h["t_start_s"] for h in hl]), np.array([h["t_end_s"] for h in hl]),
            np.array([h["mean_speed_mps"] for h in hl]))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("seed", SEEDS)
def test_every_true_half_lap_is_found_exactly_once(seed, variant):
    r = result(seed, variant)
    ts, te, _ = truth_half_laps(seed, variant)
    t0 = (r.t_ns[0] - session(seed, variant)[0].start_time_ns) / 1e9
    s_est = (np.array(r.table["t_start_ns"]) - r.t_ns[0]) / 1e9 + t0
    e_est = (np.array(r.table["t_end_ns"]) - r.t_ns[0]) / 1e9 + t0
    assert len(s_est) == len(ts), (np.round(s_est, 2), np.round(ts, 2))
    # matched one to one: each detected half lap within 0.25 s of its true start and end
    assert np.max(np.abs(s_est - ts)) < 0.25
    assert np.max(np.abs(e_est - te)) < 0.25
    assert list(r.table["half_lap"]) == list(range(1, len(ts) + 1))


def speed_errors(variants=VARIANTS):
    errs = []
    for seed in SEEDS:
        for v in variants:
            _, _, vt = truth_half_laps(seed, v)
            ve = np.array(result(seed, v).table["speed_mps"])
            errs.append(np.abs(ve / vt - 1))
    return np.concatenate(errs)


def test_half_lap_speed_error_mean_2pct_max_5pct():
    e = speed_errors()
    print(f"half-lap speed error: mean {100 * e.mean():.2f} %, max {100 * e.max():.2f} % ({len(e)} half laps)")
    assert e.mean() <= 0.02
    assert e.max() <= 0.05
    # and clearly better than the thesis's 4 % / 12 % (Table 5.3) on clean and noisy sessions
    e2 = speed_errors(("clean", "noisy"))
    assert e2.mean() < 0.01 and e2.max() < 0.03


@pytest.mark.parametrize("variant", VARIANTS)
def test_kalman_speed_rmse_beats_integration(variant):
    k, i, i1 = [], [], []
    for seed in SEEDS:
        s = session(seed, variant)[0]
        r = result(seed, variant)
        v = s.truth["speed"]
        k.append(np.sqrt(np.mean((r.speed - v) ** 2)))
        i.append(np.sqrt(np.mean((r.speed_integrated - v) ** 2)))
        i1.append(np.sqrt(np.mean((r.speed_integrated_first - v) ** 2)))
    print(f"{variant}: Kalman speed RMSE mean {np.mean(k):.3f} max {np.max(k):.3f} m/s; integration alone "
          f"(corrected forward acceleration) mean {np.mean(i):.2f} m/s, (first pass) {np.mean(i1):.1f} m/s")
    assert np.max(k) < 0.3           # measured max 0.22 m/s (pipeline/laps/ACCURACY.md)
    assert np.all(np.array(k) < np.array(i))
    assert np.mean(k) < np.mean(i) / 3
    assert np.all(np.array(i1) > 10 * np.array(k))


@pytest.mark.parametrize("variant", ("clean", "noisy"))
def test_skating_aware_pass_cuts_inclination_error(variant):
    first, second = [], []
    for seed in SEEDS:
        s = session(seed, variant)[0]
        r = result(seed, variant)
        sl = slice(int(5 * r.rate_hz), None)
        q_true = s.truth["quat"]
        first.append(np.degrees(np.sqrt(np.mean(Q.heading_inclination_error(r.orientation_first, q_true)[2][sl] ** 2))))
        second.append(np.degrees(np.sqrt(np.mean(Q.heading_inclination_error(r.orientation, q_true)[2][sl] ** 2))))
    print(f"{variant}: inclination RMSE first pass {np.mean(first):.2f} deg, skating-aware {np.mean(second):.2f} deg")
    assert np.all(np.array(second) < np.array(first) / 8)
    assert np.mean(second) < 1.0     # measured 0.55 deg
    assert np.max(second) < 1.5
    assert np.mean(first) > 9        # the problem is real: general VQF ~12 deg


def test_roll_and_pitch_in_the_curves_are_right_after_the_second_pass():
    s = session(1, "noisy")[0]
    r = result(1, "noisy")
    curve = np.abs(r.boundaries.yaw_rate) > 0.5
    rpy_t = Q.to_rpy(s.truth["quat"])
    for qq, lim in ((r.orientation_first, None), (r.orientation, 1.5)):
        e = np.degrees(np.abs(Q.to_rpy(qq)[curve, :2] - rpy_t[curve, :2]))
        if lim is None:
            first = e.mean(axis=0)
        else:
            assert np.all(e.mean(axis=0) < lim)
            assert np.all(e.mean(axis=0) < first)


def test_track_position_and_half_lap_per_sample():
    s = session(2, "noisy")[0]
    r = result(2, "noisy")
    moving = s.truth["speed"] > 3
    d = np.angle(np.exp(1j * 2 * np.pi * (r.track_position - s.truth["track_position"]) / 111.12)) * 111.12 / (2 * np.pi)
    print(f"track position error: median {np.median(np.abs(d[moving])):.2f} m, 95 % {np.percentile(np.abs(d[moving]), 95):.2f} m")
    assert np.percentile(np.abs(d[moving]), 95) < 3.0
    agree = np.mean(r.half_lap[moving] == s.truth["half_lap"][moving])
    assert agree > 0.97


def test_half_lap_table_columns_are_sane():
    r = result(3, "noisy")
    tab = r.table
    n = r.n_half_laps
    for k in ("t_start_ns", "t_end_ns", "duration_s", "distance_m", "speed_mps", "kalman_speed_mean_mps",
              "kalman_speed_sd_mps", "peak_lateral_accel_mps2", "roll_range_deg", "pitch_range_deg",
              "stroke_rate_spm"):
        assert len(tab[k]) == n, k
    assert np.all(np.array(tab["t_end_ns"]) > np.array(tab["t_start_ns"]))
    assert np.allclose(np.array(tab["distance_m"]), 55.56)
    v = np.array(tab["speed_mps"])
    assert np.allclose(np.array(tab["kalman_speed_mean_mps"])[1:], v[1:], rtol=0.05)
    # centripetal ~ v^2 / r in the curves
    peak = np.array(tab["peak_lateral_accel_mps2"])
    assert np.all((peak[1:] > 0.7 * v[1:] ** 2 / 8.5) & (peak[1:] < 1.8 * v[1:] ** 2 / 8.5))
    # the simulator's stride is 0.7-0.9 Hz (faster in curves): 2 pushes per stride
    sr = np.array(tab["stride_rate_hz"])[1:]
    assert np.all((sr > 0.6) & (sr < 1.1))
    assert np.allclose(np.array(tab["stroke_rate_spm"]), 120 * np.array(tab["stride_rate_hz"]), equal_nan=True)


def test_session_without_skating_gives_empty_table_and_message():
    s = sim.simulate("static", seed=1, duration=60, errors=False)
    a, g, m = counts_to_si(np.asarray(s.raw), s.descriptor)
    r = analyse(s.t_ns, g, a, m, sample_index=s.sample_index)
    assert r.n_half_laps == 0
    assert r.messages and "no skating" in r.messages[0]
    assert all(len(v) == 0 for v in r.table.values())
    assert np.all(r.half_lap == 0)


def test_start_offset_moves_the_start_line():
    from headmon.laps import make_track
    s, a, g, m = session(2, "noisy")
    r0 = result(2, "noisy")
    r = analyse(s.t_ns, g, a, m, sample_index=s.sample_index, track=make_track("short", start_offset_m=10.0))
    # the standing start is taken to be on the start line, 10 m past a curve exit: the first
    # half lap is 10 m shorter, positions are counted from the start line
    assert r.table["distance_m"][0] == pytest.approx(55.56 - 10)
    assert r.table["distance_m"][1] == pytest.approx(55.56)
    after = r.t_ns >= r.table["t_end_ns"][0]  # after the first exit (before it, both stand on their start line)
    d = np.mod(r.track_position - (r0.track_position - 10.0) + 55.56, 111.12) - 55.56
    assert np.percentile(np.abs(d[after]), 99) < 0.5
    pre = r.track_position[r.t_ns < r.table["t_start_ns"][0]]
    assert np.all(np.minimum(pre, 111.12 - pre) < 0.5)
    assert np.allclose(r.table["t_start_ns"], r0.table["t_start_ns"])


def test_wrong_track_is_reported():
    from headmon.laps import make_track
    s, a, g, m = session(1, "noisy")
    r = analyse(s.t_ns, g, a, m, sample_index=s.sample_index, track=make_track("long"))
    assert r.n_half_laps == 0 and "--track" in r.messages[0]
    r = analyse(s.t_ns, g, a, m, sample_index=s.sample_index, track=make_track("short", radius_m=5.0))
    assert any("radius of about 8" in x for x in r.messages)


def test_two_skating_bouts_with_a_rest_between():
    """Two efforts with standing starts and 20 s standing between: each bout's half laps,
    including both standing starts, and no half lap across the rest."""
    A, a1, g1, m1 = session(1, "noisy")
    B, a2, g2, m2 = session(2, "noisy")
    rest = 2000
    a = np.vstack([a1, np.repeat(a1[-1:], rest, 0), a2])
    g = np.vstack([g1, np.zeros((rest, 3)), g2])
    m = np.vstack([m1, np.repeat(m1[-1:], rest, 0), m2])
    t_ns = A.start_time_ns + np.arange(len(a), dtype=np.int64) * 10_000_000
    r = analyse(t_ns, g, a, m, rate_hz=100.0)
    vt = np.array([h["mean_speed_mps"] for h in A.truth_meta["half_laps"] + B.truth_meta["half_laps"]])
    v = np.array(r.table["speed_mps"])
    assert len(v) == len(vt)
    assert np.max(np.abs(v / vt - 1)) < 0.05
    assert r.table["start_source"].count("start") == 2
    assert sorted(set(r.table["bout"])) == [0, 1]
    vtrue = np.concatenate([A.truth["speed"], np.zeros(rest), B.truth["speed"]])
    assert np.sqrt(np.mean((r.speed - vtrue) ** 2)) < 0.3


def _drop(seed, loss=0.0, burst=10, gap_in_half_lap=None):
    s, a, g, m = session(seed, "noisy")
    n = len(a)
    keep = np.ones(n, bool)
    rng = np.random.default_rng(seed)
    if loss:
        for st in rng.choice(n, int(loss * n / burst), replace=False):
            keep[st:st + burst] = False
    hl = s.truth_meta["half_laps"]
    if gap_in_half_lap is not None:
        h = hl[gap_in_half_lap]
        i = int((h["t_start_s"] + h["t_end_s"]) / 2 * 100)
        keep[i:i + 200] = False
    r = analyse(s.t_ns[keep], g[keep], a[keep], m[keep], sample_index=s.sample_index[keep])
    ts = np.array([h["t_start_s"] for h in hl])
    vt = np.array([h["mean_speed_mps"] for h in hl])
    es = (np.array(r.table["t_start_ns"]) - s.start_time_ns) / 1e9
    j = np.array([int(np.argmin(np.abs(ts - x))) for x in es])
    return r, keep, j, np.abs(np.array(r.table["speed_mps"]) / vt[j] - 1), len(vt)


@pytest.mark.parametrize("seed", (1, 2, 3))
def test_bursty_sample_loss_is_bridged(seed):
    """5 % of the samples lost in bursts of 0.3 s (radio): every half lap, errors < 2.5 %."""
    r, keep, j, err, n_true = _drop(seed, loss=0.05, burst=30)
    assert list(j) == list(range(n_true))
    assert err.max() < 0.025
    assert len(r.speed) == keep.sum()
    assert any("gap(s)" in m for m in r.messages)


@pytest.mark.parametrize("seed", (1, 2))
def test_a_long_gap_drops_the_half_lap_it_falls_in(seed):
    """A 2 s hole in the middle of half lap 4: that half lap is not reported (its end points
    are fine, but its inside is unknown and the stage does not bridge gaps over 1 s); no two
    half laps are joined across it; the rest are found."""
    r, keep, j, err, n_true = _drop(seed, gap_in_half_lap=3)
    assert 3 not in j and len(j) == n_true - 1 and len(set(j)) == len(j)
    assert np.all(np.array(r.table["duration_s"]) < 10)
    assert err.max() < 0.06
