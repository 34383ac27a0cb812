"""The study report's statistics against independent computations (scipy.stats, the exact
gamma-function form of Hedges' correction) on fixed data."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special, stats

from headmon.study import statistics as S

A = np.array([10.2, 11.9, 9.4, 12.8, 10.0, 13.1, 9.9, 11.2, 12.0, 10.7, 11.5, 9.1])
B = np.array([11.0, 13.4, 9.9, 14.9, 10.3, 14.6, 11.8, 11.9, 13.2, 11.1, 13.0, 9.6])


@pytest.mark.parametrize("n", [4, 12])
def test_paired_change_t_interval_and_effect_size(n):
    a, b = A[:n], B[:n]
    got = S.paired(a, b)
    res = stats.ttest_rel(b, a)
    ci = res.confidence_interval(0.95)
    assert got["n"] == n and got["change"] == pytest.approx(np.mean(b - a))
    assert (got["ci_low"], got["ci_high"]) == pytest.approx((ci.low, ci.high), rel=1e-12)
    # d_z = t / sqrt(n) (Lakens 2013); g_z with Hedges' J, close to the exact gamma form
    assert got["d_z"] == pytest.approx(res.statistic / math.sqrt(n), rel=1e-12)
    df = n - 1
    exact_j = special.gamma(df / 2) / (math.sqrt(df / 2) * special.gamma((df - 1) / 2))
    assert got["g_z"] == pytest.approx(exact_j * got["d_z"], rel=0.01)
    assert got["g_z"] == pytest.approx((1 - 3 / (4 * df - 1)) * got["d_z"], rel=1e-12)
    assert got["caution"] is (n < 5)
    # the bootstrap: only with n >= 10, and then BCa
    assert math.isnan(got["bca_low"]) if n < 10 else np.isfinite(got["bca_low"])


def test_bca_matches_scipy():
    d = B - A
    rng = np.random.default_rng(1)
    lo, hi = S.bca_interval(d, rng, n_boot=40000)
    ref = stats.bootstrap((d,), np.mean, n_resamples=40000, method="BCa", random_state=2).confidence_interval
    width = ref.high - ref.low
    assert abs(lo - ref.low) < 0.03 * width and abs(hi - ref.high) < 0.03 * width


def test_lnvr_and_its_interval():
    # Nakagawa et al. 2015: ln(s2/s1) + 1/(2(n2-1)) - 1/(2(n1-1)), var 1/(2(n1-1)) + 1/(2(n2-1))
    s1, n1, s2, n2 = float(np.std(A, ddof=1)), len(A), float(np.std(B, ddof=1)), len(B) - 2
    est, var = S.lnvr(s1, n1, s2, n2)
    assert est == pytest.approx(np.log(s2) - np.log(s1) + 1 / (2 * (n2 - 1)) - 1 / (2 * (n1 - 1)))
    assert var == pytest.approx(1 / (2 * (n1 - 1)) + 1 / (2 * (n2 - 1)))
    lo, hi = S.lnvr_interval(est, var)
    z = stats.norm.ppf(0.975)
    assert (lo, hi) == pytest.approx((est - z * math.sqrt(var), est + z * math.sqrt(var)))


def test_moving_block_bootstrap_block_and_width():
    rng = np.random.default_rng(0)
    # an AR(1) series with phi 0.9: autocorrelation 0.9^k falls below 1/e at k = 10
    e = rng.normal(size=4000)
    x = np.empty_like(e)
    x[0] = e[0]
    for i in range(1, len(e)):
        x[i] = 0.9 * x[i - 1] + e[i]
    acf = [np.corrcoef(x[:-k], x[k:])[0, 1] for k in range(1, 30)]
    first = 1 + next(i for i, r in enumerate(acf) if r < 1 / math.e)
    assert abs(S.decorrelation_lag(x) - first) <= 1
    a, b = x[:2000], x[2000:] + 1.0
    lo, hi, bl = S.block_bootstrap_diff(a, b, np.random.default_rng(3))
    assert bl >= S.decorrelation_lag(a) and lo < 1.0 < hi + 0.5
    # wider than the independent-sample interval, about sqrt((1+phi)/(1-phi)) = 4.4 times
    iid = 1.96 * math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b)) * 2
    assert (hi - lo) > 2.5 * iid
    # too short for two blocks: no interval
    assert math.isnan(S.block_bootstrap_diff(np.arange(3.0), np.arange(3.0) + 1, rng)[0])
