"""Head-motion statistics per activity, after Carriot, Jamali, Chacron & Cullen 2014
("Statistics of the vestibular input experienced during natural self-motion", J Neurosci
34:8347): for each motion dimension, its distribution (SD, percentiles, skewness, kurtosis)
and its power spectrum fitted by two power laws joined at a transition frequency.

Signals (:data:`SIGNALS`), all in the head frame FLU (x forward, y left, z up) when the fused
file has one (``fuse --head-frame auto|mount``; :func:`headmon.fuse.headframe.sensor_to_head`),
else in the sensor's axes as ingested (``stats.parquet``'s ``frame`` column says which):

- ``angvel_x/y/z`` (deg/s): the gyroscope minus the fusion's gyro-bias estimate; x is the
  roll, y the pitch and z the yaw axis of the head;
- ``linacc_x/y/z`` (m/s^2): gravity-free linear acceleration, the fused ``/accel_world``
  (ENU) rotated back into the head frame with the orientation, ``q^-1 a_w q``;
- ``pitch``, ``roll`` (deg): head orientation relative to gravity, the z-y'-x'' angles of
  the orientation (:func:`headmon.quat.to_rpy`; pitch positive nose down, roll positive
  right ear down), as Sinnott et al. report head orientation; they do not depend on yaw.

Per (scope, signal), from one pass in batches with memory that does not grow with the
recording (:class:`StatsAccumulator`):

- exact moments (:class:`~headmon.stats.accumulate.Moments`): mean, SD, RMS, skewness and
  Pearson's kurtosis (3 for a Gaussian, the convention of the thesis's §4.1.4 and Table 4.2 and
  of ``calibrate noise``; natural head motion is heavy-tailed, well above 3);
- percentiles p01..p99 from a log-binned histogram
  (:class:`~headmon.stats.accumulate.LogHistogram`), within 0.2 % of the value (or 1e-4 of
  the unit near zero) of the exact sample percentile;
- the Welch spectrum (Welch 1967; :class:`~headmon.stats.spectrum.Welch`, segments of
  ``segment_s``) and its two-power-law description
  (:func:`~headmon.stats.spectrum.describe_spectrum`): ``psd_low_slope``,
  ``psd_high_slope`` (d log S / d log f, negative for falling power) and
  ``psd_transition_hz`` with 95 % block-bootstrap intervals, R^2 and RMS residual, over a band
  from ``fit_low_hz`` that the sensor's noise floor may end below ``fit_high_hz`` (the floor
  from ``calibrate noise`` figures or fuse's still spans, :meth:`StatsAccumulator.floor`),
  with a dominant gait peak (``peak_hz``, ``peak_share``) left out or flagged;
- envelope statistics of the six motion signals (Schneider, Cullen & Chacron 2017, PLOS ONE
  12:e0178664, "Envelope statistics of self-motion signals"): the envelope is the rectified
  signal low-passed at ``envelope_cutoff_hz`` (2nd-order Butterworth, causal, state carried
  across batches) and scaled by pi/2, so a sinusoid of amplitude A has envelope A (the
  magnitude of its analytic signal; a Hilbert transform needs the whole record);
- yaw head turns (``angvel_z`` rows): a turn is a stretch of one sign of yaw rate above
  ``turn_end_dps`` whose peak reaches ``turn_threshold_dps`` and whose angle (the integral of
  the rate over the stretch) reaches ``turn_min_amplitude_deg``; counted per hour, with the
  50th and 95th percentiles of their peak velocity and amplitude. A turn belongs to the
  scope of its peak sample.

Without a gyroscope (an accelerometer-only device, fused by :mod:`headmon.fuse.tilt`) the
``angvel_*`` rows are NaN with a note (:data:`ABSENT_NOTE`), never zeros, and there are no turns;
``linacc_*`` (gravity removed along the accelerometer's tilt: yaw does not enter ``q^-1 a_w q``),
``pitch`` and ``roll`` are computed as usual.

Scopes: ``all`` (every valid sample) and one per activity label (the samples inside that
label's windows; where windows overlap, the latest-starting one decides). A scope shorter
than ``min_duration_s`` gets NaN statistics and a ``note``. Samples the fusion flags as
(re)initialising or invalid are left out of every scope; a gap (a jump of the sample index
or of more than 1.5 sample periods in time) ends a run, so no spectrum segment, envelope or
turn spans it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from headmon.errors import ConfigError, check_number
from headmon.params import check, param
from headmon.rate import estimate_rate_hz  # the one rate estimate (median time step), as stats/files.py uses
from headmon.stats.accumulate import LogHistogram, Moments
from headmon.stats.spectrum import Welch, describe_spectrum

SIGNALS = ("angvel_x", "angvel_y", "angvel_z", "linacc_x", "linacc_y", "linacc_z", "pitch", "roll")
SIGNAL_UNITS = {"angvel_x": "deg/s", "angvel_y": "deg/s", "angvel_z": "deg/s", "linacc_x": "m/s^2",
                "linacc_y": "m/s^2", "linacc_z": "m/s^2", "pitch": "deg", "roll": "deg"}
N_MOTION = 6      # the first six signals are motion (envelopes); pitch and roll are orientation
#: the signals a recording without a gyroscope lacks, and the note of their rows
GYRO_SIGNALS = ("angvel_x", "angvel_y", "angvel_z")
ABSENT_NOTE = "not measured: no gyroscope (accelerometer-only device): no angular rate, no head turns"
YAW = 2           # column of angvel_z
PERCENTILES = (1, 5, 25, 50, 75, 95, 99)
ENVELOPE_PERCENTILES = (50, 95, 99)

#: stats.parquet columns and their units (ROW_UNIT: the row's ``unit`` column)
ROW_UNIT = "per row: see column unit"
SLOPE = "1 (d log10 S / d log10 f)"
STATS_UNITS = {
    "recording": None, "device": None, "session": None, "frame": None, "scope": None, "signal": None, "unit": None,
    "n_samples": "1", "duration_s": "s", "mean": ROW_UNIT, "sd": ROW_UNIT, "rms": ROW_UNIT,
    **{f"p{p:02d}": ROW_UNIT for p in PERCENTILES},
    "skewness": "1", "kurtosis": "1 (Pearson, 3 for a Gaussian)",
    "psd_low_slope": SLOPE, "psd_low_slope_lo": SLOPE, "psd_low_slope_hi": SLOPE,
    "psd_high_slope": SLOPE, "psd_high_slope_lo": SLOPE, "psd_high_slope_hi": SLOPE,
    "psd_transition_hz": "Hz", "psd_transition_lo_hz": "Hz", "psd_transition_hi_hz": "Hz",
    "psd_fit_r2": "1 (R^2 of log10 S in log bins)", "psd_fit_rms_dec": "decades (RMS residual of log10 S)",
    "psd_band_low_hz": "Hz", "psd_band_high_hz": "Hz", "psd_floor_density": "per row: (column unit)^2/Hz",
    "psd_floor_source": None, "peak_hz": "Hz", "peak_share": "1 (share of the band's power)",
    "psd_n_segments": "1",
    "env_mean": ROW_UNIT, **{f"env_p{p:02d}": ROW_UNIT for p in ENVELOPE_PERCENTILES}, "env_max": ROW_UNIT,
    "turns_n": "1", "turns_per_h": "1/h", "turn_peak_p50_dps": "deg/s", "turn_peak_p95_dps": "deg/s",
    "turn_amp_p50_deg": "deg", "turn_amp_p95_deg": "deg",
    "note": None,
}
#: the columns stats_file fills per recording (not the accumulator): who, when, and in which axes
IDENTITY_COLUMNS = ("recording", "device", "session", "frame")
#: spectra.parquet columns and their units
SPECTRA_UNITS = {"recording": None, "device": None, "session": None, "frame": None, "scope": None, "signal": None,
                 "unit": None, "freq_hz": "Hz", "psd": ROW_UNIT}


@dataclass(frozen=True)
class StatsParams:
    """Parameters of :class:`StatsAccumulator`, the one place their defaults live (``headmon
    stats``'s options are generated from the :func:`headmon.params.param` fields). Units are
    in the names; why each default is what it is:

    min_duration_s: a scope with less valid data gets NaN statistics and a note (default 10 s).
    segment_s: Welch segment length, s (default 5.12: 512 samples at 100 Hz, 0.2 Hz
        resolution). Longer: finer low-frequency resolution but fewer segments, and stretches
        shorter than a segment (short activity bouts) add nothing to the spectrum.
    fit_low_hz, fit_high_hz: frequency range of the two-power-law fit (default 0.5-25 Hz, the
        range Carriot et al. 2014 fitted; fit_high_hz must not exceed the Nyquist frequency; by
        default (None) it is 25 Hz or 0.8 x Nyquist, whichever is lower, so a 15 or 25 Hz
        recording runs with the defaults). The noise floor may end the band lower (per row).
    fit_bins_per_decade: log-spaced bins the spectrum is averaged into before the fit (20).
    floor_factor: the band ends at the first log bin whose mean log power is within this factor
        of the noise floor's (default 10: there the floor adds at most a tenth, 0.04 decade).
    min_segments: a spectrum of fewer Welch segments gets NaN figures and a note (default 10:
        the log of a 10-segment average scatters by about 0.14 decade per linear bin).
    min_fit_bins: log bins each side of the breakpoint at least (default 4).
    gait_peak: ``exclude`` (default) leaves a dominant peak's bins out of the fit, ``flag``
        only reports it (``peak_hz``, ``peak_share``; the note says which).
    bootstrap, bootstrap_seed: replicates of the block bootstrap over Welch segments for the
        95 % intervals (default 200; 0: no intervals) and its seed (fixed: the same file gives
        the same table).
    turn_threshold_dps: a yaw turn's peak rate must reach this, deg/s (default 40: well above
        the yaw sway of walking, below the 60-85 deg/s of a turn while walking).
    turn_end_dps: a turn lasts while the yaw rate keeps its sign above this, deg/s (10).
    turn_min_amplitude_deg: and turns the head at least this far, deg (default 10).
    envelope_cutoff_hz: low-pass cutoff of the envelope, Hz (default 1: the envelope follows
        changes of intensity slower than a second, not the oscillation of each step).
    quantile_rel: relative bin width of the percentile histograms (default 0.002).
    """

    min_duration_s: float = param(10.0, "Shortest scope with statistics; a shorter one gets NaN and a note.",
                                  unit="s", range={"at_least": 0}, option="--min-duration")
    segment_s: float = param(5.12, "Welch segment length (frequency resolution 1/segment).", unit="s",
                             range={"above": 0}, option="--segment")
    fit_low_hz: float = param(0.5, "Lowest frequency of the two-power-law fit.", unit="Hz", range={"above": 0},
                              option="--fit-low")
    fit_high_hz: float | None = param(None, "Highest frequency of the two-power-law fit (at most the Nyquist "
                                      "frequency); the noise floor may end the band lower. Default: 25 Hz or 0.8 x "
                                      "the Nyquist frequency, whichever is lower.", unit="Hz", range={"above": 0},
                                      option="--fit-high", kind=float)
    fit_bins_per_decade: int = 20
    floor_factor: float = param(10.0, "The fit band ends where the spectrum comes within this factor of the sensor's "
                                      "noise floor (a ratio of densities).", range={"above": 1},
                                option="--floor-factor")
    min_segments: int = param(10, "Fewest Welch segments a spectral fit is made from (fewer: NaN and a note).",
                              range={"at_least": 1}, option="--min-segments")
    min_fit_bins: int = 4
    gait_peak: str = param("exclude", "A dominant spectral peak (gait) and its harmonics: left out of the power-law "
                                      "fit (exclude) or only reported (flag).", choices=("exclude", "flag"),
                           option="--gait-peak")
    bootstrap: int = param(200, "Bootstrap replicates over Welch segment blocks for the 95 % intervals (0: none).",
                           range={"at_least": 0}, option="--bootstrap")
    bootstrap_seed: int = 0
    turn_threshold_dps: float = param(40.0, "Peak yaw rate a head turn must reach.", unit="deg/s",
                                      range={"above": 0}, option="--turn-threshold")
    turn_end_dps: float = param(10.0, "A head turn lasts while the yaw rate keeps its sign above this (at most "
                                      "--turn-threshold).", unit="deg/s", range={"at_least": 0}, option="--turn-end")
    turn_min_amplitude_deg: float = param(10.0, "Smallest head-turn angle counted.", unit="deg",
                                          range={"at_least": 0}, option="--turn-min-amplitude")
    envelope_cutoff_hz: float = param(1.0, "Low-pass cutoff of the envelope (rectified signal).", unit="Hz",
                                      range={"above": 0}, option="--envelope-cutoff")
    quantile_rel: float = 0.002

    def __post_init__(self):
        check(self)   # the ranges of the option fields; then what relates two of them
        if self.fit_high_hz is not None:
            check_number("--fit-high", self.fit_high_hz, above=self.fit_low_hz, unit="Hz",
                         hint=" (above --fit-low)")
        check_number("fit_bins_per_decade", self.fit_bins_per_decade, at_least=2)
        check_number("min_fit_bins", self.min_fit_bins, at_least=2)
        if 0 < self.bootstrap < 20:
            raise ConfigError(f"--bootstrap {self.bootstrap}: give 0 (no intervals) or at least 20 replicates "
                              "(a 95 % interval needs its 2.5 % tails)")
        check_number("--turn-end", self.turn_end_dps, at_least=0, at_most=self.turn_threshold_dps, unit="deg/s",
                     hint=" (at most --turn-threshold)")
        check_number("quantile_rel", self.quantile_rel, above=0, at_most=0.1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def fit_high_at(self, rate_hz: float) -> float:
        """The fit band's upper limit at ``rate_hz``: ``--fit-high``, else 25 Hz or 0.8 x Nyquist
        (an anti-alias filter bends the spectrum near Nyquist), whichever is lower."""
        return self.fit_high_hz if self.fit_high_hz is not None else min(25.0, 0.4 * rate_hz)

    def check_rate(self, rate_hz: float, where=""):
        """ConfigError when the frequencies do not fit the sampling rate."""
        nyq = rate_hz / 2
        at = f"{where}: " if where else ""
        if self.fit_high_hz is None and not self.fit_low_hz < self.fit_high_at(rate_hz):
            raise ConfigError(f"{at}--fit-low {self.fit_low_hz:g} Hz is not below the fit band's default upper limit "
                              f"({self.fit_high_at(rate_hz):g} Hz at {rate_hz:g} Hz sampling): pass a lower --fit-low")
        if self.fit_high_hz is not None and self.fit_high_hz > nyq:
            raise ConfigError(f"{at}--fit-high {self.fit_high_hz:g} Hz is above the Nyquist frequency ({nyq:g} Hz at "
                              f"{rate_hz:g} Hz sampling): pass --fit-high {nyq:g} or lower")
        if self.envelope_cutoff_hz >= nyq:
            raise ConfigError(f"{at}--envelope-cutoff {self.envelope_cutoff_hz:g} Hz must be below the Nyquist "
                              f"frequency ({nyq:g} Hz)")
        if int(round(self.segment_s * rate_hz)) < 16:
            raise ConfigError(f"{at}--segment {self.segment_s:g} s is under 16 samples at {rate_hz:g} Hz; "
                              "pass a longer segment")


def head_signals(gyro_rad_s, accel_world, orientation, gyro_bias=None, rpy=None, sensor_to_head=None) -> np.ndarray:
    """The eight signals (n, 8) in the order of :data:`SIGNALS` from fused arrays.

    ``gyro_rad_s`` (n, 3) sensor frame; ``accel_world`` (n, 3) m/s^2 gravity-free ENU;
    ``orientation`` (n, 4) sensor-to-ENU quaternions (w, x, y, z); ``gyro_bias`` (n, 3) rad/s
    or None; ``rpy`` (n, 3) rad: :func:`headmon.quat.to_rpy` of ``orientation`` when the caller
    has it (``StageFile`` derives it on every /orientation read), else computed here.
    ``sensor_to_head`` (4,): the rotation ``fuse --head-frame`` recorded
    (:func:`headmon.fuse.headframe.sensor_to_head`); the signals are then in the head's axes
    (``q_head = q_sensor (x) conj(sensor_to_head)``), else (None) in the sensor's.
    Angular velocity in deg/s, linear acceleration rotated into the head frame, pitch and
    roll in deg.
    """
    from headmon import quat as Q
    from headmon.fuse.headframe import head_orientation, head_rates

    g = np.asarray(gyro_rad_s, float)
    if gyro_bias is not None:
        g = g - gyro_bias
    q = np.asarray(orientation, float)
    if sensor_to_head is not None:
        g = head_rates(g, sensor_to_head)
        q = head_orientation(q, sensor_to_head)
        rpy = None
    out = np.empty((len(g), 8))
    out[:, 0:3] = np.degrees(g)
    out[:, 3:6] = Q.rotate_inverse(q, accel_world)
    rpy = Q.to_rpy(q) if rpy is None else rpy
    out[:, 6] = np.degrees(rpy[:, 1])
    out[:, 7] = np.degrees(rpy[:, 0])
    return out


def scope_of(t_ns, win_start_ns, win_end_ns, win_label):
    """Label index (n,) of the window ``[start, end)`` holding each time, -1 outside every window.

    Windows must be sorted by start; where they overlap the latest-starting one decides."""
    t_ns = np.asarray(t_ns)
    pos = np.searchsorted(win_start_ns, t_ns, side="right") - 1
    ok = pos >= 0
    p = np.maximum(pos, 0)
    inside = ok & (t_ns < np.asarray(win_end_ns)[p]) if len(win_start_ns) else np.zeros(len(t_ns), bool)
    return np.where(inside, np.asarray(win_label)[p] if len(win_start_ns) else -1, -1)


def _runs(mask, brk):
    """(starts, ends) of the maximal stretches of ``mask`` with no break inside; ``brk[i]``:
    sample i does not follow sample i-1 (a gap)."""
    begin = mask.copy()
    begin[1:] &= ~mask[:-1] | brk[1:]
    end = mask.copy()
    end[:-1] &= ~mask[1:] | brk[1:]
    return np.flatnonzero(begin), np.flatnonzero(end) + 1


class StatsAccumulator:
    """The streaming core: ``update()`` batch by batch, then ``result()``.

    ``rate_hz``: the sampling rate (Welch, envelope filter, durations); ``labels``: the
    activity labels (scope indices 0..L-1 in ``update``'s ``scope``). State is bounded: per
    scope a few histograms of ~20,000 bins and one spectrum, plus one unfinished Welch
    segment and envelope filter state; any split of a stream into batches gives the same
    result (the turn and Welch states carry across).
    """

    #: still time the white-noise level is estimated from at least, s
    MIN_STILL_S = 10.0

    def __init__(self, rate_hz: float, labels=(), params: StatsParams = StatsParams(), noise_floor=None,
                 absent=()):
        """``noise_floor``: None, or ``(densities (6,), source)``: the white-noise density of
        the six motion signals in their units^2/Hz (e.g. from ``calibrate noise``) and where it
        is from; without it the floor is estimated from the samples ``update`` marks ``still``.
        ``absent``: names of :data:`SIGNALS` the recording does not measure (``angvel_x/y/z``
        without a gyroscope, :data:`ABSENT_NOTE`): their values are ignored (they do not take
        the other signals' samples out), their rows are NaN with a note, never zeros."""
        from scipy import signal

        check_number("sample rate", rate_hz, above=0, unit="Hz")
        params.check_rate(rate_hz)
        self.p, self.rate = params, float(rate_hz)
        self.scopes = ["all", *[str(s) for s in labels]]
        if len(set(self.scopes)) != len(self.scopes):
            raise ConfigError(f"activity labels must be distinct and not 'all' (got {list(labels)})")
        S = len(self.scopes)
        rel = params.quantile_rel
        # distributions per group: each label, then "outside every window"; the 'all' scope's
        # are their union (merged exactly at the end), so every sample is counted once
        G = S
        self.moments = [Moments(8) for _ in range(G)]
        self.hist = [LogHistogram(8, rel=rel) for _ in range(G)]
        self.env_sum = np.zeros((G, N_MOTION))   # the envelope's mean: its sum over the group's samples
        self.env_hist = [LogHistogram(N_MOTION, rel=rel) for _ in range(G)]
        self.turn_peak = [LogHistogram(1, rel=rel) for _ in range(S)]
        self.turn_amp = [LogHistogram(1, rel=rel) for _ in range(S)]
        self.turns_n = np.zeros(S, np.int64)
        self.nperseg = int(round(params.segment_s * self.rate))
        self.welch = [Welch(8, self.nperseg, self.rate) for _ in range(S)]
        self._sos = signal.butter(2, params.envelope_cutoff_hz, fs=self.rate, output="sos")
        self._sos_zi = signal.sosfilt_zi(self._sos)  # (sections, 2) steady state for a unit step
        self._zi = None           # envelope filter state of the run in progress
        # the turn in progress at the end of the last batch: (sign, peak, amplitude, scope of the peak)
        self._turn: tuple[int, float, float, int] | None = None
        self._last_t: int | None = None
        self._last_idx: int | None = None
        self._last_member = np.zeros(S, bool)
        self.n_seen = 0
        self.n_excluded = 0
        self.n_gaps = 0
        self.noise_floor = noise_floor
        self.absent = np.array([name in set(absent) for name in SIGNALS], bool)
        self.still_d2 = np.zeros(8)     # sum of squared successive differences inside still spans
        self.still_n = 0                # and their count
        self._still_prev = None         # the last sample of the previous batch when it was still

    # ------------------------------------------------------------------ update
    def update(self, t_ns, x, scope=None, sample_index=None, valid=None, still=None):
        """Add a batch: ``t_ns`` (n,) int64, ``x`` (n, 8) signals (:func:`head_signals`),
        ``scope`` (n,) label index or -1 (None: no activities), ``sample_index`` (n,) or None,
        ``valid`` (n,) bool or None (samples to leave out, e.g. the fusion's initialising),
        ``still`` (n,) bool or None: inside a still span of ``fuse`` (the noise floor's samples)."""
        t_ns = np.asarray(t_ns, np.int64)
        x = np.asarray(x, float)
        n = len(t_ns)
        if n == 0:
            return
        if self.absent.any():   # not measured: zeros through the accumulators, NaN rows in result()
            x = x.copy()
            x[:, self.absent] = 0.0
        ok = np.isfinite(x).all(axis=1)
        if valid is not None:
            ok &= np.asarray(valid, bool)
        self.n_seen += n
        self.n_excluded += int(n - ok.sum())
        brk = self._breaks(t_ns, sample_index)
        self.n_gaps += int(brk[1:].sum() + (brk[0] and self._last_t is not None))
        sc = np.full(n, -1, np.int64) if scope is None else np.asarray(scope, np.int64)
        masks = [ok] + [ok & (sc == j) for j in range(len(self.scopes) - 1)]
        env = self._envelope(x, ok, brk)
        self._turns(x[:, YAW], ok, brk, sc)
        L = len(self.scopes) - 1
        group = np.where(ok, np.where(sc >= 0, sc, L), L + 1)       # L + 1: left out
        order = np.argsort(group, kind="stable")
        bounds = np.searchsorted(group[order], np.arange(L + 2))
        order = order[:bounds[L + 1]]              # the samples kept, grouped
        xo, eo = x[order], env[order]
        xi, ei = self.hist[0].index(xo), self.env_hist[0].index(eo)   # bins once, shared by the groups
        for g in range(L + 1):
            a, b = bounds[g], bounds[g + 1]
            if a == b:
                continue
            xs, es = xo[a:b], eo[a:b]
            self.moments[g].update(xs)
            self.hist[g].add(xi[a:b], xs.min(axis=0), xs.max(axis=0))
            self.env_sum[g] += es.sum(axis=0)
            self.env_hist[g].add(ei[a:b], es.min(axis=0), es.max(axis=0))
        for s, m in enumerate(masks):
            if not m.any():
                continue
            starts, ends = _runs(m, brk)
            for r, (a, b) in enumerate(zip(starts, ends)):
                cont = r == 0 and a == 0 and not brk[0] and self._last_member[s]
                self.welch[s].update(x[a:b], cont)
        self._still(x, ok, brk, still)
        self._last_member = np.array([m[-1] for m in masks])
        self._last_t = int(t_ns[-1])
        self._last_idx = None if sample_index is None else int(np.asarray(sample_index)[-1])

    def _still(self, x, ok, brk, still):
        """Successive differences of the signals inside still spans (never across a gap)."""
        if still is None:
            self._still_prev = None
            return
        m = ok & np.asarray(still, bool)
        prev = np.empty_like(m)
        prev[1:] = m[:-1]
        prev[0] = self._still_prev is not None
        pair = m & prev & ~brk
        if pair.any():
            xp = np.empty_like(x)
            xp[1:] = x[:-1]
            if self._still_prev is not None:
                xp[0] = self._still_prev
            d = x[pair] - xp[pair]
            self.still_d2 += np.einsum("ij,ij->j", d, d)
            self.still_n += int(pair.sum())
        self._still_prev = x[-1].copy() if m[-1] else None

    def floor(self):
        """``(white (6,) or None, source)``: the white-noise density (unit^2/Hz) of the six
        motion signals. From ``noise_floor`` when given; else from the still spans' successive
        differences (for white noise of variance s^2, var(diff) = 2 s^2 and the one-sided
        density is 2 s^2 / fs = var(diff) / fs; the slow sway of a head at rest hardly
        changes a difference), when they hold at least :attr:`MIN_STILL_S`; else None."""
        if self.noise_floor is not None:
            return np.asarray(self.noise_floor[0], float), str(self.noise_floor[1])
        still_s = self.still_n / self.rate
        if still_s >= self.MIN_STILL_S:
            white = self.still_d2[:N_MOTION] / self.still_n / self.rate
            return white, f"still spans: white level from successive differences over {still_s:.0f} s"
        return None, "none" if self.still_n == 0 else f"none (still spans hold {still_s:.1f} s < {self.MIN_STILL_S:g} s)"

    def floor_density(self, c, freqs, white):
        """The floor of signal ``c`` at ``freqs``: the white level of a motion signal; for pitch
        (roll) the integrated rate noise of angvel_y (angvel_x), white / (2 pi f)^2."""
        if white is None or self.absent[c] or (c >= N_MOTION and self.absent[:3].any()):
            return None   # no gyroscope: pitch and roll come from the accelerometer, not integrated rates
        if c < N_MOTION:
            return np.full(len(freqs), white[c])
        w = white[1] if SIGNALS[c] == "pitch" else white[0]
        with np.errstate(divide="ignore"):
            return w / (2 * np.pi * np.asarray(freqs, float)) ** 2

    def _breaks(self, t_ns, sample_index):
        """brk[i]: sample i does not follow sample i-1 (brk[0]: the last sample of the previous batch):
        a time step of 0, negative or over 1.5 sample periods, or a jump of the sample index."""
        n = len(t_ns)
        brk = np.zeros(n, bool)
        prev_t = np.empty(n, np.int64)
        prev_t[1:] = t_ns[:-1]
        prev_t[0] = t_ns[0] - int(round(1e9 / self.rate)) if self._last_t is None else self._last_t
        dt = t_ns - prev_t
        brk |= (dt <= 0) | (dt > 1.5e9 / self.rate)
        if sample_index is not None:
            idx = np.asarray(sample_index, np.int64)
            di = np.empty(n, np.int64)
            di[1:] = np.diff(idx)
            di[0] = 1 if self._last_idx is None else idx[0] - self._last_idx
            # dropped samples or a counter reset; an index that stays put (a source without a
            # counter) says nothing, and the time stamps still tell
            brk |= (di > 1) | (di < 0)
        if self._last_t is None:
            brk[0] = True
        return brk

    def _envelope(self, x, ok, brk):
        """pi/2 x low-passed |signal| of the six motion columns, (n, 6); NaN where not ok."""
        from scipy import signal

        env = np.full((len(x), N_MOTION), np.nan)
        starts, ends = _runs(ok, brk)
        for r, (a, b) in enumerate(zip(starts, ends)):
            v = np.abs(x[a:b, :N_MOTION])
            cont = r == 0 and a == 0 and not brk[0] and self._last_member[0] and self._zi is not None
            zi = self._zi if cont else self._sos_zi[:, :, None] * v[0][None, None, :]
            y, self._zi = signal.sosfilt(self._sos, v, axis=0, zi=zi)
            env[a:b] = (math.pi / 2) * y
        return env

    def _turns(self, w, ok, brk, sc):
        """Find yaw turns in this batch's runs (deg/s), carrying the turn in progress."""
        p = self.p
        starts, ends = _runs(ok, brk)
        n = len(w)
        if len(starts) == 0 or starts[0] != 0 or brk[0] or not self._last_member[0]:
            self._finish_turn()
        for a, b in zip(starts, ends):
            if a != 0:
                self._finish_turn()
            seg = w[a:b]
            s = np.sign(seg) * (np.abs(seg) > p.turn_end_dps)
            change = np.flatnonzero(np.diff(s) != 0) + 1
            e_start = np.r_[0, change]
            e_end = np.r_[change, len(seg)]
            absw = np.abs(seg)
            peak = np.maximum.reduceat(absw, e_start)
            amp = np.add.reduceat(seg, e_start) / self.rate
            sign = s[e_start]
            # the scope of each event's (first) peak sample: exact however the stream is split
            is_peak = np.flatnonzero(absw == np.repeat(peak, e_end - e_start))
            event_of = np.searchsorted(e_start, is_peak, side="right") - 1
            peak_scope = sc[a + is_peak[np.unique(event_of, return_index=True)[1]]]
            keep = sign != 0
            idx = np.flatnonzero(keep)
            if len(idx) == 0:
                self._finish_turn()
                continue
            first = idx[0]
            # the turn in progress continues only into an event of its sign starting at sample 0
            if self._turn is not None and not (e_start[first] == 0 and sign[first] == self._turn[0]):
                self._finish_turn()
            if self._turn is not None:
                _, t_peak, t_amp, t_scope = self._turn
                if t_peak >= peak[first]:   # the earlier sample wins a tie, as in one piece
                    peak[first], peak_scope[first] = t_peak, t_scope
                amp[first] += t_amp
                self._turn = None
            last = idx[-1]
            open_end = b == n and e_end[last] == len(seg)   # may continue into the next batch
            done = idx[:-1] if open_end else idx
            self._count(peak[done], amp[done], peak_scope[done])
            if open_end:
                self._turn = (int(sign[last]), float(peak[last]), float(amp[last]), int(peak_scope[last]))

    def _finish_turn(self):
        if self._turn is not None:
            _, peak, amp, scope = self._turn
            self._count(np.array([peak]), np.array([amp]), np.array([scope]))
            self._turn = None

    def _count(self, peak, amp, scope):
        p = self.p
        real = (peak >= p.turn_threshold_dps) & (np.abs(amp) >= p.turn_min_amplitude_deg)
        if not real.any():
            return
        peak, amp, scope = peak[real], np.abs(amp[real]), scope[real]
        for s, m in [(0, np.ones(len(peak), bool))] + [(j + 1, scope == j) for j in range(len(self.scopes) - 1)]:
            if m.any():
                self.turns_n[s] += int(m.sum())
                self.turn_peak[s].update(peak[m])
                self.turn_amp[s].update(amp[m])

    # ------------------------------------------------------------------ result
    def result(self) -> tuple[dict[str, list], dict[str, Any]]:
        """``(table, spectra)``: dicts of columns (:data:`STATS_UNITS` without the identity
        columns; :data:`SPECTRA_UNITS`' scope, signal, unit, freq_hz, psd)."""
        self._finish_turn()
        cols: dict[str, list] = {k: [] for k in STATS_UNITS if k not in IDENTITY_COLUMNS}
        spec: dict[str, list] = {"scope": [], "signal": [], "unit": [], "freq_hz": [], "psd": []}
        freqs = self.welch[0].freqs_hz
        white, floor_source = self.floor()
        for s, scope in enumerate(self.scopes):
            fig = self._scope_figures(s)
            for c, name in enumerate(SIGNALS):
                row = self._row(s, scope, c, fig, freqs, white, floor_source, cols)
                for k in cols:
                    cols[k].append(row[k])
                if fig.nseg and row["duration_s"] >= self.p.min_duration_s and not self.absent[c]:
                    m = len(freqs)
                    spec["scope"] += [scope] * m
                    spec["signal"] += [name] * m
                    spec["unit"] += [f"({SIGNAL_UNITS[name]})^2/Hz"] * m
                    spec["freq_hz"].append(freqs)
                    spec["psd"].append(fig.psd[c])
        out: dict[str, Any] = dict(spec)
        out["freq_hz"] = np.concatenate(spec["freq_hz"]) if spec["freq_hz"] else np.zeros(0)
        out["psd"] = np.concatenate(spec["psd"]) if spec["psd"] else np.zeros(0)
        return cols, out

    def _scope_figures(self, s: int) -> _ScopeFigures:
        """The merged accumulators of scope ``s``, turned into moments, percentiles and spectrum."""
        if s == 0:   # all: the union of every group (labels and outside the windows)
            mom_acc, hist, env_hist = (Moments.combined(self.moments), LogHistogram.combined(self.hist),
                                       LogHistogram.combined(self.env_hist))
            env_sum = self.env_sum.sum(axis=0)
        else:
            g = s - 1
            mom_acc, hist, env_hist, env_sum = self.moments[g], self.hist[g], self.env_hist[g], self.env_sum[g]
        return _ScopeFigures(mom=mom_acc.result(), pct=hist.quantiles(np.array(PERCENTILES) / 100),
                             env_pct=env_hist.quantiles(np.array(ENVELOPE_PERCENTILES) / 100),
                             env_max=env_hist.hi, env_sum=env_sum, psd=self.welch[s].psd(),
                             nseg=self.welch[s].n_segments)

    def _row(self, s: int, scope: str, c: int, fig: _ScopeFigures, freqs: np.ndarray, white: np.ndarray | None,
             floor_source: str, cols: dict[str, list]) -> dict[str, Any]:
        """The stats.parquet row of signal ``c`` in scope ``s``: NaN with a note when not
        measured or too short, else every figure."""
        p = self.p
        name = SIGNALS[c]
        n = int(fig.mom["n"][c])
        dur = n / self.rate
        row: dict[str, Any] = {"scope": scope, "signal": name, "unit": SIGNAL_UNITS[name], "n_samples": n,
                               "duration_s": dur, "psd_n_segments": fig.nseg, "note": None}
        nan = float("nan")
        for k in cols:
            row.setdefault(k, None if k == "psd_floor_source" else nan)
        if self.absent[c]:
            row["note"] = ABSENT_NOTE
            row["turns_n"] = None
            return row
        if dur < p.min_duration_s:
            row["note"] = (f"too little data: {dur:.1f} s < {p.min_duration_s:g} s (--min-duration)"
                           if n else "no data in this scope")
            row["turns_n"] = 0 if c == YAW else None
            return row
        mom = fig.mom
        row.update(mean=mom["mean"][c], sd=mom["sd"][c], rms=mom["rms"][c],
                   skewness=mom["skewness"][c], kurtosis=mom["kurtosis"][c])
        row.update({f"p{pp:02d}": fig.pct[c, i] for i, pp in enumerate(PERCENTILES)})
        if fig.nseg:
            row.update(self._spectrum_figures(s, c, fig, freqs, white, floor_source))
        else:
            row["note"] = (f"no spectrum: no stretch of {p.segment_s:g} s without a gap or a change "
                           "of activity (--segment)")
        if c < N_MOTION:
            row.update(env_mean=fig.env_sum[c] / n, env_max=fig.env_max[c])
            row.update({f"env_p{pp:02d}": fig.env_pct[c, i] for i, pp in enumerate(ENVELOPE_PERCENTILES)})
        row.update(self._turn_figures(s, dur) if c == YAW else {"turns_n": None})
        return row

    def _spectrum_figures(self, s: int, c: int, fig: _ScopeFigures, freqs: np.ndarray, white: np.ndarray | None,
                          floor_source: str) -> dict[str, Any]:
        """The two-power-law figures of signal ``c``'s spectrum in scope ``s`` (with bootstrap
        intervals when there are enough segments), its floor source and its note."""
        p = self.p
        boot = None
        if p.bootstrap and fig.nseg >= p.min_segments:
            rng = np.random.default_rng([p.bootstrap_seed, s, c])
            boot = self.welch[s].bootstrap(p.bootstrap, rng, c)
        out, notes = describe_spectrum(
            freqs, fig.psd[c], boot, self.floor_density(c, freqs, white), floor_source,
            low_hz=p.fit_low_hz, high_hz=p.fit_high_at(self.rate), bins_per_decade=p.fit_bins_per_decade,
            min_points=p.min_fit_bins, floor_factor=p.floor_factor, n_segments=fig.nseg,
            min_segments=p.min_segments, peak=p.gait_peak)
        return {**out, "psd_floor_source": floor_source, "note": "; ".join(notes) or None}

    def _turn_figures(self, s: int, dur: float) -> dict[str, Any]:
        """The yaw head-turn figures of scope ``s`` (``dur`` s of data): count, rate per hour,
        median and 95th percentile of peak velocity and amplitude."""
        k = int(self.turns_n[s])
        tp = self.turn_peak[s].quantiles([0.5, 0.95])[0]
        ta = self.turn_amp[s].quantiles([0.5, 0.95])[0]
        return {"turns_n": k, "turns_per_h": k / (dur / 3600.0), "turn_peak_p50_dps": tp[0],
                "turn_peak_p95_dps": tp[1], "turn_amp_p50_deg": ta[0], "turn_amp_p95_deg": ta[1]}


@dataclass
class _ScopeFigures:
    """One scope's merged accumulators as figures: moments, percentiles (signals x
    :data:`PERCENTILES`), envelope percentiles, maximum and sum, the Welch spectra (8, f) and
    their segment count."""

    mom: dict
    pct: np.ndarray
    env_pct: np.ndarray
    env_max: np.ndarray
    env_sum: np.ndarray
    psd: np.ndarray
    nseg: int


def stats(t_ns, signals, scope=None, labels=(), sample_index=None, valid=None, rate_hz=None,
          params: StatsParams = StatsParams()):
    """Head-motion statistics of arrays: the one-shot form of :class:`StatsAccumulator`.

    ``t_ns`` (n,) int64; ``signals`` (n, 8) in the order of :data:`SIGNALS`
    (:func:`head_signals` makes them from fused arrays); ``scope`` (n,) index into
    ``labels`` or -1 (see :func:`scope_of`); ``rate_hz`` None: from the median time step.
    Returns ``(table, spectra)`` as :meth:`StatsAccumulator.result`.
    """
    rate = estimate_rate_hz(t_ns) if rate_hz is None else rate_hz
    acc = StatsAccumulator(rate, labels, params)
    acc.update(t_ns, signals, scope=scope, sample_index=sample_index, valid=valid)
    return acc.result()
