"""Activity scopes, too-short scopes, yaw head turns, gaps and left-out samples, through the
CLI on fused MCAP files written with the project's writer."""
from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

NS = 10_000_000  # one sample period at 100 Hz


def _rows(path):
    return {(r["scope"], r["signal"]): r for r in pq.read_table(path).to_pylist()}


def _quiet(n, rng, sd=0.5):
    return rng.standard_normal((n, 3)) * sd


def test_activity_scopes_and_a_too_short_one(synth, run_main, tmp_path):
    """Five minutes of 'walk' (yaw SD 40 deg/s), five of 'still' (SD 2), a 6 s 'jump' inside
    the walk and a minute outside every window: each scope sees only its own samples."""
    rng = np.random.default_rng(3)
    fs, n_w, n_s, n_out = 100, 30000, 30000, 6000
    n = n_w + n_s + n_out
    yaw = np.concatenate([synth.two_power_law(n_w, fs, 40.0, 3.0, -0.3, -3.5, rng),
                          synth.two_power_law(n_s, fs, 2.0, 3.0, -0.3, -3.5, rng),
                          synth.two_power_law(n_out, fs, 100.0, 3.0, -0.3, -3.5, rng)])
    ang = _quiet(n, rng)
    ang[:, 2] = yaw
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    src = synth.write_fused(tmp_path / "a.fused.mcap", t, ang, _quiet(n, rng, 0.1))
    # 2 s windows; samples 20000-20600 (6 s) are 'jump'
    starts = t[0] + np.arange(0, n_w + n_s, 200, dtype=np.int64) * NS
    labels = np.where(np.arange(len(starts)) * 200 < n_w, "walk", "still").astype(object)
    labels[100:103] = "jump"
    yaw_walk = np.delete(yaw[:n_w], np.s_[20000:20600])
    act = synth.write_activities(tmp_path / "act.parquet", starts, starts + 200 * NS, labels)
    code, _, err = run_main("stats", src, "--activities", act, "-o", tmp_path / "s.parquet")
    assert code == 0, err
    rows = _rows(tmp_path / "s.parquet")
    assert {s for s, _ in rows} == {"all", "walk", "still", "jump"}
    assert rows["walk", "angvel_z"]["n_samples"] == n_w - 600
    assert rows["walk", "angvel_z"]["sd"] == pytest.approx(np.std(yaw_walk), rel=1e-9)
    assert rows["still", "angvel_z"]["sd"] == pytest.approx(2.0, rel=0.03)
    assert rows["all", "angvel_z"]["sd"] == pytest.approx(np.std(yaw), rel=1e-9)
    jump = rows["jump", "angvel_z"]
    assert jump["n_samples"] == 600 and jump["duration_s"] == pytest.approx(6.0)
    assert np.isnan(jump["sd"]) and np.isnan(jump["psd_transition_hz"]) and "too little data" in jump["note"]
    assert rows["walk", "angvel_z"]["note"] is None
    # --min-duration lowers the bar
    code, _, err = run_main("stats", src, "--activities", act, "-o", tmp_path / "s5.parquet", "--min-duration", "5")
    assert code == 0, err
    assert _rows(tmp_path / "s5.parquet")["jump", "angvel_z"]["sd"] == pytest.approx(np.std(yaw[20000:20600]),
                                                                                      rel=1e-9)


def _min_jerk_turn(angle_deg, dur_s, fs=100):
    """Yaw rate (deg/s) of a minimum-jerk turn: peak 1.875 x angle / duration."""
    s = np.arange(int(dur_s * fs)) / (dur_s * fs)
    return angle_deg / dur_s * 30 * s ** 2 * (1 - s) ** 2


def test_yaw_head_turns_are_counted_with_their_peak_and_angle(synth, run_main, tmp_path):
    """Ten minutes: 20 turns of +60 deg in 1 s (peak 112.5 deg/s) and 10 of -90 deg in 1.2 s
    (peak 140.6 deg/s) on 1 deg/s noise, plus 40 sways of 8 deg (below the amplitude limit)."""
    rng = np.random.default_rng(5)
    n = 60000
    ang = _quiet(n, rng, 1.0)
    for k in range(30):
        a = 1000 + k * 1900
        r = _min_jerk_turn(60, 1.0) if k % 3 else -_min_jerk_turn(90, 1.2)
        ang[a:a + len(r), 2] += r
    for k in range(40):
        a = 1900 + k * 1400
        ang[a:a + 50, 2] += _min_jerk_turn(8, 0.5) * (-1) ** k   # peak 30 deg/s: below the threshold
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    src = synth.write_fused(tmp_path / "t.fused.mcap", t, ang, _quiet(n, rng, 0.1))
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet")
    assert code == 0, err
    r = _rows(tmp_path / "s.parquet")["all", "angvel_z"]
    assert r["turns_n"] == 30
    assert r["turns_per_h"] == pytest.approx(30 / (n / 100 / 3600))
    assert r["turn_amp_p50_deg"] == pytest.approx(60, rel=0.03)
    assert r["turn_amp_p95_deg"] == pytest.approx(90, rel=0.03)
    assert r["turn_peak_p50_dps"] == pytest.approx(112.5, rel=0.03)
    assert r["turn_peak_p95_dps"] == pytest.approx(140.6, rel=0.03)
    # the other signals carry no turn figures
    assert _rows(tmp_path / "s.parquet")["all", "angvel_x"]["turns_n"] is None
    # a higher threshold leaves only the 90-degree turns
    code, _, _ = run_main("stats", src, "-o", tmp_path / "s2.parquet", "--turn-threshold", "130")
    assert _rows(tmp_path / "s2.parquet")["all", "angvel_z"]["turns_n"] == 10


def test_no_spectrum_segment_spans_a_gap_and_flagged_samples_are_left_out(synth, run_main, tmp_path):
    """Two stretches of 3000 and 2500 samples with a 2 s gap: 512-sample segments at a hop of
    256 fit 10 and 8 times, 18 in all (a segment across the gap would make 20); 100 samples
    flagged as initialising are left out of every figure."""
    from headmon.fuse.core import FLAG_INIT

    rng = np.random.default_rng(7)
    n1, n2 = 3000, 2500
    n = n1 + n2
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    t[n1:] += 2_000_000_000
    idx = np.arange(n, dtype=np.uint32)
    idx[n1:] += 200
    flags = np.zeros(n, np.uint8)
    ang = rng.standard_normal((n, 3)) * 10
    src = synth.write_fused(tmp_path / "g.fused.mcap", t, ang, _quiet(n, rng), sample_index=idx, flags=flags)
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet")
    assert code == 0, err
    r = _rows(tmp_path / "s.parquet")["all", "angvel_x"]
    assert r["psd_n_segments"] == 10 + 8 and r["n_samples"] == n
    flags[n1:n1 + 100] = FLAG_INIT
    ang[n1:n1 + 100] = 1e4   # what a converging filter might give: must not count
    src = synth.write_fused(tmp_path / "f.fused.mcap", t, ang, _quiet(n, rng), sample_index=idx, flags=flags)
    code, _, err = run_main("stats", src, "-o", tmp_path / "f.parquet")
    assert code == 0, err
    r = _rows(tmp_path / "f.parquet")["all", "angvel_x"]
    assert r["n_samples"] == n - 100
    assert r["sd"] == pytest.approx(np.std(np.delete(ang[:, 0], np.s_[n1:n1 + 100])), rel=1e-9)
    assert r["psd_n_segments"] == 10 + 8   # the 2400 samples after them still hold 8 segments
    assert r["p99"] < 100
