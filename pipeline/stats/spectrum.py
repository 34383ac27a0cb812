"""Power spectra of day-long signals in bounded memory, and the two-power-law fit of
Carriot, Jamali, Chacron & Cullen 2014 (J Neurosci 34:8347).

:class:`Welch` accumulates Welch's averaged periodogram (Hann window, 50 % overlap, each
segment's mean removed) run by run: a run is a stretch of contiguous samples (no gap, one
scope); a run that continues across batches keeps its unfinished segment, so any split of
a stream gives the same spectrum. Segments never span a gap or a change of activity.

:func:`fit_two_power_laws` fits ``log S = a + b_low (x - x0)`` below and
``a + b_high (x - x0)`` above the breakpoint ``x0 = log10 f_t`` (continuous at it, "power
decreased slowly at lower and more rapidly at higher frequencies", Carriot et al. 2014), by
least squares in log-log after averaging the spectrum into log-spaced frequency bins (so a
decade weighs the same at 1 Hz as at 20 Hz, not by its count of linear bins). The
breakpoint is searched over the fitted range: a grid, then a finer grid around the best.
"""
from __future__ import annotations

import numpy as np


class Welch:
    """Welch's averaged periodogram of ``k`` columns sampled at ``fs_hz``, fed run by run.

    ``nperseg`` samples per segment (the frequency resolution is ``fs / nperseg``), hop
    ``nperseg // 2``. The one-sided density (unit^2/Hz) is ``2 |FFT(w x)|^2 / (fs sum w^2)``
    (DC and Nyquist not doubled), as ``scipy.signal.welch(..., scaling='density')``.
    """

    MAX_SEGMENTS = 512  # FFTs per call: bounds the working memory (512 x nperseg x k doubles)

    def __init__(self, k: int, nperseg: int, fs_hz: float):
        self.k, self.nperseg, self.fs = k, int(nperseg), float(fs_hz)
        self.hop = self.nperseg // 2
        self.window = np.hanning(self.nperseg + 1)[:-1]  # periodic Hann, as scipy's 'hann'
        self.scale = 1.0 / (self.fs * np.sum(self.window ** 2))
        # removing a segment's mean before windowing = subtracting mean x FFT(window) after it,
        # which is non-zero only at DC and the first bin for a Hann window: one pass less
        wf = np.fft.rfft(self.window)
        self._wbins = np.flatnonzero(np.abs(wf) > 1e-9 * self.nperseg)
        self._wf = wf[self._wbins]
        self.sum = np.zeros((k, self.nperseg // 2 + 1))
        self.n_segments = 0
        self._tail = np.zeros((0, k))

    @property
    def freqs_hz(self):
        return np.fft.rfftfreq(self.nperseg, 1.0 / self.fs)

    def update(self, x, continues: bool):
        """Add one run ``x`` (n, k). ``continues``: it follows the previous run's last sample
        without a gap (the previous call's unfinished segment is completed with it)."""
        from scipy import fft as sfft

        x = np.asarray(x, float)
        if continues and len(self._tail):
            x = np.concatenate([self._tail, x])
        n_seg = 0 if len(x) < self.nperseg else 1 + (len(x) - self.nperseg) // self.hop
        if n_seg:
            view = np.lib.stride_tricks.sliding_window_view(x, self.nperseg, axis=0)[::self.hop]  # (n_seg, k, nperseg)
            for a in range(0, n_seg, self.MAX_SEGMENTS):
                seg = view[a:a + self.MAX_SEGMENTS]
                X = sfft.rfft(seg * self.window, axis=-1)
                X[..., self._wbins] -= seg.mean(axis=-1, keepdims=True) * self._wf
                self.sum += (X.real ** 2).sum(axis=0) + (X.imag ** 2).sum(axis=0)
            self.n_segments += n_seg
        # the unfinished segment: fewer than nperseg samples, from the next segment's start
        self._tail = x[n_seg * self.hop:].copy() if n_seg else x.copy()

    def psd(self) -> np.ndarray:
        """The averaged one-sided density (k, nperseg // 2 + 1); NaN before the first segment."""
        if self.n_segments == 0:
            return np.full_like(self.sum, np.nan)
        p = self.sum * self.scale / self.n_segments
        p[:, 1:] *= 2
        if self.nperseg % 2 == 0:
            p[:, -1] /= 2
        return p


def log_binned(f, s, low_hz, high_hz, bins_per_decade=20):
    """``(log10 f, log10 S)`` of the spectrum averaged in log-spaced bins over [low, high]:
    the mean of log10 S and of log10 f of the positive, finite points in each bin."""
    f = np.asarray(f, float)
    s = np.asarray(s, float)
    ok = (f >= low_hz) & (f <= high_hz) & np.isfinite(s) & (s > 0)
    lf, ls = np.log10(f[ok]), np.log10(s[ok])
    if lf.size == 0:
        return lf, ls
    n_bins = max(1, int(np.ceil((np.log10(high_hz) - np.log10(low_hz)) * bins_per_decade)))
    edges = np.linspace(np.log10(low_hz), np.log10(high_hz), n_bins + 1)
    b = np.clip(np.searchsorted(edges, lf, side="right") - 1, 0, n_bins - 1)
    cnt = np.bincount(b, minlength=n_bins)
    keep = cnt > 0
    x = np.bincount(b, lf, minlength=n_bins)[keep] / cnt[keep]
    y = np.bincount(b, ls, minlength=n_bins)[keep] / cnt[keep]
    return x, y


def _hinge_fits(x, y, x0):
    """Least-squares hinge fits at each breakpoint of ``x0`` (g,): (sse (g,), coef (g, 3)) of
    ``y = c0 + c1 min(x - x0, 0) + c2 max(x - x0, 0)``, solved as batched normal equations."""
    d = x[None, :] - x0[:, None]
    A = np.stack([np.ones_like(d), np.minimum(d, 0), np.maximum(d, 0)], axis=-1)   # (g, m, 3)
    coef = np.linalg.solve(A.transpose(0, 2, 1) @ A, (A.transpose(0, 2, 1) @ y)[..., None])[..., 0]
    r = y[None, :] - np.einsum("gmk,gk->gm", A, coef)
    return np.einsum("gm,gm->g", r, r), coef


def fit_two_power_laws(f, s, low_hz=0.5, high_hz=25.0, bins_per_decade=20, min_points=3):
    """Two power laws joined at a searched transition frequency (Carriot et al. 2014).

    Returns ``(low_slope, high_slope, transition_hz)``: the slopes ``d log S / d log f`` below
    and above ``transition_hz`` (NaN, NaN, NaN when fewer than ``2 min_points`` log bins
    have power). The breakpoint is kept ``min_points`` bins inside either end, so both laws
    rest on at least that many points.
    """
    x, y = log_binned(f, s, low_hz, high_hz, bins_per_decade)
    nan = (float("nan"),) * 3
    if x.size < 2 * min_points:
        return nan
    lo, hi = x[min_points - 1], x[-min_points]
    if not hi > lo:
        return nan
    grid = np.linspace(lo, hi, 61)
    best = grid[np.argmin(_hinge_fits(x, y, grid)[0])]
    step = grid[1] - grid[0]
    fine = np.linspace(max(lo, best - step), min(hi, best + step), 41)
    sse, coef = _hinge_fits(x, y, fine)
    k = int(np.argmin(sse))
    return float(coef[k, 1]), float(coef[k, 2]), float(10 ** fine[k])
