"""Kaiser-window FIR low-pass filter (thesis §2.3.2 eqs. 6-8, §4.5.1).

Design (thesis eqs. 6-8, after Jackson [37]):

- eq. (7): normalised transition band ``df = |f_r - f_c| / (f_s / 2)`` (the thesis prints
  ``f_c - f_r``, which is negative; its magnitude is meant),
- eq. (6): order ``M ~ (A - 7.95) / (14.36 df)``,
- eq. (8): Kaiser shape ``beta = 0.1102 (A - 8.7)``.

With the thesis's figures (A = 50 dB, f_c = 6 Hz, f_r = 11 Hz, f_s = 100 Hz) eq. (8) gives
beta = 4.551 (thesis: 4.55) and eq. (6) as printed gives M = 29.28; the thesis quotes 29.8,
which matches no reading of eq. (6) exactly (it is within 2 %; a slip in the thesis). The
thesis then adjusted the design in Matlab to **M = 28, beta = 4.11** (29 taps) and measured a
140 ms delay: a linear-phase FIR of order M delays by M/2 samples = 14 samples = 140 ms at
100 Hz. Those are our defaults (:data:`THESIS_ORDER`, :data:`THESIS_BETA`).

The taps are the window method with the ideal cut-off at ``f_c`` (Matlab ``fir1``
convention: -6 dB at f_c). With M = 28, beta = 4.11 this meets the thesis's specification:
-6 dB at 6 Hz and at least 50 dB of attenuation at and beyond 11 Hz (tested).

Two modes:

- ``causal``: what the device computes, ``y[n] = sum_k h[k] x[n-k]``, delayed by M/2
  samples. The filter state starts as if the first sample had been held forever (no
  start-up transient from zeros).
- ``zero_phase``: the same taps centred (``y[n] = sum_k h[k] x[n + M/2 - k]``): zero phase
  and the same magnitude response, for offline analysis. (Not ``filtfilt``, which would
  square the magnitude response and change the design.) At the end the last sample is held.

:class:`FirFilter` streams either mode batch by batch with its state carried across calls
(zero-phase mode emits its output M/2 samples late; :meth:`FirFilter.finish` flushes it).
:func:`fir_filter` filters a whole array.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon.errors import ConfigError

THESIS_ATTENUATION_DB = 50.0
THESIS_CUTOFF_HZ = 6.0
THESIS_STOPBAND_HZ = 11.0
THESIS_RATE_HZ = 100.0
THESIS_ORDER = 28
THESIS_BETA = 4.11

MODES = ("causal", "zero_phase")


@dataclass(frozen=True)
class KaiserDesign:
    """The design formulas' figures (thesis eqs. 6-8) for one specification."""

    attenuation_db: float  # A: required stop-band attenuation (dB, positive)
    cutoff_hz: float  # f_c
    stopband_hz: float  # f_r: first stop-band frequency
    rate_hz: float  # f_s
    delta_f: float  # eq. (7): normalised transition band (1 = Nyquist)
    order_estimate: float  # eq. (6): M, not rounded
    beta_estimate: float  # eq. (8)


def kaiser_design(attenuation_db=THESIS_ATTENUATION_DB, cutoff_hz=THESIS_CUTOFF_HZ,
                  stopband_hz=THESIS_STOPBAND_HZ, rate_hz=THESIS_RATE_HZ) -> KaiserDesign:
    """Evaluate thesis eqs. (6)-(8) for a low-pass specification.

    >>> d = kaiser_design()
    >>> round(d.order_estimate, 2), round(d.beta_estimate, 2)
    (29.28, 4.55)
    """
    if not 0 < cutoff_hz < stopband_hz < rate_hz / 2:
        raise ConfigError(f"FIR design needs 0 < cut-off ({cutoff_hz} Hz) < stop band ({stopband_hz} Hz) "
                          f"< Nyquist ({rate_hz / 2} Hz): choose --fir-cutoff-hz/--fir-stopband-hz accordingly")
    if attenuation_db <= 8.7:
        raise ConfigError(f"FIR attenuation {attenuation_db} dB is too small for eq. (8); use more than 8.7 dB")
    delta_f = abs(stopband_hz - cutoff_hz) / (rate_hz / 2)  # eq. (7)
    order = (attenuation_db - 7.95) / (14.36 * delta_f)  # eq. (6)
    beta = 0.1102 * (attenuation_db - 8.7)  # eq. (8)
    return KaiserDesign(attenuation_db, cutoff_hz, stopband_hz, rate_hz, delta_f, order, beta)


def kaiser_taps(order=THESIS_ORDER, beta=THESIS_BETA, cutoff_hz=THESIS_CUTOFF_HZ, rate_hz=THESIS_RATE_HZ):
    """Taps (order + 1,) of the Kaiser-window low-pass (ideal cut-off at ``cutoff_hz``, unit DC gain)."""
    order = int(order)
    if order < 2 or order % 2:
        raise ConfigError(f"FIR order must be an even number >= 2 (got {order}) so the delay is a whole "
                          "number of samples (order/2)")
    if not 0 < cutoff_hz < rate_hz / 2:
        raise ConfigError(f"FIR cut-off {cutoff_hz:g} Hz (--fir-cutoff-hz) must lie between 0 and the Nyquist frequency "
                          f"({rate_hz / 2:g} Hz at {rate_hz:g} Hz sampling)")
    # scipy is imported where it is used: it takes seconds, and the CLI reads FuseParams for its help
    import scipy.signal

    return scipy.signal.firwin(order + 1, cutoff_hz, window=("kaiser", float(beta)), fs=rate_hz)


def delay_s(order, rate_hz):
    """Group delay of the causal filter in seconds: (M/2) / f_s."""
    return (int(order) / 2) / rate_hz


class FirFilter:
    """Streaming FIR over (N, C) batches; state carries across :meth:`update` calls.

    ``mode="causal"`` returns as many rows as it is given. ``mode="zero_phase"`` returns
    rows M/2 samples late (the first call returns M/2 fewer rows); call :meth:`finish` at
    the end of the stream for the last M/2 rows. Concatenated outputs of any split of the
    input equal :func:`fir_filter` on the whole.
    """

    def __init__(self, taps, mode="causal"):
        if mode not in MODES:
            raise ConfigError(f"FIR mode {mode!r} is not one of {', '.join(MODES)}")
        self.taps = np.asarray(taps, dtype=float)
        self.mode = mode
        self.order = len(self.taps) - 1
        self._hist = None  # last `order` input rows (N, C)
        self._emitted_head = False

    @property
    def latency(self):
        """Rows the output lags the input: 0 (causal) or M/2 (zero_phase)."""
        return 0 if self.mode == "causal" else self.order // 2

    def reset(self):
        self._hist = None
        self._emitted_head = False

    def _convolve(self, ext):
        # ext: (order + n, C) -> (n, C) valid convolution with the taps
        # scipy.ndimage.correlate1d works along axis 0 in C without per-column copies (about
        # twice as fast as np.convolve per column); the flipped taps make it a convolution.
        import scipy.ndimage  # see kaiser_taps

        h = self.order // 2
        y = scipy.ndimage.correlate1d(ext, self.taps[::-1], axis=0, mode="constant", origin=0)
        return y[h:ext.shape[0] - h] if ext.shape[0] - 2 * h > 0 else np.empty((0, ext.shape[1]))

    def update(self, x):
        x = np.asarray(x, dtype=float)
        squeeze = x.ndim == 1
        x2 = x[:, None] if squeeze else x
        if x2.shape[0] == 0:
            return x.copy()
        if self._hist is None:
            if self.mode == "causal":
                self._hist = np.repeat(x2[:1], self.order, axis=0)
            else:  # centred: hold the first sample for the M/2 samples before it
                self._hist = np.repeat(x2[:1], self.order // 2, axis=0)
        ext = np.concatenate([self._hist, x2], axis=0)
        if ext.shape[0] <= self.order:
            self._hist = ext
            y = np.empty((0, x2.shape[1]))
        else:
            y = self._convolve(ext)
            self._hist = ext[-self.order:]
        return y[:, 0] if squeeze else y

    def finish(self):
        """Flush the last M/2 rows in zero-phase mode (holding the last sample); causal: nothing."""
        if self.mode == "causal" or self._hist is None:
            return None
        pad = np.repeat(self._hist[-1:], self.order // 2, axis=0)
        ext = np.concatenate([self._hist, pad], axis=0)
        y = self._convolve(ext) if ext.shape[0] > self.order else np.empty((0, ext.shape[1]))
        self._hist = None
        return y


def fir_filter(x, taps, mode="causal"):
    """Filter ``x`` (N,) or (N, C) along axis 0 with ``taps``; see :class:`FirFilter` for the modes."""
    x = np.asarray(x, dtype=float)
    f = FirFilter(taps, mode)
    y = f.update(x)
    tail = f.finish()
    if tail is not None and len(tail):
        y = np.concatenate([y, tail[:, 0] if x.ndim == 1 else tail], axis=0)
    return y
