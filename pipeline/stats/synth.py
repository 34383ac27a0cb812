"""Signals of a known spectrum for the tests and the benchmark of the spectral description.

:func:`designed_psd` is two power laws joined at ``fc_hz`` (Carriot et al. 2014's shape), plus
optionally a gait peak (Gaussian bumps at the step frequency and two harmonics) and a white
noise floor; :func:`gaussian_signal` draws a stationary Gaussian process with that one-sided
density (independent complex normal Fourier amplitudes), so a Welch estimate of it scatters as a
real recording's would (unlike deterministic amplitudes with random phases).
"""
from __future__ import annotations

import numpy as np


def designed_psd(f, fc_hz, low_slope, high_slope, level=1.0, floor=0.0, peak_hz=None, peak_level=0.0,
                 peak_width_hz=0.06, harmonics=(1.0, 0.3, 0.1)):
    """The density at ``f``: ``level (f / fc)^slope`` (low below ``fc``, high above), plus
    ``peak_level x h_k`` Gaussian bumps of SD ``peak_width_hz`` at ``k peak_hz`` (k = 1, 2, ...
    for each ``h_k`` of ``harmonics``), plus ``floor``; 0 at f = 0."""
    f = np.asarray(f, float)
    s = np.zeros_like(f)
    pos = f > 0
    s[pos] = level * np.where(f[pos] < fc_hz, (f[pos] / fc_hz) ** low_slope, (f[pos] / fc_hz) ** high_slope)
    if peak_hz:
        for k, h in enumerate(harmonics, start=1):
            s += peak_level * h * np.exp(-0.5 * ((f - k * peak_hz) / peak_width_hz) ** 2)
    s[pos] += floor
    return s


def gaussian_signal(n, fs, psd_fn, rng):
    """(n,) stationary Gaussian signal whose one-sided density is ``psd_fn(f)`` (unit^2/Hz)."""
    f = np.fft.rfftfreq(n, 1 / fs)
    s = psd_fn(f)
    X = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * np.sqrt(s * n * fs / 4)
    X[0] = 0
    return np.fft.irfft(X, n)
