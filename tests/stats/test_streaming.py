"""The bounded-memory estimators: any split of a stream equals the whole, and each agrees
with an independent formula (numpy / scipy) on random input."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal
from scipy import stats as sps

from headmon.stats import SIGNALS, StatsAccumulator, stats
from headmon.stats.accumulate import LogHistogram, Moments
from headmon.stats.spectrum import Welch, fit_two_power_laws

T0 = 1_765_555_200_000_000_000


def test_moments_agree_with_scipy_for_any_split():
    rng = np.random.default_rng(0)
    x = np.column_stack([rng.standard_t(5, 20000) * 3 + 100, rng.exponential(2.0, 20000), rng.normal(0, 1e-3, 20000)])
    m = Moments(3)
    for part in np.split(x, [1, 2, 5000, 5001, 13333]):
        m.update(part)
    r = m.result()
    np.testing.assert_allclose(r["mean"], x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(r["sd"], x.std(0), rtol=1e-10)
    np.testing.assert_allclose(r["skewness"], sps.skew(x), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(r["kurtosis"], sps.kurtosis(x, fisher=False), rtol=1e-8)
    both = Moments.combined([m, m]).result()   # a stream twice: same moments, twice the count
    assert both["n"][0] == 40000
    np.testing.assert_allclose(both["kurtosis"], r["kurtosis"], rtol=1e-10)


def test_log_histogram_quantiles_within_the_stated_resolution():
    rng = np.random.default_rng(1)
    x = np.column_stack([rng.lognormal(0, 2, 50000) * np.sign(rng.standard_normal(50000)),
                         rng.normal(300, 50, 50000)])
    h = LogHistogram(2, rel=0.002)
    for part in np.array_split(x, 7):
        h.update(part)
    q = np.array([0.001, 0.01, 0.05, 0.25, 0.5, 0.75, 0.95, 0.99, 0.999])
    got = h.quantiles(q)
    for c in range(2):
        exact = np.quantile(x[:, c], q)
        assert np.all(np.abs(got[c] - exact) <= 0.002 * np.abs(exact) + 1e-4), (c, got[c], exact)
    assert h.quantiles([0, 1])[1].tolist() == [x[:, 1].min(), x[:, 1].max()]


def test_welch_equals_scipy_and_a_split_run_equals_the_whole():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((5000, 2)) + [3, -1]
    w = Welch(2, 256, 100.0)
    w.update(x, continues=False)
    f, p = signal.welch(x, fs=100.0, nperseg=256, axis=0)   # Hann, 50 %, constant detrend
    np.testing.assert_allclose(w.freqs_hz, f)
    np.testing.assert_allclose(w.psd(), p.T, rtol=1e-10)
    w2 = Welch(2, 256, 100.0)
    for a, b in ((0, 100), (100, 1000), (1000, 1001), (1001, 5000)):
        w2.update(x[a:b], continues=a > 0)
    np.testing.assert_allclose(w2.psd(), w.psd(), rtol=1e-12)
    assert w2.n_segments == w.n_segments == (5000 - 256) // 128 + 1


def test_two_power_law_fit_recovers_a_noiseless_spectrum():
    f = np.linspace(0, 50, 2049)[1:]
    s = np.where(f < 3.7, (f / 3.7) ** -0.4, (f / 3.7) ** -3.2)
    lo, hi, ft = fit_two_power_laws(f, s)
    assert lo == pytest.approx(-0.4, abs=0.02) and hi == pytest.approx(-3.2, abs=0.02)
    assert ft == pytest.approx(3.7, rel=0.02)
    assert all(np.isnan(fit_two_power_laws(f[:3], s[:3])))   # too few points: no fit


def _recording(rng, n=40000):
    t = T0 + np.arange(n, dtype=np.int64) * 10_000_000
    t[25000:] += 3_000_000_000                      # a gap
    idx = np.arange(n)
    idx[25000:] += 300
    x = rng.standard_normal((n, 8)) * [30, 20, 50, 1, 1, 2, 5, 3]
    x[5000:5100, 2] += 120                          # a head turn
    x[24950:25050, 2] += 80                         # one that the gap cuts
    x[6900:7100, 2] += 400 * (1 - np.abs(np.arange(200) - 120) / 120)   # one across a change of scope at 7000,
    #                                                                      peaking after the batch cut at 6990
    scope = np.where((np.arange(n) // 200) % 3 == 0, -1, (np.arange(n) // 700) % 2)
    valid = np.ones(n, bool)
    valid[100:300] = False
    return t, x, scope, idx, valid


def test_any_split_of_the_stream_gives_the_same_table():
    """StatsAccumulator fed in uneven batches (cutting runs, turns and segments) equals the
    one-shot stats() of the whole; percentiles, counts, spectra bit for bit or nearly."""
    rng = np.random.default_rng(4)
    t, x, scope, idx, valid = _recording(rng)
    whole, spec_whole = stats(t, x, scope=scope, labels=["a", "b"], sample_index=idx, valid=valid, rate_hz=100.0)
    acc = StatsAccumulator(100.0, ["a", "b"])
    cuts = [0, 1, 257, 5050, 5051, 6990, 17000, 24999, 25000, 25001, 33333, len(t)]
    for a, b in zip(cuts[:-1], cuts[1:]):
        acc.update(t[a:b], x[a:b], scope=scope[a:b], sample_index=idx[a:b], valid=valid[a:b])
    split, spec_split = acc.result()
    assert split["scope"] == whole["scope"] and split["signal"] == whole["signal"]
    assert split["scope"][:len(SIGNALS)] == ["all"] * len(SIGNALS)
    for k, v in whole.items():
        if k in ("scope", "signal", "unit", "note", "psd_floor_source"):
            assert split[k] == v, k
        elif k in ("n_samples", "psd_n_segments", "turns_n"):
            assert split[k] == v, k
        else:
            np.testing.assert_allclose(np.array(split[k], float), np.array(v, float), rtol=1e-7, atol=1e-9,
                                       err_msg=k)
    np.testing.assert_allclose(spec_split["psd"], spec_whole["psd"], rtol=1e-10)
    assert whole["turns_n"][2] >= 3   # the turn before the gap and the one it cuts are both seen
    labels = whole["scope"][2::len(SIGNALS)]
    assert sum(whole["turns_n"][2 + len(SIGNALS) * k] for k in range(1, len(labels))) >= 1


def test_bad_parameters_are_refused_with_the_option_name():
    from headmon.errors import ConfigError
    from headmon.stats import StatsParams

    with pytest.raises(ConfigError, match="--fit-high"):
        StatsParams(fit_low_hz=5, fit_high_hz=2)
    with pytest.raises(ConfigError, match="Nyquist"):
        StatsAccumulator(40.0, params=StatsParams(fit_high_hz=25.0))
    assert StatsParams().fit_high_at(40.0) == 16.0   # the default band follows the rate: 0.8 x Nyquist
    StatsAccumulator(40.0, params=StatsParams())
    with pytest.raises(ConfigError, match="--fit-low"):
        StatsAccumulator(4.0, params=StatsParams(fit_low_hz=2.0, envelope_cutoff_hz=0.5))   # 0.8 x Nyquist: 1.6 Hz
    for bad in (dict(floor_factor=1.0), dict(min_segments=0), dict(gait_peak="cut"), dict(bootstrap=-1),
                dict(bootstrap=5)):
        with pytest.raises(ConfigError, match="--" + next(iter(bad)).replace("_", "-")):
            StatsParams(**bad)
    with pytest.raises(ConfigError, match="--turn-end"):
        StatsParams(turn_end_dps=50, turn_threshold_dps=40)
