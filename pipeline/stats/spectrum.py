"""Power spectra of day-long signals in bounded memory, and the two-power-law description of
head-motion spectra with its uncertainty.

:class:`Welch` accumulates Welch's averaged periodogram (Welch 1967, IEEE Trans. Audio
Electroacoust. 15:70; Hann window, 50 % overlap, each segment's mean removed) run by run: a
run is a stretch of contiguous samples (no gap, one scope); a run that continues across
batches keeps its unfinished segment, so any split of a stream gives the same spectrum.
Segments never span a gap or a change of activity. Beside the total it keeps the sums of at
most :attr:`Welch.MAX_BLOCKS` blocks of consecutive segments (the blocks double in length as
the recording grows), the units of the block bootstrap below.

:func:`fit_two_power_laws` fits ``log S = a + b_low (x - x0)`` below and
``a + b_high (x - x0)`` above the breakpoint ``x0 = log10 f_t`` (continuous at it, "power
decreased slowly at lower and more rapidly at higher frequencies", Carriot, Jamali, Chacron &
Cullen 2014, J Neurosci 34:8347), by least squares in log-log after averaging the spectrum into
log-spaced frequency bins (so a decade weighs the same at 1 Hz as at 20 Hz, not by its count of
linear bins). The breakpoint is searched on a fine grid (the exhaustive form of segmented
regression with an unknown breakpoint; Muggeo 2003, Stat Med 22:3055, iterates to the same
least-squares breakpoint): a breakpoint on the grid's edge means the data put the transition
outside the band, and is reported as none (NaN), not as the edge.

:func:`describe_spectrum` is what ``headmon stats`` reports per row:

1. **the band** ends where the spectrum comes within ``floor_factor`` of the sensor's noise
   floor (a density per frequency, from still spans or ``calibrate noise``), so the high slope
   describes the head, not the corner into sensor noise; inside the band the floor is
   subtracted (independent noise adds its power; a linear bin keeps at least
   ``1 / floor_factor`` of its power), which removes the bias it would leave near the band's end;
2. **a dominant peak** (gait: the step frequency and its harmonics, which are not a power law)
   is found against a running-median baseline of the log spectrum; the bins where the spectrum
   stands above the baseline at multiples of half the peak frequency are left out of the fit;
   a peak holding at least :data:`DOMINANT_SHARE` of the band's power is the spectrum, and the
   row gets no power-law figures (NaN and a note), as does a transition that falls in a hole
   the peak's bins left (more than 2.5 log bins wide: the data do not place it there);
3. **intervals**: 95 % percentile intervals of the two slopes and the transition frequency from
   a moving-block bootstrap over the Welch segments (Künsch 1989, Ann Stat 17:1217; Politis &
   Romano 1994, JASA 89:1303): the blocks of consecutive segments are drawn with replacement,
   the spectrum re-averaged and refitted; blocks keep the dependence of overlapping and
   neighbouring segments, and the spread includes the recording's own changes over time;
4. **goodness of fit**: R^2 of the binned log spectrum and the RMS residual in decades;
5. **too little data**: fewer than ``min_segments`` Welch segments, or fewer than
   ``min_points`` log bins either side of any allowed breakpoint, gives NaN with a note; so
   does a breakpoint whose two slopes the bootstrap cannot tell apart (the 95 % interval of
   their difference holds 0: one power law).
"""
from __future__ import annotations

import math

import numpy as np


class Welch:
    """Welch's averaged periodogram of ``k`` columns sampled at ``fs_hz``, fed run by run.

    ``nperseg`` samples per segment (the frequency resolution is ``fs / nperseg``), hop
    ``nperseg // 2``. The one-sided density (unit^2/Hz) is ``2 |FFT(w x)|^2 / (fs sum w^2)``
    (DC and Nyquist not doubled), as ``scipy.signal.welch(..., scaling='density')``.
    ``block_sum`` / ``block_count``: the periodogram sums of consecutive segments in at most
    :attr:`MAX_BLOCKS` blocks of ``block_size`` segments (the last one filling), for the bootstrap.
    """

    MAX_SEGMENTS = 512  # FFTs per call: bounds the working memory (512 x nperseg x k doubles)
    MAX_BLOCKS = 64     # bootstrap blocks kept: 64 x k x (nperseg/2 + 1) doubles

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
        nb = self.nperseg // 2 + 1
        self.sum = np.zeros((k, nb))
        self.n_segments = 0
        self.block_sum = np.zeros((self.MAX_BLOCKS, k, nb))
        self.block_count = np.zeros(self.MAX_BLOCKS, np.int64)
        self.n_blocks = 0
        self.block_size = 1
        self._tail = np.zeros((0, k))

    @property
    def freqs_hz(self):
        return np.fft.rfftfreq(self.nperseg, 1.0 / self.fs)

    def _add_blocks(self, pw):
        """Add per-segment periodograms ``pw`` (m, k, nb), in time order, to the blocks."""
        i, m = 0, len(pw)
        while i < m:
            if self.n_blocks == 0 or self.block_count[self.n_blocks - 1] >= self.block_size:
                if self.n_blocks == self.MAX_BLOCKS:   # full: pairs merge, blocks twice as long
                    h = self.MAX_BLOCKS // 2
                    self.block_sum[:h] = self.block_sum[0::2] + self.block_sum[1::2]
                    self.block_count[:h] = self.block_count[0::2] + self.block_count[1::2]
                    self.block_sum[h:] = 0
                    self.block_count[h:] = 0
                    self.n_blocks, self.block_size = h, self.block_size * 2
                    continue
                self.n_blocks += 1
            b = self.n_blocks - 1
            take = min(self.block_size - int(self.block_count[b]), m - i)
            self.block_sum[b] += pw[i:i + take].sum(axis=0)
            self.block_count[b] += take
            i += take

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
                pw = X.real ** 2 + X.imag ** 2
                self.sum += pw.sum(axis=0)
                self._add_blocks(pw)
            self.n_segments += n_seg
        # the unfinished segment: fewer than nperseg samples, from the next segment's start
        self._tail = x[n_seg * self.hop:].copy() if n_seg else x.copy()

    def _density(self, p):
        p = p * self.scale
        p[..., 1:] *= 2
        if self.nperseg % 2 == 0:
            p[..., -1] /= 2
        return p

    def psd(self) -> np.ndarray:
        """The averaged one-sided density (k, nperseg // 2 + 1); NaN before the first segment."""
        if self.n_segments == 0:
            return np.full_like(self.sum, np.nan)
        return self._density(self.sum / self.n_segments)

    def bootstrap(self, n_boot: int, rng, column: int) -> np.ndarray:
        """(n_boot, nperseg // 2 + 1) densities of column ``column``, each the average over
        ``n_blocks`` blocks drawn with replacement (a moving-block bootstrap over the segments;
        each block weighs by its count of segments)."""
        nb = self.n_blocks
        if nb == 0:
            return np.zeros((0, self.sum.shape[1]))
        w = np.stack([np.bincount(rng.integers(0, nb, nb), minlength=nb) for _ in range(n_boot)]).astype(float)
        num = w @ self.block_sum[:nb, column]
        den = w @ self.block_count[:nb].astype(float)
        return self._density(num / den[:, None])


def log_bins(low_hz, high_hz, bins_per_decade=20):
    """Edges (log10 Hz) of the log-spaced bins over [low, high]."""
    n_bins = max(1, int(np.ceil((np.log10(high_hz) - np.log10(low_hz)) * bins_per_decade - 1e-9)))
    return np.linspace(np.log10(low_hz), np.log10(high_hz), n_bins + 1)


def log_binned(f, s, low_hz, high_hz, bins_per_decade=20, keep=None):
    """``(log10 f, log10 S)`` of the spectrum averaged in log-spaced bins over [low, high]:
    the mean of log10 S and of log10 f of the positive, finite points in each bin (only those
    where ``keep`` is true, when given). ``s`` may be (n,) or (r, n): then ``log10 S`` is (r, m)."""
    f = np.asarray(f, float)
    s = np.asarray(s, float)
    s2 = s[None, :] if s.ndim == 1 else s
    ok = (f >= low_hz) & (f <= high_hz) & np.isfinite(s2).all(axis=0) & (s2 > 0).all(axis=0)
    if keep is not None:
        ok &= keep
    lf = np.log10(f[ok])
    if lf.size == 0:
        return lf, (np.zeros(0) if s.ndim == 1 else np.zeros((s2.shape[0], 0)))
    ls = np.log10(s2[:, ok])
    edges = log_bins(low_hz, high_hz, bins_per_decade)
    n_bins = len(edges) - 1
    b = np.clip(np.searchsorted(edges, lf, side="right") - 1, 0, n_bins - 1)
    cnt = np.bincount(b, minlength=n_bins)
    keep_b = cnt > 0
    x = np.bincount(b, lf, minlength=n_bins)[keep_b] / cnt[keep_b]
    onehot = np.zeros((lf.size, n_bins))
    onehot[np.arange(lf.size), b] = 1.0
    y = (ls @ onehot)[:, keep_b] / cnt[keep_b]
    return x, (y[0] if s.ndim == 1 else y)


def _hinge_fits(x, y, x0):
    """Least-squares hinge fits at each breakpoint of ``x0`` (g,) of one or many spectra
    ``y`` (m,) or (r, m): (sse (g,) or (r, g), coef (g, 3) or (r, g, 3)) of
    ``y = c0 + c1 min(x - x0, 0) + c2 max(x - x0, 0)``."""
    d = x[None, :] - x0[:, None]
    A = np.stack([np.ones_like(d), np.minimum(d, 0), np.maximum(d, 0)], axis=-1)   # (g, m, 3)
    P = np.linalg.solve(A.transpose(0, 2, 1) @ A, A.transpose(0, 2, 1))             # (g, 3, m)
    yy = np.atleast_2d(y)
    coef = np.einsum("gkm,rm->rgk", P, yy)
    r = yy[:, None, :] - np.einsum("gmk,rgk->rgm", A, coef)
    sse = np.einsum("rgm,rgm->rg", r, r)
    return (sse[0], coef[0]) if np.ndim(y) == 1 else (sse, coef)


GRID = 241   # breakpoints searched (evenly in log f between the allowed ends)


def _fit_binned(x, y, min_points):
    """Best hinge of binned points: (low, high, log10 ft, on_edge, sse) per spectrum; y (r, m).
    None when too few bins."""
    if x.size < 2 * min_points:
        return None
    lo, hi = x[min_points - 1], x[-min_points]
    if not hi > lo:
        return None
    grid = np.linspace(lo, hi, GRID)
    sse, coef = _hinge_fits(x, y, grid)
    k = np.argmin(sse, axis=1)
    r = np.arange(len(k))
    return coef[r, k, 1], coef[r, k, 2], grid[k], (k == 0) | (k == GRID - 1), sse[r, k]


def fit_two_power_laws(f, s, low_hz=0.5, high_hz=25.0, bins_per_decade=20, min_points=3):
    """Two power laws joined at a searched transition frequency (Carriot et al. 2014).

    Returns ``(low_slope, high_slope, transition_hz)``: the slopes ``d log S / d log f`` below
    and above ``transition_hz``; (NaN, NaN, NaN) when fewer than ``2 min_points`` log bins
    have power, and when the best breakpoint lies on the edge of the allowed range (the
    breakpoint is kept ``min_points`` bins inside either end, so both laws rest on at least
    that many points; on the edge, the transition is not inside the band).
    """
    x, y = log_binned(f, s, low_hz, high_hz, bins_per_decade)
    fit = _fit_binned(x, np.atleast_2d(y), min_points)
    if fit is None or fit[3][0]:
        return (float("nan"),) * 3
    return float(fit[0][0]), float(fit[1][0]), float(10 ** fit[2][0])


# ----------------------------------------------------------------------------- the row's description
def _running_median(lf, ly, half_width):
    """Median of ``ly`` over the points within ``half_width`` (scalar or per point) of each
    ``lf`` (sorted)."""
    a = np.searchsorted(lf, lf - half_width, side="left")
    b = np.searchsorted(lf, lf + half_width, side="right")
    return np.array([np.median(ly[i:j]) for i, j in zip(a, b)])


def find_peak(f, s, band, search_hz=(0.5, 4.0), prominence=2.0, min_share=0.05, half_width_dec=0.15,
              n_segments=None):
    """A dominant spectral peak (gait) and the bins it holds.

    The baseline is the running median of log10 S over +-``half_width_dec`` decades (at least
    +-3 bins). The peak is, among the bins of ``search_hz`` standing ``prominence`` times above
    the baseline (and three standard deviations of a log periodogram averaged over
    ``n_segments``, 0.434 / sqrt(n) decades, when that is more), the one with the most power
    above it, or the prominent bin near half its frequency when that holds at least a quarter of
    its power and is a local maximum (the fundamental, not a stronger second harmonic); it counts when its region
    holds at least ``min_share`` of the power in ``band``. Its region: around every multiple of
    half the peak frequency in the band
    (the stride, the step and their harmonics; searched within +-6 % of the multiple, as the
    cadence varies) the contiguous bins standing more than 1.5 times above the baseline (none where
    the spectrum does not rise there), and one bin more each side (the Hann window's main lobe
    leaks a peak into its neighbours). ``share``: the power of the region above the baseline
    over the band's power.

    Returns ``(peak_hz, share, mask of the region's bins (len f))``, or ``(nan, nan, None)``.
    """
    f = np.asarray(f, float)
    s = np.asarray(s, float)
    ok = (f >= band[0]) & (f <= band[1]) & np.isfinite(s) & (s > 0)
    idx = np.flatnonzero(ok)
    if idx.size < 8:
        return float("nan"), float("nan"), None
    lf, ly = np.log10(f[idx]), np.log10(s[idx])
    df = f[1] - f[0]
    hw = np.maximum(half_width_dec, np.log10((f[idx] + 3 * df) / f[idx]))
    base = _running_median(lf, ly, hw)
    exc = ly - base
    if n_segments:
        prominence = max(prominence, 10 ** (3 * 0.4343 / math.sqrt(n_segments)))
    srch = (f[idx] >= search_hz[0]) & (f[idx] <= search_hz[1]) & (exc >= np.log10(prominence))
    if not srch.any():
        return float("nan"), float("nan"), None
    # the prominent bin with the most power above the baseline: the fundamental, not a harmonic
    over = s[idx] - 10 ** base
    j = int(np.flatnonzero(srch)[np.argmax(over[srch])])
    # a stronger second harmonic (vertical acceleration often peaks at twice the step rate): the
    # fundamental is the prominent bin near half its frequency holding at least a quarter of its power
    si = s[idx]
    local_max = np.r_[False, (si[1:-1] >= si[:-2]) & (si[1:-1] >= si[2:]), False]
    half = np.flatnonzero(srch & local_max & (np.abs(f[idx] - f[idx[j]] / 2) <= max(1.5 * df, 0.03 * f[idx[j]])))
    if half.size and over[half].max() >= 0.25 * over[j]:
        j = int(half[np.argmax(over[half])])
    f0 = float(f[idx[j]])
    high = exc > np.log10(1.5)
    region = np.zeros(idx.size, bool)
    for h in np.arange(0.5 * f0, band[1] + df, 0.5 * f0):
        near = np.flatnonzero(np.abs(f[idx] - h) <= max(1.5 * df, 0.06 * h))   # the cadence varies: wider up
        if near.size == 0:
            continue
        c = int(near[np.argmax(exc[near])])
        if not high[c]:
            continue
        a = c
        while a > 0 and high[a - 1]:
            a -= 1
        b = c
        while b < idx.size - 1 and high[b + 1]:
            b += 1
        region[max(a - 1, 0):b + 2] = True   # and a bin each side: the Hann window's main lobe is 4 bins wide
    excess_power = np.sum((s[idx] - 10 ** base)[region])
    share = float(excess_power / np.sum(s[idx]))
    if share < min_share:
        return float("nan"), float("nan"), None
    mask = np.zeros(f.size, bool)
    mask[idx[region]] = True
    return f0, share, mask


def band_end(f, s, floor, low_hz, high_hz, bins_per_decade, factor):
    """The frequency where the spectrum first comes within ``factor`` of the floor (both
    averaged in the same log bins, from ``low_hz`` up): the lower edge of that bin, else
    ``high_hz``. ``floor`` None: ``high_hz``."""
    if floor is None:
        return high_hz
    edges = log_bins(low_hz, high_hz, bins_per_decade)
    ok = (f >= low_hz) & (f <= high_hz) & (s > 0) & np.isfinite(s) & (floor > 0)
    b = np.clip(np.searchsorted(edges, np.log10(np.where(ok, f, 1.0)), side="right") - 1, 0, len(edges) - 2)
    for i in range(len(edges) - 1):
        m = ok & (b == i)
        if m.any() and np.mean(np.log10(s[m])) <= np.mean(np.log10(floor[m])) + math.log10(factor):
            return float(10 ** edges[i])
    return high_hz


NAN = float("nan")
COLUMNS = ("psd_low_slope", "psd_low_slope_lo", "psd_low_slope_hi", "psd_high_slope", "psd_high_slope_lo",
           "psd_high_slope_hi", "psd_transition_hz", "psd_transition_lo_hz", "psd_transition_hi_hz", "psd_fit_r2",
           "psd_fit_rms_dec", "psd_band_low_hz", "psd_band_high_hz", "psd_floor_density", "peak_hz", "peak_share")


#: a peak holding at least this share of the band's power is the spectrum: no power laws (rule 2)
DOMINANT_SHARE = 0.5


def describe_spectrum(f, s, boot=None, floor=None, floor_source="none", *, low_hz=0.5, high_hz=25.0,
                      bins_per_decade=20, min_points=4, floor_factor=10.0, n_segments=None, min_segments=10,
                      peak="exclude") -> tuple[dict[str, float], list[str]]:
    """The row's spectral figures (:data:`COLUMNS`) and note parts (list of str) of the density
    ``s`` at ``f``; ``boot`` (r, len f) bootstrap densities (:meth:`Welch.bootstrap`) or None;
    ``floor`` (len f) the noise floor density or None (``floor_source`` says where it is from);
    ``peak``: ``exclude`` (a dominant peak's bins left out of the fit), ``flag`` (reported only)
    or None (not looked for)."""
    out = dict.fromkeys(COLUMNS, NAN)
    notes: list[str] = []
    f = np.asarray(f, float)
    s = np.asarray(s, float)
    hi = band_end(f, s, floor, low_hz, high_hz, bins_per_decade, floor_factor)
    out.update(psd_band_low_hz=low_hz, psd_band_high_hz=hi)
    if floor is not None:
        out["psd_floor_density"] = float(np.interp(hi, f, floor))
        if hi < high_hz:
            notes.append(f"band ends at {hi:.3g} Hz, where the spectrum is within {floor_factor:g}x of the noise floor "
                         f"({floor_source})")
    if n_segments is not None and n_segments < min_segments:
        notes.append(f"too little data for a spectral fit: {n_segments} Welch segments < {min_segments} (a longer "
                     "recording or a shorter --segment)")
        return out, notes
    if floor is not None:   # independent noise adds its power: the head's is the difference, kept
        fl = np.where(np.isfinite(floor), floor, 0.0)   # at least 1/floor_factor of the measured (one
        s = np.maximum(s - fl, s / floor_factor)          # noisy linear bin never goes to or below 0)
        boot = None if boot is None else np.maximum(boot - fl, boot / floor_factor)
    keep = None
    if peak in ("exclude", "flag"):
        dominant, keep = _gait_peak(out, notes, f, s, low_hz, hi, n_segments, peak)
        if dominant:
            return out, notes
    x, y = log_binned(f, s, low_hz, hi, bins_per_decade, keep)
    if not _power_law_fit(out, notes, x, y, low_hz, hi, bins_per_decade, min_points, keep is not None):
        return out, notes
    if boot is not None and len(boot) >= 20:
        xb, yb = log_binned(f, boot, low_hz, hi, bins_per_decade, keep)
        fb = _fit_binned(xb, yb, min_points) if np.array_equal(xb, x) else None
        if fb is None:
            notes.append("no intervals: a bootstrap replicate has no power in a bin the figure uses")
        elif not _intervals(out, notes, fb, len(boot), low_hz, hi):
            return dict(out, **{k: NAN for k in COLUMNS if k.startswith("psd_") and not k.startswith(
                ("psd_band", "psd_floor"))}), notes
    return out, notes


def _gait_peak(out: dict[str, float], notes: list[str], f: np.ndarray, s: np.ndarray, low_hz: float, hi: float,
               n_segments, peak: str) -> tuple[bool, np.ndarray | None]:
    """Look for a dominant peak (:func:`find_peak`) in the band; report it in ``out`` and
    ``notes``. ``(dominant, keep)``: dominant, the peak is the spectrum (no power laws); keep,
    the bins the fit uses (None: all)."""
    f0, share, mask = find_peak(f, s, (low_hz, hi), n_segments=n_segments)
    if mask is None:
        return False, None
    out.update(peak_hz=f0, peak_share=share)
    if peak == "exclude" and share >= DOMINANT_SHARE:
        notes.append(f"the spectrum is a dominant peak at {f0:.3g} Hz and its harmonics ({share:.0%} of the "
                     f"band's power, at least {DOMINANT_SHARE:.0%}), not two power laws: no power-law figures "
                     "(--gait-peak flag fits them anyway)")
        return True, None
    if peak == "exclude":
        notes.append(f"dominant peak at {f0:.3g} Hz ({share:.0%} of the band's power): its bins and harmonics "
                     "left out of the power-law fit")
        return False, ~mask
    notes.append(f"dominant peak at {f0:.3g} Hz ({share:.0%} of the band's power): flagged, fitted with the "
                 "power laws (--gait-peak flag)")
    return False, None


def _power_law_fit(out: dict[str, float], notes: list[str], x: np.ndarray, y: np.ndarray, low_hz: float, hi: float,
                   bins_per_decade: int, min_points: int, holes: bool) -> bool:
    """The two-power-law fit of the log bins ``(x, y)`` into ``out`` (slopes, transition, R^2,
    RMS residual); False, with a note, when there is none to report: too few bins, the best
    breakpoint on the edge, or (``holes``: a peak's bins left out) a transition in such a hole."""
    fit = _fit_binned(x, np.atleast_2d(y), min_points)
    if fit is None:
        notes.append(f"too few frequency bins for the two-power-law fit: {x.size} log bins in {low_hz:g}-{hi:.3g} Hz, "
                     f"{min_points} needed either side of the transition")
        return False
    lo_s, hi_s, lx, edge, sse = (v[0] for v in fit)
    if edge:
        notes.append(f"no transition inside {low_hz:g}-{hi:.3g} Hz (the best breakpoint is on the edge of the "
                     "allowed range): one power law describes the band")
        return False
    if holes and 0 < np.searchsorted(x, lx) < x.size:
        i = int(np.searchsorted(x, lx))
        if x[i] - x[i - 1] > 2.5 / bins_per_decade:   # inside a hole the peak left: the data do not place it
            notes.append(f"the transition falls where the dominant peak's bins were left out ({10 ** x[i - 1]:.3g}-"
                         f"{10 ** x[i]:.3g} Hz): not placed at this resolution (a longer --segment)")
            return False
    sst = float(np.sum((y - y.mean()) ** 2))
    out.update(psd_low_slope=float(lo_s), psd_high_slope=float(hi_s), psd_transition_hz=float(10 ** lx),
               psd_fit_r2=1 - float(sse) / sst if sst > 0 else NAN, psd_fit_rms_dec=math.sqrt(float(sse) / x.size))
    return True


def _intervals(out: dict[str, float], notes: list[str], fb, n_boot: int, low_hz: float, hi: float) -> bool:
    """The 95 % percentile intervals of the slopes and the transition from the bootstrap fits
    ``fb`` into ``out``; False, with a note, when the two slopes do not differ (no transition)."""
    d_lo, d_hi = np.percentile(fb[1] - fb[0], [2.5, 97.5])
    if d_lo <= 0 <= d_hi:   # the two laws are one: no transition to report
        notes.append(f"the two slopes do not differ (95 % interval of high - low slope {d_lo:.2f} to "
                     f"{d_hi:.2f}): no transition inside {low_hz:g}-{hi:.3g} Hz")
        return False
    for name, v in (("psd_low_slope", fb[0]), ("psd_high_slope", fb[1]), ("psd_transition", 10 ** fb[2])):
        a, b = np.percentile(v, [2.5, 97.5])
        if name == "psd_transition":
            out.update(psd_transition_lo_hz=float(a), psd_transition_hi_hz=float(b))
        else:
            out.update({f"{name}_lo": float(a), f"{name}_hi": float(b)})
    n_edge = int(fb[3].sum())
    if n_edge > 0.025 * n_boot:
        notes.append(f"{n_edge} of {n_boot} bootstrap fits put the transition on the band's edge: its "
                     "interval reaches the edge")
    return True
