"""Bounded-memory running estimators: exact moments and a log-binned quantile histogram.

Both take data batch by batch, keep a state whose size does not depend on how many samples
they have seen, and give the same answer however the stream is split (the moments exactly,
up to rounding; the histogram bit for bit).
"""
from __future__ import annotations

import numpy as np


class Moments:
    """Exact running count, mean and central moments M2..M4 of ``k`` columns.

    Each batch's moments are computed in two passes on the batch and merged into the running
    state with the pairwise update of Pébay (2008, "Formulas for robust, one-pass parallel
    computation of covariances and arbitrary-order statistical moments", eqs. 3.1), which is
    numerically stable (no sums of raw powers) and exact: any split equals the whole.
    NaN values are skipped per column.
    """

    def __init__(self, k: int):
        self.n = np.zeros(k)
        self.mean = np.zeros(k)
        self.m2 = np.zeros(k)
        self.m3 = np.zeros(k)
        self.m4 = np.zeros(k)

    def update(self, x):
        """Add the rows of ``x`` (n, k)."""
        x = np.asarray(x, float)
        if x.shape[0] == 0:
            return
        ok = np.isfinite(x)
        nb = ok.sum(axis=0).astype(float)
        xs = np.where(ok, x, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mb = np.where(nb > 0, xs.sum(axis=0) / np.maximum(nb, 1), 0.0)
            d = np.where(ok, x - mb, 0.0)
            d2 = d * d
            m2b, m3b, m4b = d2.sum(axis=0), (d2 * d).sum(axis=0), (d2 * d2).sum(axis=0)
        na = self.n
        n = na + nb
        safe = np.maximum(n, 1)
        delta = mb - self.mean
        m4 = (self.m4 + m4b + delta ** 4 * na * nb * (na * na - na * nb + nb * nb) / safe ** 3
              + 6 * delta ** 2 * (na * na * m2b + nb * nb * self.m2) / safe ** 2
              + 4 * delta * (na * m3b - nb * self.m3) / safe)
        m3 = (self.m3 + m3b + delta ** 3 * na * nb * (na - nb) / safe ** 2
              + 3 * delta * (na * m2b - nb * self.m2) / safe)
        m2 = self.m2 + m2b + delta ** 2 * na * nb / safe
        mean = self.mean + delta * nb / safe
        upd = nb > 0
        self.m4 = np.where(upd, m4, self.m4)
        self.m3 = np.where(upd, m3, self.m3)
        self.m2 = np.where(upd, m2, self.m2)
        self.mean = np.where(upd, mean, self.mean)
        self.n = n

    def result(self) -> dict:
        """``n, mean, sd, rms, skewness, kurtosis`` per column (arrays; NaN where n == 0).

        Population (ddof 0) moments: ``sd = sqrt(M2/n)``, skewness ``m3/m2^1.5``, kurtosis
        Pearson's ``m4/m2^2`` (3 for a Gaussian, not the excess); ``rms = sqrt(mean^2 + sd^2)``.
        """
        n = self.n
        with np.errstate(invalid="ignore", divide="ignore"):
            var = np.where(n > 0, self.m2 / n, np.nan)
            mean = np.where(n > 0, self.mean, np.nan)
            skew = np.where(var > 0, (self.m3 / n) / var ** 1.5, np.nan)
            kurt = np.where(var > 0, (self.m4 / n) / var ** 2, np.nan)
        return {"n": n.astype(np.int64), "mean": mean, "sd": np.sqrt(var), "rms": np.sqrt(mean ** 2 + var),
                "skewness": skew, "kurtosis": kurt}


class LogHistogram:
    """Counts of ``k`` columns in fixed bins whose width grows with the magnitude: quantiles in
    bounded memory with a stated relative resolution.

    Bins are symmetric about 0: one bin for ``|x| < floor``, then for each sign bins whose
    edges are ``floor * (1 + rel)^j`` up to ``ceil`` (values beyond go to the last bin, and the
    exact minimum and maximum are kept). A quantile is read from the cumulative counts and
    interpolated linearly inside its bin, so it is within one bin width of the exact sample
    quantile: at most ``rel * |q|`` (0.2 % by default) or ``floor`` near zero. With the
    defaults (floor 1e-4, ceil 1e5, rel 0.002) that is 2 x 10,400 bins per column.
    """

    def __init__(self, k: int, floor=1e-4, ceil=1e5, rel=0.002):
        self.floor, self.rel = float(floor), float(rel)
        self.m = int(np.ceil(np.log(ceil / floor) / np.log1p(rel)))  # bins per sign
        self.counts = np.zeros((k, 2 * self.m + 1), np.int64)
        self.lo = np.full(k, np.inf)
        self.hi = np.full(k, -np.inf)
        self._scale = 1.0 / np.log1p(self.rel)

    def index(self, x):
        """Bin indices of values ``x`` (any shape, finite)."""
        a = np.abs(x)
        with np.errstate(divide="ignore"):
            j = np.floor(np.log(np.maximum(a, self.floor) / self.floor) * self._scale).astype(np.int64) + 1
        j = np.where(a < self.floor, 0, np.minimum(j, self.m))
        return self.m + np.where(x < 0, -j, j)

    def update(self, x):
        """Add the rows of ``x`` (n, k); NaN values are skipped."""
        x = np.asarray(x, float)
        if x.ndim == 1:
            x = x[:, None]
        nb = self.counts.shape[1]
        for c in range(x.shape[1]):
            v = x[:, c]
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            self.counts[c] += np.bincount(self.index(v), minlength=nb)
            self.lo[c] = min(self.lo[c], v.min())
            self.hi[c] = max(self.hi[c], v.max())

    def _edges(self, b):
        """Lower and upper edges of bins ``b`` (arrays)."""
        j = b - self.m
        aj = np.abs(j)
        inner = self.floor * (1 + self.rel) ** np.maximum(aj - 1, 0)
        outer = self.floor * (1 + self.rel) ** aj
        lo = np.where(j > 0, inner, np.where(j < 0, -outer, -self.floor))
        hi = np.where(j > 0, outer, np.where(j < 0, -inner, self.floor))
        return lo, hi

    def quantiles(self, q) -> np.ndarray:
        """Quantiles ``q`` (fractions in [0, 1]) of every column: array (k, len(q)); NaN for an
        empty column."""
        q = np.atleast_1d(np.asarray(q, float))
        out = np.full((self.counts.shape[0], q.size), np.nan)
        for c in range(self.counts.shape[0]):
            cnt = self.counts[c]
            n = cnt.sum()
            if n == 0:
                continue
            cum = np.cumsum(cnt)
            target = q * n
            b = np.minimum(np.searchsorted(cum, target, side="left"), cnt.size - 1)
            before = np.where(b > 0, cum[np.maximum(b - 1, 0)], 0)
            frac = np.clip((target - before) / np.maximum(cnt[b], 1), 0.0, 1.0)
            lo, hi = self._edges(b)
            lo = np.maximum(lo, self.lo[c])   # the end bins and the outermost ones: the observed range
            hi = np.minimum(hi, self.hi[c])
            out[c] = np.clip(lo + frac * (hi - lo), self.lo[c], self.hi[c])
        return out

    def total(self) -> np.ndarray:
        return self.counts.sum(axis=1)
