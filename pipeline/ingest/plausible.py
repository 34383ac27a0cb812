"""Plausibility of a foreign recording's units: does the data look like what its header claims?

A CSV header (or an SD log header's sensitivities) can state the wrong unit, and a wrong unit
goes through every later stage silently: accelerometer data in g read as m/s^2 makes gravity
1 m/s^2, a gyroscope in deg/s read as rad/s turns 57x too fast, seconds read as ms give a
100 kHz sample rate. These checks run on the first samples of a recording (the first
``CHECK_SAMPLES``, so memory and time do not depend on its length) and compare each sensor
with what physics allows:

- constant channels: a column that does not change over the checked span (at least 10 s) is
  no sensor (every one has noise): an accelerometer or gyroscope column is refused naming it,
  a magnetometer is left out (written as missing: the recording is 6-axis); a device's own log
  is only warned about;
- gravity removed: over windows of several seconds the specific force of a body carried around
  on the Earth averages to about 1 g (|mean a| about mean |a|), whatever the motion; linear
  acceleration (a phone's "Linear Accelerometer") averages to about 0. Refused whatever
  ``--trust-units`` says: orientation needs gravity;
- accelerometer unit: the magnitude while still is 1 g (the specific force of gravity); with no
  still period (the spread of |a| in its stillest windows above 5 %), the mean magnitude over
  several-second windows, refused only when far from 1 g (outside ``ACCEL_WARN``: g read as
  m/s^2 gives 0.1 g);
- gyroscope unit and axis signs, by consistency with the accelerometer: a 6-axis filter (VQF,
  its bias estimation off) runs over the first ``FILTER_S`` under the labelled unit and signs
  and under the alternatives (the other units; each axis, pair and all three negated), and the
  mean angle between the vertical and the 1 s mean of ``R(q) a`` (blocks whose mean |a| is
  within 5 % of g) says how well each tracks gravity. The label is refused when an alternative
  tracks clearly better (2x and 3 deg), naming the smallest change that does; when the data
  cannot tell (no tilting motion, or a rotation about the vertical only) every hypothesis tracks
  alike and nothing is said. A slower unit (rates 57x smaller: the gyroscope nearly ignored,
  which follows the specific force itself, a skater's centripetal lean included) is named only
  when the labelled rates are beyond a head's (p99 above 300 deg/s) or the accelerometer's tilt
  turns far slower than they say (:func:`gyro_tilt_scale` below 0.05; the right unit gives
  0.4-1, deg/s read as rad/s 1/57 of that). Measured (label / best alternative, deg): x-io 0.4 / 1.5; BROAD trials 02, 15, 21,
  25, 32 the label best (0.2-2.6); the simulator's skating session 9.0 / 8.4 (a sign flip; not
  refused); eargait's ear frame as written 11.5 / 3.5 (left) and 13.1 / 4.0 (right, its yaw
  rate negated), the README's per-ear columns the best. Shorter than 10 s: only
  angular speeds beyond any head's (99th percentile above 2000 deg/s) are refused. (The tilt
  ratio no longer decides the axis signs: during motion it called correct Xsens and x-IMU data
  mirrored);
- magnetometer: the magnitude of the Earth's field is 20-70 uT everywhere on the surface
  (checked when the magnitude is steady: interquartile range within 30 % of the median);
- time: the sample rate the time column implies is between 1 Hz and 10 kHz.

Each check gives a ``Finding`` (``refuse``, ``hard``: refused whatever, ``dead``: a constant
channel, ``drop``: a dead magnetometer left out, or ``warn``) whose message names the column, the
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
TILT_MIN_RAD = 0.5                  # total tilt change needed before gyro_tilt_scale says anything
GYRO_MIN_CORR = 0.2                 # tilt change vs a_hat x omega: below this no conclusion (real: 0.3-0.9)
TILT_SCALE_TOO_FAST = 0.05          # the tilt turns this much slower than the gyroscope says: 57x too fast
GYRO_SLOWER_MIN_RAD_S = math.radians(300)   # labelled rates this fast (p99) may be named a slower unit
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


def check_gyro(accel, gyro, fs, column: str, unit: str, factor: float, fix=None, fix_signs=None) -> Finding | None:
    """The gyroscope's unit and axis signs: :func:`check_gyro_consistency` (a 6-axis filter
    under the label and the alternatives); where it cannot run (under 10 s), only angular
    speeds beyond any head's (99th percentile above 2000 deg/s) are refused."""
    f = check_gyro_consistency(accel, gyro, fs, column, unit, factor, fix, fix_signs)
    if f is not None:
        return f
    p99 = gyro_rate_p99(gyro)
    if p99 is not None and p99 > GYRO_MAX_RAD_S and unit != "deg/s":
        return Finding("refuse", "gyro", f"gyroscope {_col(column)} claims {unit}, but 1 % of its samples turn "
                       f"faster than {math.degrees(p99):.0f} deg/s (a head reaches about 450): it looks like "
                       f"deg/s; give the right unit ({_how(fix, 'deg/s')}) or --trust-units to keep {unit}")
    return None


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
    """Every sensor check that applies. ``claims``: ``{"accel": (column, unit, factor, fix[,
    fix_signs]), ...}`` for the sensors present (SI arrays in: m/s^2, rad/s, uT).

    Levels: ``refuse`` (``--trust-units`` keeps the claim, with a warning), ``hard`` (refused
    whatever: gravity removed), ``drop`` (a dead magnetometer: written as missing, the recording
    is 6-axis), ``warn``."""
    out: list[Finding] = []
    if fs is None or not (fs > 0 and math.isfinite(fs)) or len(accel) < MIN_SECONDS * fs:
        return out   # a few samples (a test vector, a cut file) are not enough to judge
    dead = set()
    for q, x, what in (("accel", accel, "accelerometer"), ("gyro", gyro, "gyroscope"), ("mag", mag, "magnetometer")):
        if q not in claims:
            continue
        column, unit = claims[q][0], claims[q][1]
        cols = column.split(" / ") if len(column.split(" / ")) == 3 else [f"{column} {a}" for a in "xyz"]
        const = constant_channels(x, fs, cols)
        if not const:
            continue
        dead.add(q)
        n = int(np.all(np.isfinite(np.asarray(x, float)), axis=1).sum())
        vals = ", ".join(f"'{c}' = {v / claims[q][2]:.6g}" for c, v in const)
        looks = (f"{what} {'column' if len(const) == 1 else 'columns'} {vals} {unit} in every one of the first "
                 f"{n} rows ({n / fs:.0f} s): no sensor reads the same value to the last digit that long")
        if q == "mag":
            out.append(Finding("drop", "mag", f"{looks}; the magnetometer is left out (written as missing), so the "
                               "recording is 6-axis"))
        else:
            out.append(Finding("dead", q, f"{looks}: a dead or unused channel; map the right column with --columns "
                               f"or --trust-units to keep it"))
    if "accel" in claims and "accel" not in dead:
        column, unit, factor, fix = claims["accel"][:4]
        f = check_gravity_removed(accel, fs, column, unit)
        if f is None:
            if _rest_magnitude(accel, fs) is not None:
                f = check_accel(accel, fs, column, unit, factor, fix)
            elif _gravity_share(accel, fs) >= GRAVITY_SHARE_MIN:   # a body on the Earth, not random counts
                f = check_accel_moving(accel, fs, column, unit, factor, fix)
        if f:
            out.append(f)
    # the gyroscope is checked against gravity's direction: only with an accelerometer that is right
    if "accel" in claims and "gyro" in claims and not out and "accel" not in dead and "gyro" not in dead \
            and looks_like_gravity(accel, fs):
        f = check_gyro(accel, gyro, fs, *claims["gyro"])
        if f:
            out.append(f)
    if "mag" in claims and "mag" not in dead:
        f = check_mag(mag, *claims["mag"][:4])
        if f:
            out.append(f)
    return out


# --- checks that work during motion (issue 25) ------------------------------------------------

WINDOW_S = 4.0               # windows of the mean specific force
GRAVITY_SHARE_MIN = 0.3      # |mean a| / mean |a| over a window: ~1 with gravity in it, ~0 without
MOVING_MAX_G = 3.0           # |mean a| above this with nothing still: a wrong unit (m/s^2 read as g: 9.8)
LINEAR_MAX_G = 3.0           # a body's linear acceleration averages below this magnitude (SI, in g)
CONSTANT_MIN_S = 10.0        # a channel constant over this long (and the whole checked span) is dead
FILTER_S = 180.0             # the gyroscope consistency test runs over the first three minutes
FILTER_LEAD_S = 15.0         # still samples (the first specific force, no rotation) that align the filter first
FILTER_TAU_ACC_S = 3.0       # VQF's default: the gyroscope carries the tilt between corrections
FILTER_BLOCK_S = 1.0         # blocks of R(q) a whose mean is compared with the vertical
FILTER_CLEAR_RATIO = 2.0     # an alternative must track gravity this many times better ...
FILTER_CLEAR_DEG = 3.0       # ... and by this many degrees, before the label is refused
NEAR_G = 0.05               # blocks scored: mean |a| within this share of g
BIAS_MAX_RAD_S = math.radians(15)   # a median rate below this is taken for a bias


def accel_windows(accel, fs, window_s: float = WINDOW_S):
    """Per window of ``window_s``: (mean |a|, |mean a|), finite rows only; None if too short."""
    a = np.asarray(accel, float)
    a = a[np.all(np.isfinite(a), axis=1)]
    w = max(5, int(round(min(window_s, len(a) / (3 * fs)) * fs))) if fs and fs > 0 else 0
    if w == 0 or len(a) < 3 * w:
        return None
    k = len(a) // w
    blocks = a[: k * w].reshape(k, w, 3)
    return np.linalg.norm(blocks, axis=2).mean(axis=1), np.linalg.norm(blocks.mean(axis=1), axis=1)


def _gravity_share(accel, fs) -> float:
    """Median over several-second windows of |mean a| / mean |a| (0 when too short)."""
    win = accel_windows(accel, fs)
    if win is None:
        return 0.0
    mean_mag, mag_mean = win
    ok = mean_mag > 0
    return float(np.median(mag_mean[ok] / mean_mag[ok])) if ok.sum() >= 3 else 0.0


def looks_like_gravity(accel, fs) -> bool:
    """The accelerometer reads a body on the Earth (SI as claimed): over several-second windows
    its mean vector is most of its mean magnitude and that magnitude is about 1 g (ACCEL_WARN).
    The gyroscope is checked against it only then (random counts of a test log are not)."""
    win = accel_windows(accel, fs)
    if win is None:
        return False
    mean_mag, mag_mean = win
    ok = mean_mag > 0
    if ok.sum() < 3:
        return False
    share = float(np.median(mag_mean[ok] / mean_mag[ok]))
    m = float(np.median(0.5 * (mean_mag[ok] + mag_mean[ok]))) / G
    return share >= GRAVITY_SHARE_MIN and ACCEL_WARN[0] <= m <= ACCEL_WARN[1]


def check_gravity_removed(accel, fs, column: str, unit: str) -> Finding | None:
    """Linear acceleration (gravity taken off by the phone or the device's own filter): over
    windows of several seconds the specific force of a body carried around the Earth averages
    to about 1 g pointing up, whatever the motion; without gravity its mean vector is about 0
    while its magnitude is not. Refused (level ``hard``: --trust-units cannot keep it),
    orientation needs gravity."""
    win = accel_windows(accel, fs)
    if win is None:
        return None
    mean_mag, mag_mean = win
    ok = mean_mag > 0
    if ok.sum() < 3:
        return None
    share = float(np.median(mag_mean[ok] / mean_mag[ok]))
    med = float(np.median(mean_mag[ok]))
    if share >= GRAVITY_SHARE_MIN or med > LINEAR_MAX_G * G:
        return None   # gravity in it, or no body's motion (random counts of a test log: no conclusion)
    return Finding("hard", "accel", f"accelerometer {_col(column)} holds linear acceleration (gravity removed): over "
                   f"{WINDOW_S:g} s windows its mean vector is {share:.2f} of its mean magnitude "
                   f"({med:.3g} {unit} in SI), where gravity makes it about 1; orientation needs the raw "
                   f"accelerometer: export 'Accelerometer' (with g), not 'Linear Accelerometer'")


def check_accel_moving(accel, fs, column: str, unit: str, factor: float, fix=None) -> Finding | None:
    """The accelerometer's unit when nothing is still: the mean specific force over windows of
    several seconds is about 1 g whatever the motion (between |mean a| and mean |a|); only a
    unit off by far is refused: mean |a| below 0.6 g (g read as m/s^2 gives 0.1 g) or |mean a|
    above 3 g (m/s^2 read as g gives 9.8 g; a foot's swing and strikes reach 1.6 g)."""
    win = accel_windows(accel, fs)
    if win is None:
        return None
    mean_mag, mag_mean = win
    # gravity lies between |mean a| (less under rotation) and mean |a| (more with linear
    # acceleration: a foot's strikes give 2 g): refused only when both are off to one side
    hi, lo = float(np.median(mean_mag)), float(np.median(mag_mean))
    if not hi > 0:
        return None
    m = hi if hi / G < ACCEL_WARN[0] else lo
    r = m / G
    if ACCEL_WARN[0] <= r <= MOVING_MAX_G or (r > MOVING_MAX_G and hi / G < ACCEL_WARN[0]):
        return None
    likely = _likely(m, G, factor, ACCEL_UNITS)
    hint = f"it looks like {likely}" if likely and likely != unit else "no known unit fits"
    in_g = f" ({r:.3g} g)" if unit != "g" else ""
    return Finding("refuse", "accel", f"accelerometer {_col(column)} claims {unit}, but over {WINDOW_S:g} s windows "
                   f"(no still span) its specific force averages {m / factor:.4g} {unit}{in_g}, where gravity alone "
                   f"gives 1 g: {hint}; give the right unit ({_how(fix, likely)}) or --trust-units to keep {unit}")


def constant_channels(x, fs, names: list[str]) -> list[tuple[str, float]]:
    """Columns of ``x`` (N, 3) that do not change over the checked span (at least
    ``CONSTANT_MIN_S``): ``[(name, value), ...]``; a sensor channel always has noise."""
    x = np.asarray(x, float)
    ok = np.all(np.isfinite(x), axis=1)
    if not fs or ok.sum() < CONSTANT_MIN_S * fs:
        return []
    x = x[ok]
    return [(n, float(x[0, k])) for k, n in enumerate(names) if np.ptp(x[:, k]) == 0]


def _gravity_tracking_deg(accel, gyro, fs) -> float:
    """Mean angle (deg) between the vertical and the mean of R(q) a over 1 s blocks, q from a
    6-axis VQF over the data (aligned first on ``FILTER_LEAD_S`` still copies of the first
    specific force; the filter's own bias estimation off: the hypotheses differ in the
    rates only)."""
    from vqf import VQF

    from headmon import quat as Q
    lead = int(FILTER_LEAD_S * fs)
    acc = np.ascontiguousarray(np.r_[np.repeat(accel[:1], lead, axis=0), accel])
    gyr = np.ascontiguousarray(np.r_[np.zeros((lead, 3)), gyro])
    v = VQF(1.0 / fs, tauAcc=FILTER_TAU_ACC_S, motionBiasEstEnabled=False, restBiasEstEnabled=False)
    q = v.updateBatch(gyr, acc)["quat6D"][lead:]
    aw = Q.rotate(q, accel)
    b = max(3, int(round(FILTER_BLOCK_S * fs)))
    k = len(aw) // b
    m = aw[: k * b].reshape(k, b, 3).mean(axis=1)
    ang = np.degrees(np.arctan2(np.hypot(m[:, 0], m[:, 1]), m[:, 2]))
    # blocks whose mean |a| is near g: sustained linear acceleration (a skater's turn) tilts the
    # specific force away from the vertical under the right rates too, and rewards a filter that
    # ignores the gyroscope
    near_g = np.abs(np.linalg.norm(accel[: k * b], axis=1).reshape(k, b).mean(axis=1) / G - 1) < NEAR_G
    return float(np.mean(ang[near_g] if near_g.sum() >= 10 else ang))


def gyro_hypotheses(accel, gyro, fs, unit: str, factor: float) -> dict | None:
    """How well a 6-axis filter tracks gravity (:func:`_gravity_tracking_deg`) with the
    gyroscope as labelled and under the alternatives: each other unit of ``GYRO_UNITS``, each
    axis (and pair, and all three) negated. ``{(unit, signs): deg}`` with signs a (3,) tuple
    of +-1; None when the data are too short (under 10 s) for the test. A median rate below
    ``BIAS_MAX_RAD_S`` is taken off first (an uncalibrated gyroscope's bias)."""
    a = np.asarray(accel, float)
    g = np.asarray(gyro, float)
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(g), axis=1)
    if not fs or ok.sum() < 10 * fs:
        return None
    n = int(FILTER_S * fs)
    a, g = a[ok][:n], g[ok][:n]
    med = np.median(g, axis=0)

    def unbiased(x, scale):
        # a median rate of a few deg/s is an uncalibrated gyroscope's bias (MEMS: several deg/s;
        # the simulator draws up to 10), which tilts every hypothesis alike; a larger one is
        # rotation (a turntable, BROAD's fast trials: 147 deg/s about one axis) and stays
        m = med * scale
        return (x - med) * scale if np.all(np.abs(m) < BIAS_MAX_RAD_S) else x * scale

    out = {}
    for signs in [(1, 1, 1), (-1, 1, 1), (1, -1, 1), (1, 1, -1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1),
                  (-1, -1, -1)]:
        out[(unit, signs)] = _gravity_tracking_deg(a, unbiased(g, np.array(signs, float)), fs)
    for u, f in GYRO_UNITS.items():
        if abs(math.log(f / factor)) > 0.1:
            out[(u, (1, 1, 1))] = _gravity_tracking_deg(a, unbiased(g, f / factor), fs)
    return out


def check_gyro_consistency(accel, gyro, fs, column: str, unit: str, factor: float, fix=None,
                           fix_signs=None) -> Finding | None:
    """The gyroscope's unit and axis signs by consistency with the accelerometer
    (:func:`gyro_hypotheses`): refused when an alternative tracks gravity clearly better than
    the label (``FILTER_CLEAR_RATIO`` times and ``FILTER_CLEAR_DEG`` better), naming it;
    nothing when the data cannot tell (no tilting motion: every hypothesis tracks alike)."""
    h = gyro_hypotheses(accel, gyro, fs, unit, factor)
    if h is None:
        return None
    label = h[(unit, (1, 1, 1))]
    p99 = gyro_rate_p99(gyro)
    too_fast = p99 is not None and p99 >= GYRO_SLOWER_MIN_RAD_S
    if not too_fast:
        s_tilt, _ = gyro_tilt_scale(accel, gyro, fs)
        too_fast = s_tilt is not None and 0 < s_tilt < TILT_SCALE_TOO_FAST
    if not too_fast:
        # rates made slower are the gyroscope nearly ignored, which tracks the specific force
        # itself (linear acceleration included) best: named only when the labelled rates are
        # beyond a head's or the accelerometer's tilt turns far slower than they say (deg/s read
        # as rad/s: 1/57 of the right unit's 0.4-1); a skater's centripetal lean with the right
        # unit tracks 9-31 deg and the gyroscope ignored 6-8
        h = {k: v for k, v in h.items() if GYRO_UNITS.get(k[0], factor) >= factor * 0.9}
    best = min(h.values())
    if not (label > FILTER_CLEAR_RATIO * best and label - best > FILTER_CLEAR_DEG):
        return None
    # of the alternatives clearly better than the label and near the best, the smallest change is named: the labelled
    # unit before another, the nearest unit before a farther one, one axis before two (rates made
    # small track gravity about as well as the right ones on mostly still data: deg/s read as
    # rad/s fits deg/s and mdps alike, and a mirrored ear frame fits its fix and mdps alike)
    near = [k for k, v in h.items() if k != (unit, (1, 1, 1)) and v <= 2 * best + 1.0
            and label > FILTER_CLEAR_RATIO * v and label - v > FILTER_CLEAR_DEG]
    if not near:
        return None
    bu, bs = min(near, key=lambda k: (abs(math.log(GYRO_UNITS.get(k[0], factor) / factor)), sum(s < 0 for s in k[1]),
                                      h[k]))
    best = h[(bu, bs)]
    cols = column.split(" / ")
    if len(cols) != 3:
        cols = [f"{column} {a}" for a in "xyz"]
    if bu != unit:
        what, how = f"as {bu}", _how(fix, bu)
        hint = f"it looks like {bu}"
    else:
        flipped = [c for c, s in zip(cols, bs) if s < 0]
        what = "with " + ", ".join(f"'{c}'" for c in flipped) + " negated"
        hint = "an axis points the other way (a mirrored axis set)"
        how = fix_signs(bs) if fix_signs else "negate it with a leading '-' in --columns"
    span = f"a 6-axis filter over the first {min(FILTER_S, len(accel) / fs):.0f} s tracks gravity to {label:.1f} deg"
    if bu != unit:
        return Finding("refuse", "gyro", f"gyroscope {_col(column)} claims {unit}, but {span} as {unit} and to "
                       f"{best:.1f} deg {what}: {hint}; give the right unit ({how}) or --trust-units to keep {unit}")
    return Finding("refuse", "gyro", f"gyroscope {_col(column)} does not fit the accelerometer: {span} as given and "
                   f"to {best:.1f} deg {what}: {hint}; negate it ({how}) or --trust-units to keep the signs")
