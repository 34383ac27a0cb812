"""The spectral description of `headmon stats` (issue 26) on signals of a known spectrum
(headmon.stats.synth: Gaussian processes of two power laws joined at 3 Hz, slopes -0.5 and
-3.5, alone, over a white floor, and with a gait peak at 1.8 Hz and two harmonics):

- over three seeds and 27 settings (Welch segments 2.56 / 5.12 / 10.24 s, 10 / 20 / 40 bins
  per decade, bands from 0.5 or 1 Hz to the default or 20 Hz) every figure lies inside its own
  95 % interval, the intervals hold the designed value in at least 85 % of the rows of each
  design (bench/bench_spectra.py over its 6 seeds measures 84.6-100 %, the README's table: the
  floor design's transition is the lowest), and the transition stays within 15 % of
  3 Hz (the old fit moved 1.1-9.6 Hz over such settings);
- the floor ends the band where the spectrum comes within 10x of it (11.5 Hz by design);
- the gait peak is found at its frequency and left out (the note says so), or reported;
- too little data gives NaN and a note, never an edge value;
- a 15 Hz and a 25 Hz recording run with the defaults through the CLI; the floor comes from
  fuse's still spans or from `calibrate noise` figures, and each row says which.
"""
from __future__ import annotations

import itertools
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon.stats import StatsAccumulator, StatsParams
from headmon.stats.spectrum import Welch, describe_spectrum
from headmon.stats.synth import designed_psd, gaussian_signal

FC, LO, HI, FLOOR, PEAK = 3.0, -0.5, -3.5, 1e-3, 1.8
DESIGNS = {"plain": {}, "floor": {"floor": FLOOR}, "gait": {"floor": FLOOR, "peak_hz": PEAK, "peak_level": 10.0}}
SETTINGS = list(itertools.product((2.56, 5.12, 10.24), (10, 20, 40), ((0.5, None), (1.0, None), (0.5, 20.0))))
SEEDS = (0, 1, 2)
FIGURES = {"psd_low_slope": (LO, "psd_low_slope_lo", "psd_low_slope_hi"),
           "psd_high_slope": (HI, "psd_high_slope_lo", "psd_high_slope_hi"),
           "psd_transition_hz": (FC, "psd_transition_lo_hz", "psd_transition_hi_hz")}


def _signals(rng, n, fs=100.0):
    x = rng.standard_normal((n, 8))
    for c, kw in enumerate(DESIGNS.values()):
        x[:, c] = gaussian_signal(n, fs, lambda f, kw=kw: designed_psd(f, FC, LO, HI, **kw), rng)
    return x


@pytest.fixture(scope="module")
def sweep():
    """{design: [(seed, setting, row)]}: 3 seeds x 27 settings of 600 s at 100 Hz. One Welch
    spectrum and bootstrap per seed and segment length (as StatsAccumulator.result makes them),
    described at each bin density and band; the accumulator's own path is the CLI tests'."""
    out = {d: [] for d in DESIGNS}
    n = 60000
    p = StatsParams()
    for seed in SEEDS:
        x = _signals(np.random.default_rng(seed), n)[:, :len(DESIGNS)]
        for seg in sorted({s[0] for s in SETTINGS}):
            w = Welch(len(DESIGNS), int(round(seg * 100)), 100.0)
            w.update(x, continues=False)
            psd = w.psd()
            boot = [w.bootstrap(p.bootstrap, np.random.default_rng([seed, c]), c) for c in range(len(DESIGNS))]
            for _seg, bpd, (flo, fhi) in (s for s in SETTINGS if s[0] == seg):
                for c, (d, kw) in enumerate(DESIGNS.items()):
                    floor = np.full(w.freqs_hz.size, kw.get("floor", 1e-12))
                    fig, notes = describe_spectrum(w.freqs_hz, psd[c], boot[c], floor, "designed", low_hz=flo,
                                                   high_hz=fhi or 25.0, bins_per_decade=bpd, n_segments=w.n_segments)
                    out[d].append((seed, (seg, bpd, flo, fhi), {**fig, "note": "; ".join(notes),
                                                                "psd_floor_source": "designed"}))
    return out


def test_figures_lie_in_their_intervals_and_the_intervals_hold_the_design(sweep):
    for d, rows in sweep.items():
        fitted = [r for _, _, r in rows if np.isfinite(r["psd_transition_hz"])]
        assert len(fitted) >= (len(rows) * 0.6 if d == "gait" else len(rows)), d
        for k, (truth, a, b) in FIGURES.items():
            est, lo, hi = (np.array([r[c] for r in fitted]) for c in (k, a, b))
            assert np.all(np.isfinite(lo) & np.isfinite(hi)), (d, k)
            assert np.all((lo <= est) & (est <= hi)), (d, k)
            cover = np.mean((lo <= truth) & (truth <= hi))
            assert cover >= 0.85, (d, k, cover)
        ft = np.array([r["psd_transition_hz"] for r in fitted])
        assert np.all(np.abs(ft / FC - 1) < 0.15), (d, ft.min(), ft.max())
        for r in fitted:
            assert r["psd_fit_r2"] > 0.95 and 0 < r["psd_fit_rms_dec"] < 0.2, d


def test_the_floor_ends_the_band(sweep):
    # designed: (f / 3)^-3.5 = 9 x 1e-3 at 11.5 Hz; the band ends at the first log bin within 10x
    for d in ("floor", "gait"):
        for _, _setting, r in sweep[d]:
            assert 9.5 < r["psd_band_high_hz"] < 13.0, (d, r["psd_band_high_hz"])
            assert "noise floor" in r["note"] and r["psd_floor_source"] == "designed"
            assert r["psd_floor_density"] == pytest.approx(FLOOR)
    for _, (_seg, _bpd, flo, fhi), r in sweep["plain"]:
        assert r["psd_band_high_hz"] == (fhi or 25.0) and r["psd_band_low_hz"] == flo


def test_the_gait_peak_is_found_and_left_out(sweep):
    for _, _s, r in sweep["gait"]:
        assert r["peak_hz"] == pytest.approx(PEAK, abs=0.2) and 0.1 < r["peak_share"] < 0.5
        assert "dominant peak at" in r["note"] and "left out of the power-law fit" in r["note"]
        if not np.isfinite(r["psd_transition_hz"]):   # at 2.56 s the peak's bins surround the transition
            assert any(w in r["note"] for w in ("not placed at this resolution", "no transition", "too few frequency "
                                                "bins")), r["note"]
    for d in ("plain", "floor"):
        assert not any(np.isfinite(r["peak_hz"]) for _, _s, r in sweep[d]), d
    # --gait-peak flag: reported, fitted with it, the note says so
    x = _signals(np.random.default_rng(0), 60000)
    acc = StatsAccumulator(100.0, params=StatsParams(gait_peak="flag"), noise_floor=(np.full(6, FLOOR), "designed"))
    acc.update(np.arange(60000, dtype=np.int64) * 10_000_000, x)
    cols, _ = acc.result()
    assert cols["peak_hz"][2] == pytest.approx(PEAK, abs=0.2) and "flagged" in cols["note"][2]
    assert np.isfinite(cols["psd_transition_hz"][2])


def _one(x, fs=100.0, **kw):
    acc = StatsAccumulator(fs, params=StatsParams(**kw))
    acc.update(np.arange(len(x), dtype=np.int64) * int(1e9 / fs), x)
    return acc.result()[0]


def test_too_little_data_gives_nan_and_a_note():
    rng = np.random.default_rng(5)
    x = _signals(rng, 2500)   # 25 s: 8 segments of 5.12 s
    cols = _one(x)
    assert cols["psd_n_segments"][0] == 8
    for c in range(3):
        assert all(np.isnan(cols[k][c]) for k in FIGURES), c
        assert "8 Welch segments < 10" in cols["note"][c]
    assert np.isfinite(cols["sd"][0])                       # the distribution is still there
    assert np.isfinite(_one(x, min_segments=8)["psd_transition_hz"][2])
    # a band too narrow for four bins either side of any breakpoint
    cols = _one(_signals(rng, 30000), fit_low_hz=1.0, fit_high_hz=1.5)
    assert np.isnan(cols["psd_transition_hz"][0]) and "too few frequency bins" in cols["note"][0]
    # one power law: the best breakpoint sits on the search's edge, reported as none
    y = gaussian_signal(30000, 100.0, lambda f: designed_psd(f, 50.0, -2.0, -2.0), rng)
    cols = _one(np.column_stack([y, _signals(rng, 30000)[:, 1:]]))
    assert np.isnan(cols["psd_transition_hz"][0]) and "no transition inside" in cols["note"][0]


def _rows(path):
    return {(r["scope"], r["signal"]): r for r in pq.read_table(path).to_pylist()}


@pytest.mark.parametrize("fs", [15.0, 25.0])
def test_low_rate_recordings_run_with_the_defaults(fs, synth, run_main, tmp_path):
    rng = np.random.default_rng(int(fs))
    n = int(600 * fs)
    sig = [gaussian_signal(n, fs, lambda f: designed_psd(f, 1.5, LO, HI, level=100.0), rng) for _ in range(6)]
    t = synth.T0 + np.round(np.arange(n) * 1e9 / fs).astype(np.int64)
    src = synth.write_fused(tmp_path / "low.fused.mcap", t, np.column_stack(sig[:3]), np.column_stack(sig[3:]) / 10,
                            fs=fs)
    code, out, err = run_main("stats", src, "-o", tmp_path / "s.parquet")
    assert code == 0, err
    r = _rows(tmp_path / "s.parquet")["all", "angvel_z"]
    assert r["psd_band_high_hz"] == pytest.approx(0.4 * fs)
    assert r["psd_transition_lo_hz"] <= r["psd_transition_hz"] <= r["psd_transition_hi_hz"]
    assert r["psd_transition_hz"] == pytest.approx(1.5, rel=0.15) and abs(r["psd_high_slope"] - HI) < 0.3
    assert "transition" in err and "95 %" in err


def _still_recording(synth, tmp_path, name="st"):
    """300 s of head motion (gyro white floor 0.01 (deg/s)^2/Hz) then 60 s still (the floor
    alone), with the still span in fusion.gyro_bias.spans as fuse lists it."""
    rng = np.random.default_rng(9)
    fs, n_move, n_still = 100.0, 30000, 6000
    n = n_move + n_still
    white = 0.01   # (deg/s)^2/Hz: sd sqrt(white fs / 2) = 0.71 deg/s
    ang = rng.standard_normal((n, 3)) * np.sqrt(white * fs / 2)
    for k in range(3):
        ang[:n_move, k] += gaussian_signal(n_move, fs, lambda f: designed_psd(f, FC, LO, HI, level=30.0), rng)
    lin = rng.standard_normal((n, 3)) * 0.05
    t = synth.T0 + np.arange(n, dtype=np.int64) * 10_000_000
    spans = [{"t0_ns": int(t[n_move + 100]), "t1_ns": int(t[-100]), "duration_s": 58.0}]
    src = synth.write_fused(tmp_path / f"{name}.fused.mcap", t, ang, lin,
                            fusion={"gyro_bias": {"method": "still spans", "estimated": True, "spans": spans}})
    return src, white


def test_the_floor_from_still_spans_or_calibrate_noise(synth, run_main, tmp_path):
    src, white = _still_recording(synth, tmp_path)
    code, out, err = run_main("stats", src, "-o", tmp_path / "s.parquet")
    assert code == 0, err
    r = _rows(tmp_path / "s.parquet")["all", "angvel_x"]
    assert r["psd_floor_source"].startswith("still spans: white level")
    assert r["psd_floor_density"] == pytest.approx(white, rel=0.1)
    # the designed motion meets 10x the floor near (30 / 0.1)^(1/3.5) x 3 Hz = 15.3 Hz
    assert 12 < r["psd_band_high_hz"] < 17 and "noise floor" in r["note"]
    assert r["psd_transition_lo_hz"] <= FC <= r["psd_transition_hi_hz"]
    assert "noise floor: still spans" in err
    # the study keeps every numeric column of stats.parquet: intervals, band, fit quality, peak reach it
    from headmon.study.tables import stats_table
    kept = stats_table(tmp_path / "s.parquet").column_names
    assert {"psd_transition_lo_hz", "psd_transition_hi_hz", "psd_low_slope_lo", "psd_high_slope_hi", "psd_fit_r2",
            "psd_band_high_hz", "psd_floor_density", "peak_hz", "peak_share"} <= set(kept)
    meta = json.loads(pq.read_table(tmp_path / "s.parquet").schema.metadata[b"headmon"])
    assert meta["spectrum"]["still_spans"] == 1 and "Welch 1967" in meta["spectrum"]["estimate"]
    # calibrate noise's figures instead (one-sided density S per axis; S^2 is the density)
    s = float(np.radians(np.sqrt(white * 4)))   # a floor 4x higher: the band ends lower
    noise = {"format": "headmon-noise", "sensors": {"gyro": {"noise_density_one_sided": [s, s, s]},
                                                    "accel": {"noise_density_one_sided": [1e-3] * 3}}}
    (tmp_path / "noise.json").write_text(json.dumps(noise))
    code, out, err = run_main("stats", src, "-o", tmp_path / "n.parquet", "--noise", tmp_path / "noise.json")
    assert code == 0, err
    rn = _rows(tmp_path / "n.parquet")["all", "angvel_x"]
    assert rn["psd_floor_source"] == "calibrate noise (noise.json)"
    assert rn["psd_floor_density"] == pytest.approx(4 * white, rel=1e-6)
    assert rn["psd_band_high_hz"] < r["psd_band_high_hz"]


def test_a_bad_noise_file_is_one_line_naming_the_option(synth, run_main, tmp_path):
    src, _ = _still_recording(synth, tmp_path, "bad")
    (tmp_path / "noise.json").write_text(json.dumps({"format": "headmon-noise", "sensors": {}}))
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet", "--noise", tmp_path / "noise.json")
    lines = [x for x in err.strip().splitlines() if x]
    assert code == 1 and len(lines) == 1 and lines[0].startswith("Error") and "--noise" in lines[0], err
    assert str(tmp_path / "noise.json") in lines[0] and not (tmp_path / "s.parquet").exists()
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet", "--noise", tmp_path / "missing.json")
    lines = [x for x in err.strip().splitlines() if x]
    assert code == 1 and len(lines) == 1 and "--noise" in lines[0] and "missing.json" in lines[0], err
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet", "--floor-factor", "0.5")
    assert code == 2 and "--floor-factor" in err
    code, _, err = run_main("stats", src, "-o", tmp_path / "s.parquet", "--gait-peak", "cut")
    assert code == 2 and "--gait-peak" in err


def test_calibrate_noise_figures_turn_with_the_head_frame():
    """A sensor worn turned 90 deg about z: its x noise is the head's y noise (densities rotate
    as variances, sum_j R_ij^2 S_j^2)."""
    from headmon import quat as Q
    from headmon.stats.files import noise_floor_of

    g = np.radians([0.01, 0.02, 0.03])
    noise = {"sensors": {"gyro": {"noise_density_one_sided": g.tolist()},
                         "accel": {"noise_density_one_sided": [1e-3, 2e-3, 3e-3]}}}
    plain = noise_floor_of(noise)
    np.testing.assert_allclose(plain, [1e-4, 4e-4, 9e-4, 1e-6, 4e-6, 9e-6])
    q = Q.from_rpy(np.radians([[0.0, 0.0, 90.0]]))[0]
    turned = noise_floor_of(noise, q)
    np.testing.assert_allclose(sorted(turned[:2]), [1e-4, 4e-4])
    np.testing.assert_allclose(turned[[0, 1]], plain[[1, 0]])
    np.testing.assert_allclose(turned[[2, 5]], plain[[2, 5]])
