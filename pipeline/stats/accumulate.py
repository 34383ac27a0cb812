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
    """

    def __init__(self, k: int):
        self.n = np.zeros(k)
        self.mean = np.zeros(k)
        self.m2 = np.zeros(k)
        self.m3 = np.zeros(k)
        self.m4 = np.zeros(k)

    def update(self, x):
        """Add the rows of ``x`` (n, k), all finite (the caller leaves out invalid samples)."""
        x = np.asarray(x, float)
        if x.shape[0] == 0:
            return
        mb = x.mean(axis=0)
        d = x - mb
        d2 = d * d
        self._merge(float(x.shape[0]), mb, d2.sum(axis=0), np.einsum("ij,ij->j", d2, d),
                    np.einsum("ij,ij->j", d2, d2))

    def _merge(self, nb, mb, m2b, m3b, m4b):
        na = self.n
        n = np.where(na + nb > 0, na + nb, 1.0)   # both empty: every term is 0, not 0/0
        delta = mb - self.mean
        self.m4 = (self.m4 + m4b + delta ** 4 * na * nb * (na * na - na * nb + nb * nb) / n ** 3
                   + 6 * delta ** 2 * (na * na * m2b + nb * nb * self.m2) / n ** 2
                   + 4 * delta * (na * m3b - nb * self.m3) / n)
        self.m3 = self.m3 + m3b + delta ** 3 * na * nb * (na - nb) / n ** 2 + 3 * delta * (na * m2b - nb * self.m2) / n
        self.m2 = self.m2 + m2b + delta ** 2 * na * nb / n
        self.mean = self.mean + delta * nb / n
        self.n = na + nb

    @classmethod
    def combined(cls, parts) -> Moments:
        """The moments of the union of the streams of ``parts`` (exact, as one stream)."""
        out = cls(len(parts[0].n))
        for p in parts:
            out._merge(p.n, p.mean, p.m2, p.m3, p.m4)
        return out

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
        j = (np.log(np.maximum(a, self.floor) * (1 / self.floor)) * self._scale).astype(np.int64) + 1
        j[a < self.floor] = 0
        np.minimum(j, self.m, out=j)
        return self.m + np.where(x < 0, -j, j)

    def update(self, x):
        """Add the rows of ``x`` (n, k) (or (n,) for one column), all finite."""
        x = np.asarray(x, float)
        if x.ndim == 1:
            x = x[:, None]
        if x.shape[0] == 0:
            return
        self.add(self.index(x), x.min(axis=0), x.max(axis=0))

    def add(self, b, lo, hi):
        """Add samples by their bin indices ``b`` (n, k) (from :meth:`index` of a histogram with
        the same bins: several histograms of one stream share one computation) and their
        columns' minimum ``lo`` and maximum ``hi`` (k,)."""
        k, nb = self.counts.shape
        if b.shape[0] == 0:
            return
        b = b + np.arange(k) * nb   # one bincount for every column
        self.counts += np.bincount(b.ravel(), minlength=k * nb).reshape(k, nb)
        self.lo = np.minimum(self.lo, lo)
        self.hi = np.maximum(self.hi, hi)

    @classmethod
    def combined(cls, parts) -> LogHistogram:
        """The histogram of the union of the streams of ``parts`` (same bins)."""
        out = cls.__new__(cls)
        out.__dict__.update(parts[0].__dict__)
        out.counts = np.sum([p.counts for p in parts], axis=0)
        out.lo = np.min([p.lo for p in parts], axis=0)
        out.hi = np.max([p.hi for p in parts], axis=0)
        return out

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
