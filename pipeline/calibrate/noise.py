"""Noise characterisation of a still recording (thesis §4.1.4, Table 4.2) and Allan deviation.

For each sensor axis: variance and standard deviation, Pearson kurtosis (3 for a Gaussian,
as Table 4.2 uses it — note that a reading whose noise is smaller than one LSB is mostly one
value with rare steps and has a huge kurtosis, which is what the thesis's gyro figures of
1240 and 5199 show), and the overlapping Allan deviation (IEEE Std 952-1997, annex C):

    theta_k = dt * cumsum(x);  sigma^2(tau = m dt) = sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2
                                                    / (2 tau^2 (N - 2m))

with the usual read-outs: the white-noise coefficient ``N`` (angle random walk for a gyro in
rad/s/sqrt(Hz) = rad/sqrt(s), velocity random walk for an accelerometer in m/s^2/sqrt(Hz)),
read from the slope -1/2 part of the curve as ``median(sigma sqrt(tau))`` — for white noise
of std ``s`` per sample at rate ``fs``, ``N = s / sqrt(fs)``. Datasheets (and headmon.simulate)
quote the one-sided PSD density ``S`` with ``s = S sqrt(fs / 2)``, i.e. ``S = sqrt(2) N``; both
are reported (``white_noise_density`` = N, ``noise_density_one_sided`` = S); the bias
instability ``B = min(sigma) / 0.664`` at the curve's minimum; and the rate random walk
``K = sigma sqrt(3 / tau)`` on the slope +1/2 part when the recording reaches it.

From these, :func:`filter_noise` gives the numbers the fusion filters need: the per-sample
measurement noise (std and variance at the recording's rate, ``N sqrt(fs)``) of every
sensor, and the gyro bias random-walk process noise per second (``K^2``; if the recording is
too short to see ``K``, an upper bound from the bias instability, flagged as such).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from headmon.errors import DegenerateInput
from headmon.stillness import StillParams, still_mask

SENSOR_UNITS = {"accel": "m/s^2", "gyro": "rad/s", "mag": "uT"}


def pearson_kurtosis(x, axis=0):
    """Kurtosis (not excess: 3 for a Gaussian) along ``axis``; NaN for a constant signal."""
    x = np.asarray(x, float)
    d = x - x.mean(axis=axis, keepdims=True)
    d *= d
    m2 = np.mean(d, axis=axis)
    d *= d
    m4 = np.mean(d, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(m2 > 0, m4 / np.where(m2 > 0, m2 * m2, 1), np.nan)


def allan_deviation(x, fs_hz, n_taus=60, min_clusters=9, overlap=8) -> tuple[np.ndarray, np.ndarray]:
    """Overlapping Allan deviation of (N,) or (N, k) ``x`` at log-spaced cluster times.

    Returns ``(taus_s (T,), adev (T, k))``; the largest tau leaves ``min_clusters`` clusters.
    For a cluster of ``m`` samples the sums run over every ``max(1, m // overlap)``-th start
    instead of every start: still ``overlap`` overlapping clusters per cluster length (the
    estimate's variance grows by well under 1 % for overlap 8), but a day-long recording costs a
    few passes over the data instead of one pass per cluster time.
    """
    x = np.asarray(x, float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    dt = 1.0 / fs_hz
    m_max = (n - 1) // min_clusters
    if m_max < 1:
        raise DegenerateInput(f"{n} samples are too few for an Allan deviation")
    ms = np.unique(np.round(np.logspace(0, np.log10(m_max), n_taus)).astype(np.int64))
    out = np.empty((len(ms), x.shape[1]))
    # one channel at a time: two (N+1) buffers, not two per channel (a day is 8.64 M samples)
    theta = np.zeros(n + 1)      # integrated signal (strided slices below are views)
    buf = np.empty(n + 1)        # one work buffer for every cluster time (no allocation per tau)
    for c in range(x.shape[1]):
        col = x[:, c]
        np.cumsum(col - col.mean(), out=theta[1:])
        theta *= dt
        for i, m in enumerate(ms):
            m = int(m)
            step = max(1, m // overlap) if overlap else 1
            L = len(range(0, n + 1 - 2 * m, step))
            end = (L - 1) * step + 1
            d = buf[:L]
            np.multiply(theta[m:m + end:step], -2.0, out=d)
            d += theta[2 * m:2 * m + end:step]
            d += theta[0:end:step]
            tau = m * dt
            out[i, c] = np.sqrt(np.dot(d, d) / (2 * tau * tau * L))
    return ms * dt, out


def allan_readouts(taus, adev):
    """White-noise density N, bias instability B (+ its tau) and rate random walk K of one curve."""
    taus = np.asarray(taus, float)
    s = np.asarray(adev, float).reshape(-1)
    lt, ls = np.log(taus), np.log(np.maximum(s, 1e-300))
    slope = np.gradient(ls, lt)
    i_min = int(np.argmin(s))
    white = (slope < -0.3) & (slope > -0.7) & (np.arange(len(s)) < max(i_min, 1))
    if not np.any(white):
        white = np.zeros(len(s), bool)
        white[: max(1, min(3, len(s)))] = True
    N = float(np.median(s[white] * np.sqrt(taus[white])))
    B = float(s[i_min] / 0.664)
    rrw = (slope > 0.3) & (slope < 0.7) & (np.arange(len(s)) > i_min)
    K = float(np.median(s[rrw] * np.sqrt(3.0 / taus[rrw]))) if np.count_nonzero(rrw) >= 3 else None
    return {"white_noise_density": N, "bias_instability": B, "bias_instability_tau_s": float(taus[i_min]),
            "rate_random_walk": K, "white_points": int(np.count_nonzero(white))}


# A still recording's spread is its sensor noise plus slow bias drift: a few mg and a tenth of
# a deg/s. Motion spreads it by orders of magnitude. Refuse when an axis's standard deviation
# is above both the absolute limit and STILL_NOISE_RATIO x its white noise (estimated from
# successive differences, which motion barely affects), so a quantisation-limited recording
# (almost no white noise) with a tiny spread still passes.
STILL_LIMITS = {"accel": (0.05, "m/s^2", 1.0 / 9.80665 * 1000, "mg"), "gyro": (0.01, "rad/s", 57.29577951308232, "deg/s")}
STILL_NOISE_RATIO = 10.0
# the shared detector (headmon.stillness) with one window over the recording and the white
# noise of successive differences as the floor: still <=> sd <= max(limit, ratio x white), per axis
_STILL = {name: StillParams(window_s=None, noise_factor=STILL_NOISE_RATIO, floor="diff",
                            accel_sd_range=(limit, np.inf) if name == "accel" else None,
                            gyro_sd_range=(limit, np.inf) if name == "gyro" else None, gyro_rate_max=None)
          for name, (limit, *_) in STILL_LIMITS.items()}


def check_still(arrays, fs_hz, where="session"):
    """Raise DegenerateInput if the accel or gyro readings show that the device moved."""
    for name, (limit, _unit, scale, shown) in STILL_LIMITS.items():
        x = arrays.get(name)
        if x is None:
            continue
        x = np.asarray(x, float)
        finite = np.isfinite(x).all(axis=1)
        if not finite.all():   # copy only when there is something to drop
            x = x[finite]
        if len(x) < 3:
            continue
        if still_mask(x if name == "accel" else None, x if name == "gyro" else None, fs_hz,
                      _STILL[name])[0]:   # one window: the whole recording
            continue
        # the figures for the message
        sd = np.array([x[:, k].std() for k in range(x.shape[1])])   # per axis: no (N, 3) temporaries
        white = np.array([np.diff(x[:, k]).std() for k in range(x.shape[1])]) / np.sqrt(2)
        bad = (sd > limit) & (sd > STILL_NOISE_RATIO * white)
        if np.any(bad):
            k = int(np.argmax(np.where(bad, sd / np.maximum(white, 1e-12), -1)))
            raise DegenerateInput(
                f"{where}: the device was not still: the {name} spread on axis {'xyz'[k]} is {sd[k] * scale:.3g} "
                f"{shown} (sensor noise about {white[k] * scale:.2g} {shown}, still limit {limit * scale:.3g} {shown}); "
                "noise characterisation needs a recording of the device lying still (the thesis: 50 000 samples, "
                "500 s at 100 Hz). Record one, or cut the still part out first")


def noise(accel, gyro, mag, fs_hz, *, n_taus=60, min_duration_s=60.0, lsb=None, where="session") -> dict:
    """Noise figures of a still recording: (N, 3) arrays (any may be None), SI units.

    lsb: {"accel": (3,), "gyro": (3,), "mag": (3,)} quantisation steps in SI units (the
    device's sensitivities), optional. Rounding to a step ``D`` adds white noise of variance
    ``D^2/12`` when the noise is at least half a step; then
    ``noise_density_dequantised = sqrt(S^2 - D^2 / (6 fs))`` estimates the part's own
    density. Below half a step the readings are mostly one value and no such correction
    holds: the figure is None there (``quantisation_limited`` true).

    Returns a JSON-able dict: per sensor "variance", "std", "mean", "kurtosis" (per axis),
    "allan": {"tau_s", "adev"} and its read-outs, and "filter" (:func:`filter_noise`).
    """
    sensors: dict[str, dict[str, Any]] = {}      # per sensor: its figures (JSON values)
    absent: list[str] = []
    out: dict[str, Any] = {"sample_rate_hz": float(fs_hz), "sensors": sensors}
    arrays = {"accel": accel, "gyro": gyro, "mag": mag}
    n = max((len(v) for v in arrays.values() if v is not None), default=0)
    # n samples at fs cover n / fs s (n sample periods); compared unrounded, printed unrounded
    if n / fs_hz < min_duration_s:
        raise DegenerateInput(f"{where}: {n} samples at {fs_hz:g} Hz = {n / fs_hz:.2f} s of data; noise "
                              f"characterisation needs at least {min_duration_s:g} s still (the thesis used 500 s: "
                              "50 000 samples at 100 Hz); record longer, or lower --min-duration-s")
    check_still(arrays, fs_hz, where)
    out["duration_s"] = n / fs_hz
    for name, x in arrays.items():
        if x is None:
            continue
        x = np.asarray(x, float)
        finite = np.isfinite(x).all(axis=1)
        if not finite.all():
            x = x[finite]
        if not len(x):
            # the device has no such sensor (an accelerometer-only AX3 or GENEActiv; no magnetometer):
            # named, not characterised; fuse --noise then has no figures of it
            if not absent:
                out["sensors_absent"] = absent
            absent.append(name)
            continue
        taus, adev = allan_deviation(x, fs_hz, n_taus=n_taus)
        ro = [allan_readouts(taus, adev[:, i]) for i in range(x.shape[1])]
        var = np.array([x[:, k].var() for k in range(x.shape[1])])
        unit = SENSOR_UNITS[name]
        fig: dict[str, Any] = {
            "unit": unit, "mean": x.mean(axis=0).tolist(), "variance": var.tolist(), "std": np.sqrt(var).tolist(),
            "kurtosis": [float(pearson_kurtosis(x[:, k])) for k in range(x.shape[1])],
            "distinct_values_first_1M": [int(len(np.unique(x[:1_000_000, i]))) for i in range(x.shape[1])],
            "white_noise_density": [r["white_noise_density"] for r in ro],
            "white_noise_density_unit": f"{unit}/sqrt(Hz)",
            "noise_density_one_sided": [float(np.sqrt(2) * r["white_noise_density"]) for r in ro],
            "bias_instability": [r["bias_instability"] for r in ro],
            "bias_instability_tau_s": [r["bias_instability_tau_s"] for r in ro],
            "rate_random_walk": [r["rate_random_walk"] for r in ro],
            "rate_random_walk_unit": f"{unit}*sqrt(Hz)",
            "allan": {"tau_s": taus.tolist(), "adev": adev.T.tolist()},
        }
        sensors[name] = fig
        if lsb is not None and lsb.get(name) is not None:
            d = np.broadcast_to(np.asarray(lsb[name], float), (x.shape[1],))
            S = np.sqrt(2) * np.array([r["white_noise_density"] for r in ro])
            deq = np.sqrt(np.maximum(S * S - d * d / (6 * fs_hz), 0.0))
            limited = deq * np.sqrt(fs_hz / 2) < 0.5 * d    # the part's own noise std vs the step
            fig["lsb"] = d.tolist()
            fig["quantisation_limited"] = limited.tolist()
            fig["noise_density_dequantised"] = [None if lim else float(v) for lim, v in zip(limited, deq)]
        if name == "gyro":
            fig["angle_random_walk_deg_per_sqrt_h"] = [float(np.degrees(r["white_noise_density"]) * 60) for r in ro]
            fig["bias_instability_deg_per_h"] = [float(np.degrees(r["bias_instability"]) * 3600) for r in ro]
        if name == "accel":
            fig["velocity_random_walk_m_s_per_sqrt_h"] = [r["white_noise_density"] * 60 for r in ro]
    out["filter"] = filter_noise(out, fs_hz)
    return out


def filter_noise(result: dict, fs_hz: float) -> dict:
    """Process and measurement noise for the fusion filters from a :func:`noise` result.

    Keys (per axis lists, SI units):
      ``<sensor>_noise_std``: per-sample white-noise std at ``fs_hz`` (N sqrt(fs)), and
      ``<sensor>_noise_var``: its square — the Kalman measurement noise R of accel and mag, and
      the gyro's process noise on the integrated rate (Q per step = gyro_noise_var * dt^2 in rad^2).
      ``gyro_bias_rw_var_per_s``: (rad/s)^2 per second added to the gyro bias state (Q_bias = this * dt);
      ``gyro_bias_rw_source``: "rate random walk" (seen in the Allan curve) or "bias instability
      bound" (B^2 / tau_B, an upper bound, when the recording is too short to show it).
    """
    f: dict[str, float | str | list] = {"sample_rate_hz": float(fs_hz)}
    for name, s in result["sensors"].items():
        N = np.asarray(s["white_noise_density"], float)
        f[f"{name}_noise_std"] = (N * np.sqrt(fs_hz)).tolist()
        f[f"{name}_noise_var"] = (N * N * fs_hz).tolist()
        f[f"{name}_noise_unit"] = SENSOR_UNITS[name]
    g = result["sensors"].get("gyro")
    if g is not None:
        K = g["rate_random_walk"]
        if all(k is not None for k in K):
            f["gyro_bias_rw_var_per_s"] = [k * k for k in K]
            f["gyro_bias_rw_source"] = "rate random walk"
        else:
            f["gyro_bias_rw_var_per_s"] = [b * b / t for b, t in zip(g["bias_instability"], g["bias_instability_tau_s"])]
            f["gyro_bias_rw_source"] = "bias instability bound"
    return f
