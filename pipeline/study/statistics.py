"""The study report's statistics, each with the formula's reference.

Over subjects (the unit of analysis), for paired first/last values ``a``, ``b`` of n subjects,
changes ``d = b - a``:

- mean change and its t-based 95 % CI: mean(d) ± t(0.975, n-1) · SD(d)/√n;
- d_z = mean(d) / SD(d) (Cohen's d for paired samples; Lakens 2013) and Hedges'
  small-sample correction g_z = J · d_z with J = 1 − 3 / (4·df − 1), df = n − 1 (Hedges &
  Olkin 1985; Lakens 2013). The effect size shown is g_z;
- a bootstrap CI only when n ≥ 10 (BOOTSTRAP_MIN_N), and then bias-corrected and accelerated
  (BCa, Efron 1987; the acceleration from the jackknife), never a percentile interval;
- a caution where n < 5 (CAUTION_N).

Variability: the log variability ratio lnVR = ln(s_b / s_a) + 1/(2(n_b − 1)) − 1/(2(n_a − 1)),
with sampling variance 1/(2(n_a − 1)) + 1/(2(n_b − 1)) (Nakagawa et al. 2015),
per subject; over subjects, the mean of the subjects' lnVR with its t-based CI (the subjects
as the units, as for the changes).

Per subject, a change in the mean of a per-window measure gets a CI only from a moving-block
bootstrap over the windows in time order (Künsch 1989): blocks of ``b`` consecutive windows,
b at least the series' decorrelation length (the first lag whose autocorrelation falls below
1/e) and at least n^(1/3); with fewer than MIN_BLOCKS blocks in a phase, no interval (a
handful of blocks cannot show the series' variability).
"""
from __future__ import annotations

import math

import numpy as np

BOOTSTRAP = 2000
BOOTSTRAP_MIN_N = 10
CAUTION_N = 5
LEVEL = 0.95
MIN_BLOCKS = 5   # the moving-block bootstrap's fewest blocks per series


def _t_quantile(p, df):
    from scipy.stats import t
    return float(t.ppf(p, df))


def _norm_ppf(p):
    from scipy.stats import norm
    return norm.ppf(p)


def _norm_cdf(x):
    from scipy.stats import norm
    return norm.cdf(x)


def t_interval(d, level=LEVEL) -> tuple[float, float]:
    """mean(d) ± t(1 − α/2, n − 1) · SD(d) / √n; NaNs with fewer than two values."""
    d = np.asarray(d, float)
    n = len(d)
    if n < 2:
        return (math.nan, math.nan)
    half = _t_quantile((1 + level) / 2, n - 1) * d.std(ddof=1) / math.sqrt(n)
    return (float(d.mean() - half), float(d.mean() + half))


def hedges_j(df) -> float:
    """Hedges' small-sample correction factor J = 1 − 3 / (4·df − 1) (Hedges & Olkin 1985)."""
    return 1 - 3 / (4 * df - 1) if df > 0 else math.nan


def d_z(d) -> float:
    """Cohen's d_z = mean(d) / SD(d) of paired changes (Lakens 2013)."""
    d = np.asarray(d, float)
    if len(d) < 2:
        return math.nan
    sd = d.std(ddof=1)
    return float(d.mean() / sd) if sd > 0 else math.nan


def g_z(d) -> float:
    """Hedges' g_z = J(n − 1) · d_z (Hedges & Olkin 1985's correction applied to d_z, Lakens 2013);
    NaN below three values (J(1) = 0: two subjects give no effect size)."""
    return hedges_j(len(d) - 1) * d_z(d) if len(d) >= 3 else math.nan


def bca_interval(d, rng, n_boot=BOOTSTRAP, level=LEVEL, stat=np.mean) -> tuple[float, float]:
    """Bias-corrected and accelerated bootstrap CI of ``stat`` (Efron 1987): z0 from the share
    of resampled statistics below the estimate, the acceleration from the jackknife,
    a = Σ(θ̄ − θ_i)³ / (6 (Σ(θ̄ − θ_i)²)^1.5)."""
    d = np.asarray(d, float)
    n = len(d)
    if n < 2:
        return (math.nan, math.nan)
    theta = float(stat(d))
    boots = stat(d[rng.integers(0, n, (n_boot, n))], axis=1)
    prop = (np.sum(boots < theta) + 0.5 * np.sum(boots == theta)) / n_boot
    if prop <= 0 or prop >= 1:
        return (math.nan, math.nan)
    z0 = _norm_ppf(prop)
    jack = np.array([stat(np.delete(d, i)) for i in range(n)])
    dev = jack.mean() - jack
    den = 6 * np.sum(dev ** 2) ** 1.5
    a = float(np.sum(dev ** 3) / den) if den > 0 else 0.0
    alphas = []
    for q in ((1 - level) / 2, (1 + level) / 2):
        z = _norm_ppf(q)
        alphas.append(_norm_cdf(z0 + (z0 + z) / (1 - a * (z0 + z))))
    lo, hi = np.quantile(boots, alphas)
    return (float(lo), float(hi))


def paired(a, b, rng=None, n_boot=BOOTSTRAP, level=LEVEL) -> dict:
    """The cohort row of one measure: n, mean first, mean last, mean change, its t CI, d_z,
    Hedges' g_z, a BCa CI (n ≥ BOOTSTRAP_MIN_N only; else NaN) and whether n < CAUTION_N."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    n = len(d)
    lo, hi = t_interval(d, level)
    blo, bhi = (bca_interval(d, rng if rng is not None else np.random.default_rng(0), n_boot, level)
                if n >= BOOTSTRAP_MIN_N else (math.nan, math.nan))
    return {"n": n, "first": float(a.mean()) if n else math.nan, "last": float(b.mean()) if n else math.nan,
            "change": float(d.mean()) if n else math.nan, "ci_low": lo, "ci_high": hi, "d_z": d_z(d),
            "g_z": g_z(d) if n > 1 else math.nan, "bca_low": blo, "bca_high": bhi, "caution": n < CAUTION_N}


def lnvr(s_a, n_a, s_b, n_b) -> tuple[float, float]:
    """(lnVR, its sampling variance) of SD ``s_b`` (n_b values) over ``s_a`` (n_a values), with
    Nakagawa et al. 2015's small-sample terms."""
    if not (s_a > 0 and s_b > 0 and n_a > 1 and n_b > 1):
        return (math.nan, math.nan)
    est = math.log(s_b / s_a) + 1 / (2 * (n_b - 1)) - 1 / (2 * (n_a - 1))
    var = 1 / (2 * (n_a - 1)) + 1 / (2 * (n_b - 1))
    return (est, var)


def lnvr_interval(est, var, level=LEVEL) -> tuple[float, float]:
    """est ± z(1 − α/2) · √var (Nakagawa et al. 2015)."""
    if not (np.isfinite(est) and np.isfinite(var)):
        return (math.nan, math.nan)
    half = float(_norm_ppf((1 + level) / 2)) * math.sqrt(var)
    return (est - half, est + half)


def decorrelation_lag(x) -> int:
    """The first lag at which the sample autocorrelation of ``x`` falls below 1/e (at least 1;
    the series' length when it never does)."""
    x = np.asarray(x, float)
    n = len(x)
    if n < 3 or x.std() == 0:
        return 1
    x = x - x.mean()
    # autocorrelation by FFT (zero-padded: not circular)
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    acf = acf / acf[0]
    below = np.flatnonzero(acf < 1 / math.e)
    return int(below[0]) if len(below) else n


def block_length(*series) -> int:
    """The moving-block bootstrap's block: at least each series' decorrelation lag and at least
    n^(1/3) of the longest (Künsch 1989; the n^(1/3) rate of Hall, Horowitz & Jing 1995)."""
    n = max(len(s) for s in series)
    return max([math.ceil(n ** (1 / 3))] + [decorrelation_lag(s) for s in series])


def _block_means(x, b, rng, n_boot):
    """Means of ``n_boot`` moving-block resamples of ``x`` (ceil(n/b) blocks of b, cut to n), in
    chunks so memory stays flat in the series' length."""
    n = len(x)
    k = math.ceil(n / b)
    out = np.empty(n_boot)
    step = max(1, 2_000_000 // (k * b))
    for i in range(0, n_boot, step):
        m = min(step, n_boot - i)
        starts = rng.integers(0, n - b + 1, (m, k))
        idx = (starts[:, :, None] + np.arange(b)).reshape(m, -1)[:, :n]
        out[i:i + m] = x[idx].mean(axis=1)
    return out


def block_bootstrap_diff(a, b, rng, n_boot=BOOTSTRAP, level=LEVEL) -> tuple[float, float, int]:
    """Percentile CI of mean(b) − mean(a) from a moving-block bootstrap of each series (in time
    order; Künsch 1989), and the block length; NaNs when a series has fewer than MIN_BLOCKS blocks."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    bl = block_length(a, b) if len(a) > 2 and len(b) > 2 else 0
    if bl == 0 or len(a) < MIN_BLOCKS * bl or len(b) < MIN_BLOCKS * bl:
        return (math.nan, math.nan, bl)
    diffs = _block_means(b, bl, rng, n_boot) - _block_means(a, bl, rng, n_boot)
    lo, hi = np.quantile(diffs, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi), bl)
