"""Plausibility of a foreign recording's units: does the data look like what its header claims?

A CSV header (or an SD log header's sensitivities) can state the wrong unit, and a wrong unit
goes through every later stage silently: accelerometer data in g read as m/s^2 makes gravity
1 m/s^2, a gyroscope in deg/s read as rad/s turns 57x too fast, seconds read as ms give a
100 kHz sample rate. These checks run on the first samples of a recording (the first
``CHECK_SAMPLES``, so memory and time do not depend on its length) and compare each sensor
with what physics allows:

- accelerometer: the magnitude while still is 1 g (the specific force of gravity); data with
  no still period (the spread of |a| in its stillest windows above 5 %) gives no conclusion;
- gyroscope: while the head tilts, the direction of gravity in the sensor frame turns as the
  gyroscope says, ``d(a_hat)/dt = a_hat x omega`` (a_hat: unit specific force; from
  ``d(R^T g)/dt = -omega x (R^T g)``, R sensor-to-world). The least-squares scale ``s`` in
  ``d(a_hat)/dt = s (a_hat x omega)`` is 1 for the right unit, 1/57.3 for deg/s read as rad/s
  and -1 for a mirrored (left-handed) axis set. On real head and hand motion (the x-io and
  eargait recordings) the right unit gives 0.4-0.5, not 1: linear acceleration and the
  low-pass make the tilt look slower. The check only has to tell 1 from 57, so it accepts
  0.2-3 and names a unit only when one is 57x (or 1000x) off. Rotation about the vertical
  turns no tilt and does not enter; linear acceleration is reduced by low-passing at 2 Hz; the
  median rate (an uncalibrated gyroscope's bias) is taken off first; where the tilt hardly
  follows the gyroscope (correlation below 0.2: running, vehicles) no scale is concluded, and
  only angular speeds beyond any head's (99th percentile above 2000 deg/s) are refused;
- magnetometer: the magnitude of the Earth's field is 20-70 uT everywhere on the surface
  (checked when the magnitude is steady: interquartile range within 30 % of the median);
- time: the sample rate the time column implies is between 1 Hz and 10 kHz.

Each check gives a ``Finding`` (``refuse`` or ``warn``) whose message names the column, the
unit it claims, what the data looks like and the unit it probably is. This is a heuristic,
documented as such; ``--trust-units`` turns refusals into warnings.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 9.80665
MIN_SECONDS = 2.0           # less data than this gives no conclusion
CHECK_SAMPLES = 60_000      # 10 min at 100 Hz: enough still and moving periods, bounded cost
RATE_RANGE_HZ = (1.0, 10_000.0)
MAG_RANGE_UT = (20.0, 70.0)         # the Earth's field, anywhere on the surface
MAG_WARN_UT = (10.0, 200.0)         # indoors, near steel, or an uncalibrated hard iron
ACCEL_OK = (0.85, 1.15)             # |a| at rest / g
ACCEL_WARN = (0.6, 1.5)
GYRO_OK = (0.2, 3.0)                # tilt-change / gyro scale (module docstring)
TILT_MIN_RAD = 0.5                  # total tilt change needed before the gyro check says anything
GYRO_MIN_CORR = 0.2                 # tilt change vs a_hat x omega: below this no conclusion (real: 0.3-0.9)
GYRO_MAX_RAD_S = math.radians(2000)  # 99th percentile of |omega| beyond any head (envelopes ~450 deg/s) and most gyros' range

# candidate units (SI factor) to name the likely one
ACCEL_UNITS = {"m/s^2": 1.0, "g": G, "mg": G / 1000}
GYRO_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180, "mdps": math.pi / 180e3}
MAG_UNITS = {"uT": 1.0, "nT": 1e-3, "mT": 1e3, "T": 1e6, "gauss": 100.0, "mgauss": 0.1}
TIME_UNITS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}


@dataclass
class Finding:
    level: str        # "refuse" or "warn"
    sensor: str       # accel, gyro, mag, time
    message: str


def _likely(value_si: float, target_si: float, claimed_factor: float, units: dict) -> str | None:
    """The unit whose factor brings a value read with ``claimed_factor`` closest to the target."""
    raw = value_si / claimed_factor
    if not (raw > 0 and math.isfinite(raw)):
        return None
    best = min(units, key=lambda u: abs(math.log(raw * units[u] / target_si)))
    return best if abs(math.log(raw * units[best] / target_si)) < math.log(1.6) else None


def _still(accel: np.ndarray, fs: float) -> np.ndarray:
    """Mask of samples in the stillest quarter of 0.5 s windows (by the spread of |a|)."""
    n = len(accel)
    w = max(5, int(round(0.5 * fs)))
    mag = np.linalg.norm(accel, axis=1)
    k = n // w
    if k < 1:
        return np.isfinite(mag)
    sd = mag[: k * w].reshape(k, w).std(axis=1)
    good = np.isfinite(sd)
    if not good.any():
        return np.zeros(n, bool)
    lim = np.percentile(sd[good], 25)
    still_w = good & (sd <= lim)
    return np.r_[np.repeat(still_w, w), np.zeros(n - k * w, bool)]


def _rest_magnitude(accel, fs) -> float | None:
    """Median |a| over the stillest windows, or None when nothing in the data is still (the
    spread of |a| there above 5 % of it: not a body at rest, e.g. random test counts)."""
    a = np.asarray(accel, float)
    ok = np.all(np.isfinite(a), axis=1)
    if ok.sum() < 10:
        return None
    a = a[ok]
    still = _still(a, fs)
    mag = np.linalg.norm(a[still], axis=1)
    if len(mag) < 5:
        return None
    m = float(np.median(mag))
    if not m > 0 or float(np.std(mag)) > 0.05 * m:
        return None
    return m


def check_accel(accel, fs, column: str, unit: str, factor: float, fix=None) -> Finding | None:
    m = _rest_magnitude(accel, fs)
    if m is None:
        return None
    r = m / G
    if ACCEL_OK[0] <= r <= ACCEL_OK[1]:
        return None
    likely = _likely(m, G, factor, ACCEL_UNITS)
    in_g = f" ({r:.3g} g, " if unit != "g" else " ("
    looks = f"its magnitude while still is {m / factor:.4g} {unit}{in_g}where gravity alone gives 1 g)"
    if ACCEL_WARN[0] <= r <= ACCEL_WARN[1]:
        return Finding("warn", "accel", f"accelerometer {_col(column)} ({unit}): {looks}; an uncalibrated or "
                       "mis-scaled sensor? (calibrate it: headmon calibrate fit --method six-pose)")
    hint = f"it looks like {likely}" if likely and likely != unit else "no known unit fits"
    return Finding("refuse", "accel", f"accelerometer {_col(column)} claims {unit}, but {looks}: {hint}; "
                   f"give the right unit ({_how(fix, likely)}) or --trust-units to keep {unit}")


def gyro_tilt_scale(accel, gyro, fs) -> tuple[float | None, float]:
    """Least-squares ``s`` in ``d(a_hat)/dt = s (a_hat x omega)`` (module docstring), and the
    total tilt change (rad) it rests on; None when the head hardly tilted."""
    from scipy import signal
    a = np.asarray(accel, float)
    g = np.asarray(gyro, float)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(g), axis=1)
    if ok.sum() < max(50, 2 * fs) or fs <= 4.5:
        return None, 0.0
    a, g = a[ok], g[ok]
    sos = signal.butter(2, min(2.0, 0.4 * fs), btype="low", fs=fs, output="sos")
    a = signal.sosfiltfilt(sos, a, axis=0)
    g = signal.sosfiltfilt(sos, g, axis=0)
    n = np.linalg.norm(a, axis=1, keepdims=True)
    ah = a / np.where(n > 0, n, 1)
    da = np.gradient(ah, axis=0) * fs
    # an uncalibrated gyroscope's bias (MEMS: several deg/s; the simulator draws up to 10) turns
    # no tilt but enters a_hat x omega all the time, pulling the scale towards 0 on a mostly
    # still recording: the median rate (head motion averages out over minutes) is taken off
    pred = np.cross(ah, g - np.median(g, axis=0))
    den = float(np.sum(pred * pred))
    tilt = float(np.sum(np.linalg.norm(da, axis=1)) / fs)
    if den <= 0 or tilt < TILT_MIN_RAD:
        return None, tilt
    # where the tilt hardly follows the gyroscope at all (linear acceleration dominates the
    # low-passed accelerometer: running, vehicles), the scale says nothing about the unit
    corr = float(np.sum(da * pred) / math.sqrt(den * float(np.sum(da * da)) or 1.0))
    if abs(corr) < GYRO_MIN_CORR:
        return None, tilt
    return float(np.sum(da * pred) / den), tilt


def gyro_rate_p99(gyro) -> float | None:
    """99th percentile of the angular speed (claimed unit times its factor: rad/s), bias off."""
    g = np.asarray(gyro, float)
    g = g[np.all(np.isfinite(g), axis=1)]
    if len(g) < 50:
        return None
    return float(np.percentile(np.linalg.norm(g - np.median(g, axis=0), axis=1), 99))


def check_gyro(accel, gyro, fs, column: str, unit: str, factor: float, fix=None) -> Finding | None:
    s, tilt = gyro_tilt_scale(accel, gyro, fs)
    if s is None:
        p99 = gyro_rate_p99(gyro)
        if p99 is not None and p99 > GYRO_MAX_RAD_S and unit != "deg/s":
            return Finding("refuse", "gyro", f"gyroscope {_col(column)} claims {unit}, but 1 % of its samples turn "
                           f"faster than {math.degrees(p99):.0f} deg/s (a head reaches about 450): it looks like "
                           f"deg/s; give the right unit ({_how(fix, 'deg/s')}) or --trust-units to keep {unit}")
        return None
    if GYRO_OK[0] <= s <= GYRO_OK[1]:
        return None
    if -GYRO_OK[1] <= s <= -GYRO_OK[0]:
        return Finding("warn", "gyro", f"gyroscope {_col(column)}: the accelerometer's tilt turns against the "
                       "gyroscope's rotation (a mirrored axis set: one axis of one sensor has the wrong sign?); "
                       "flip it with a leading '-' in --columns, e.g. gyro=gx;gy;-gz")
    looks = (f"the accelerometer's tilt changes at {abs(s):.3g} x the rate the gyroscope gives "
             f"(over {math.degrees(tilt):.0f} deg of tilt; the right unit gives 0.4-1)")
    likely = None
    if s > 0:
        # the claimed rates times s match the tilt: the true unit's factor is about s * factor
        # (times 1/0.45, the ratio real motion gives with the right unit)
        want = s * factor / 0.45
        best = min(GYRO_UNITS, key=lambda u: abs(math.log(GYRO_UNITS[u] / want)))
        likely = best if abs(math.log(GYRO_UNITS[best] / want)) < math.log(4.0) else None
    if likely is None or likely == unit:
        return Finding("warn", "gyro", f"gyroscope {_col(column)} ({unit}): {looks}; check its unit and axes")
    return Finding("refuse", "gyro", f"gyroscope {_col(column)} claims {unit}, but {looks}: it looks like {likely}; "
                   f"give the right unit ({_how(fix, likely)}) or --trust-units to keep {unit}")


def check_mag(mag, column: str, unit: str, factor: float, fix=None) -> Finding | None:
    m = np.asarray(mag, float)
    ok = np.all(np.isfinite(m), axis=1)
    if ok.sum() < 10:
        return None
    norm = np.linalg.norm(m[ok], axis=1)
    med = float(np.median(norm))
    if not med > 0 or float(np.percentile(norm, 75) - np.percentile(norm, 25)) > 0.3 * med:
        return None   # the magnitude is not steady: not a field seen by a turning sensor (no conclusion)
    if MAG_RANGE_UT[0] <= med <= MAG_RANGE_UT[1]:
        return None
    si = f" ({med:.4g} uT)" if unit != "uT" else ""
    looks = f"its magnitude is {med / factor:.4g} {unit}{si}, where the Earth's field is 20-70 uT"
    if MAG_WARN_UT[0] <= med <= MAG_WARN_UT[1]:
        return Finding("warn", "mag", f"magnetometer {_col(column)} ({unit}): {looks}; a disturbed place or an "
                       "uncalibrated sensor (headmon calibrate fit --method mag)")
    likely = _likely(med, 45.0, factor, MAG_UNITS)
    hint = f"it looks like {likely}" if likely and likely != unit else "no known unit fits"
    return Finding("refuse", "mag", f"magnetometer {_col(column)} claims {unit}, but {looks}: {hint}; "
                   f"give the right unit ({_how(fix, likely)}) or --trust-units to keep {unit}")


def check_time(t_rel_claimed_ns, column: str, unit: str, factor: float | None, fix=None) -> Finding | None:
    """The rate a time column implies (its values read in the claimed unit), and whether it
    increases. ``t_rel_claimed_ns``: the column's values times the claimed factor (ns)."""
    t = np.asarray(t_rel_claimed_ns, float)
    t = t[np.isfinite(t)]
    if len(t) < 3 or factor is None:
        return None
    d = np.diff(t)
    back = int((d < 0).sum())
    if back > max(2, 0.01 * len(d)):
        return Finding("refuse", "time", f"time column '{column}' goes backwards in {back} of the first {len(d)} rows: "
                       "it is not one recording's clock (several sensors or recordings in one file? pick one with "
                       "--where COLUMN=VALUE)")
    step = float(np.median(d[d > 0])) if (d > 0).any() else 0.0
    if step <= 0:
        return None
    rate = 1e9 / step
    if RATE_RANGE_HZ[0] <= rate <= RATE_RANGE_HZ[1]:
        return None
    raw_step = step / factor
    likely = None
    for u, f in sorted(TIME_UNITS.items(), key=lambda kv: abs(math.log(1e9 / (raw_step * kv[1]) / 100.0))):
        if RATE_RANGE_HZ[0] <= 1e9 / (raw_step * f) <= RATE_RANGE_HZ[1]:
            likely = u
            break
    hint = (f"as {likely} that is {1e9 / (raw_step * TIME_UNITS[likely]):.4g} Hz: it looks like {likely}"
            if likely and likely != unit else "no time unit gives a rate in 1 Hz-10 kHz")
    return Finding("refuse", "time", f"time column '{column}' claims {unit}, but its values step by {raw_step:.4g} "
                   f"per row, a sample rate of {rate:.4g} Hz (outside 1 Hz-10 kHz); {hint}; give the right unit "
                   f"({_how(fix, likely)}) or --trust-units to keep {unit}")


def _col(column: str) -> str:
    """``column 'X'`` or, for a sensor's three columns, ``columns 'X', 'Y', 'Z'``."""
    parts = column.split(" / ")
    return f"column '{column}'" if len(parts) == 1 else "columns " + ", ".join(f"'{p}'" for p in parts)


def _how(fix, unit: str | None) -> str:
    """How to give the right unit: ``fix(unit)`` from the caller (it knows the columns)."""
    if not unit:
        return "--columns FIELD=COLUMN@UNIT"
    return fix(unit) if fix else f"the unit {unit}"


def check_sensors(accel, gyro, mag, fs, claims: dict) -> list[Finding]:
    """Every sensor check that applies. ``claims``: ``{"accel": (column, unit, factor, fix), ...}``
    for the sensors present (SI arrays in: m/s^2, rad/s, uT)."""
    out = []
    if fs is None or not (fs > 0 and math.isfinite(fs)) or len(accel) < MIN_SECONDS * fs:
        return out   # a few samples (a test vector, a cut file) are not enough to judge
    if "accel" in claims:
        f = check_accel(accel, fs, *claims["accel"])
        if f:
            out.append(f)
    # the gyroscope is checked against gravity's direction: only when the accelerometer has rest
    # periods and the right scale
    if "accel" in claims and "gyro" in claims and not out and _rest_magnitude(accel, fs) is not None:
        f = check_gyro(accel, gyro, fs, *claims["gyro"])
        if f:
            out.append(f)
    if "mag" in claims:
        f = check_mag(mag, *claims["mag"])
        if f:
            out.append(f)
    return out
