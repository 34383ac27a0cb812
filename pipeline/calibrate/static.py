"""Finding still periods in a recording and telling which pose each one is.

A sample is *still* when, over a centred window of ``window_s``, the standard deviation of
every accelerometer axis and of every gyroscope axis is small and the mean gyroscope rate is
close to the gyroscope's bias (estimated as the median rate over the candidate still
windows, so a gyro bias of several deg/s, as the thesis measured in §4.1.2, does not hide
still periods). The thresholds adapt to the sensor: each is ``noise_factor`` times a low
percentile of the windowed statistic over the whole recording, clipped to an absolute
range, so a noisy part and a quiet part both work. Runs of still samples shorter than
``min_still_s`` are dropped, and ``trim_s`` is cut from both ends of each run so hand
movements at the start and end of a pose do not leak into its mean.

All functions take (N, 3) arrays in SI units (m/s^2, rad/s) and the sample rate in Hz.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon import stillness
from headmon.errors import DegenerateInput
from headmon.params import check, param
from headmon.quat import GRAVITY
from headmon.stillness import StillParams, window_samples

AXIS_NAMES = ("x", "y", "z")


@dataclass(frozen=True)
class StaticParams:
    """How still periods are found.

    window_s: length of the moving window, s (default 0.5). Longer = fewer false stills
        during slow motion, but short poses are lost.
    min_still_s: shortest still period kept, s (default 2.0; the thesis recorded 30 s per pose).
    trim_s: cut from both ends of each still period, s (default 0.25).
    noise_factor: threshold = noise_factor x the 10th percentile of the windowed statistic (default 4).
    accel_std_range_mps2: (min, max) clip of the accel std threshold, m/s^2 (default 0.01..0.15;
        None: no clip, as headmon.stillness.StillParams).
    gyro_std_range_rad_s: (min, max) clip of the gyro std threshold, rad/s (default 0.003..0.05; None: no clip).
    gyro_rate_max_rad_s: largest |mean rate - bias| of a still window, rad/s (default 0.05, ~3 deg/s; None:
        no rate test).
    """

    window_s: float = param(0.5, "Moving window of the still detector.", unit="s", range={"above": 0},
                            option="--window-s")
    min_still_s: float = param(2.0, "Shortest still period used.", unit="s", range={"above": 0},
                               option="--min-still-s")
    trim_s: float = 0.25
    # the shared detector's own defaults (headmon.stillness), not copies of them
    noise_factor: float = StillParams.noise_factor
    accel_std_range_mps2: tuple | None = StillParams.accel_sd_range
    gyro_std_range_rad_s: tuple | None = StillParams.gyro_sd_range
    gyro_rate_max_rad_s: float | None = StillParams.gyro_rate_max

    def __post_init__(self):
        check(self)

    def still(self) -> StillParams:
        """The shared detector's parameters (headmon.stillness) for these; the floor (10th
        percentile) and the median gyro bias are its defaults."""
        return StillParams(window_s=self.window_s, noise_factor=self.noise_factor,
                           accel_sd_range=self.accel_std_range_mps2, gyro_sd_range=self.gyro_std_range_rad_s,
                           gyro_rate_max=self.gyro_rate_max_rad_s)


@dataclass
class StillPeriod:
    """One still period: samples ``[start, stop)`` and the mean readings over it."""

    start: int
    stop: int
    accel_mean: np.ndarray
    gyro_mean: np.ndarray | None
    accel_std: np.ndarray
    pose: str | None = None          # "+x" = x axis up (accel x reads +g), "-z" = z axis down, ...
    tilt_deg: float | None = None    # angle between measured gravity and the nearest axis

    @property
    def n(self) -> int:
        return self.stop - self.start


def still_mask(accel, gyro, fs_hz, params: StaticParams = StaticParams()) -> np.ndarray:
    """Boolean (N,) mask of still samples (see the module docstring)."""
    n = np.asarray(accel).shape[0]
    if n < window_samples(params.window_s, fs_hz):
        raise DegenerateInput(f"recording has {n} samples ({n / fs_hz:.2f} s); finding still periods needs at "
                              f"least one window of {params.window_s} s")
    return stillness.still_mask(accel, gyro, fs_hz, params.still())


def runs(mask):
    """(start, stop) index pairs of the runs of True in a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def find_still_periods(accel, gyro, fs_hz, params: StaticParams = StaticParams()) -> list[StillPeriod]:
    """Still periods (list of :class:`StillPeriod`, in time order) of a recording."""
    accel = np.asarray(accel, dtype=float)
    mask = still_mask(accel, gyro, fs_hz, params)
    trim = int(round(params.trim_s * fs_hz))
    min_n = max(1, int(round(params.min_still_s * fs_hz)))
    out = []
    for a, b in runs(mask):
        a2, b2 = a + trim, b - trim
        if b2 - a2 < min_n:
            continue
        out.append(StillPeriod(int(a2), int(b2), accel[a2:b2].mean(axis=0),
                               None if gyro is None else np.asarray(gyro[a2:b2], float).mean(axis=0),
                               accel[a2:b2].std(axis=0)))
    return out


def label_pose(accel_mean, max_tilt_deg=20.0) -> tuple[str | None, float]:
    """("+x"/"-x"/.../"+z" or None, tilt in deg) of a mean still accel reading.

    "+x" means the x axis points up (the accelerometer reads +g on x, as in FLU at rest).
    None when gravity is more than ``max_tilt_deg`` from every axis (ambiguous pose).
    """
    a = np.asarray(accel_mean, dtype=float)
    u = a / np.linalg.norm(a)
    k = int(np.argmax(np.abs(u)))
    tilt = float(np.degrees(np.arccos(min(1.0, abs(u[k])))))
    if tilt > max_tilt_deg:
        return None, tilt
    return ("+" if u[k] > 0 else "-") + AXIS_NAMES[k], tilt


SIX_POSES = ("+x", "-x", "+y", "-y", "+z", "-z")
POSE_WORDS = {"+x": "x axis up", "-x": "x axis down", "+y": "y axis up", "-y": "y axis down",
              "+z": "z axis up", "-z": "z axis down"}


def identify_six_poses(periods, max_tilt_deg=20.0, where="session") -> tuple[dict, list]:
    """Map each of the six poses to the longest still period showing it.

    Returns ``(poses, notes)``: ``poses`` {"+x": StillPeriod, ...} with all six keys, and
    ``notes``, a list of strings about ambiguous or repeated periods. Raises
    :class:`DegenerateInput` naming every missing pose.
    """
    poses: dict[str, StillPeriod] = {}
    notes: list[str] = []
    for p in periods:
        label, tilt = label_pose(p.accel_mean, max_tilt_deg)
        p.pose, p.tilt_deg = label, tilt
        if label is None:
            notes.append(f"still period at samples {p.start}-{p.stop} is ambiguous: gravity is {tilt:.0f} deg from "
                         f"the nearest axis (limit {max_tilt_deg:.0f} deg); ignored")
            continue
        if label in poses:
            notes.append(f"pose {label} ({POSE_WORDS[label]}) seen more than once; the longest still period is used")
            if p.n <= poses[label].n:
                continue
        poses[label] = p
    missing = [s for s in SIX_POSES if s not in poses]
    if missing:
        found = ", ".join(f"{k} ({v.n} samples)" for k, v in poses.items()) or "none"
        amb = sum(1 for p in periods if p.pose is None)
        raise DegenerateInput(
            f"{where}: six-pose calibration needs all six poses; missing: "
            + ", ".join(f"{m} ({POSE_WORDS[m]})" for m in missing)
            + f". Found: {found}; {len(periods)} still period(s), {amb} ambiguous (more than {max_tilt_deg:.0f} deg "
            "from every axis). Record each missing pose still for a few seconds, or lower --min-still-s.")
    return poses, notes


def check_saturation(x, full_scale, what, where="session", margin=1.5, lsb=None):
    """Raise DegenerateInput if any value of (N, 3) ``x`` is at the sensor's full scale (3,)."""
    if full_scale is None:
        return
    fs = np.asarray(full_scale, dtype=float).reshape(-1)
    tol = (np.asarray(lsb, float) * margin) if lsb is not None else fs * 1e-3
    at = np.abs(np.asarray(x, float)) >= fs - tol
    if np.any(at):
        ax = [AXIS_NAMES[i] for i in range(at.shape[1]) if at[:, i].any()]
        i = int(np.flatnonzero(at.any(axis=1))[0])
        raise DegenerateInput(
            f"{where}: the {what} is saturated ({at.sum()} readings at full scale on axis {', '.join(ax)}, first at "
            f"sample {i}); a saturated reading says nothing about the true value. Repeat the recording more gently "
            "or with a larger sensor range.")


def check_flat_top(x, what, where="session", min_run=3, false_alarm=1e-4):
    """Raise DegenerateInput if (N, 3) ``x`` looks clipped although the sensor's range is unknown.

    A clipped axis repeats its largest (or smallest) value exactly, sample after sample.
    Whether a run of repeats means anything depends on how often the signal repeats itself
    elsewhere: with noise above the quantisation step (fraction ``p0`` of repeated readings
    away from the extremes near 0) three equal readings at the extreme are a flat top; with
    coarse quantisation they are common, so the run must be long enough that ``p0`` to its
    length is below ``false_alarm``; where most readings repeat (``p0`` > 0.5: no noise, or
    steps coarser than the noise) flat runs are normal and the axis is not judged. Used when
    the device header (full scale) is missing, e.g. for CSV exports.
    """
    x = np.asarray(x, float)
    if x.ndim != 2 or len(x) < min_run + 2:
        return
    for k in range(x.shape[1]):
        col = x[:, k]
        if not np.isfinite(col).all():
            continue
        hi, lo = float(col.max()), float(col.min())
        tol = 1e-9 * max(abs(hi), abs(lo), 1.0)
        at_ext = (col >= hi - tol) | (col <= lo + tol)
        mid = ~(at_ext[:-1] | at_ext[1:])
        if np.count_nonzero(mid) < 10:
            continue
        p0 = float(np.mean(np.diff(col)[mid] == 0))
        if p0 > 0.5:
            continue
        need = min_run if p0 == 0 else max(min_run, int(np.ceil(1 + np.log(false_alarm) / np.log(p0))))
        for m in (hi, lo):
            at = np.abs(col - m) <= tol
            for a, b in runs(at):
                if b - a >= need:
                    raise DegenerateInput(
                        f"{where}: the {what} looks saturated on axis {AXIS_NAMES[k]}: it holds its extreme value "
                        f"{m:.6g} for {b - a} samples from sample {a} (the file does not say the sensor's "
                        "range, so clipping is detected as a flat top); a clipped reading says nothing about the "
                        "true value. Repeat the recording more gently or with a larger sensor range.")


def gravity_norm_spread(periods):
    """Relative spread (max-min)/g of the raw gravity norm over still periods (a quality figure)."""
    norms = np.array([np.linalg.norm(p.accel_mean) for p in periods])
    return float((norms.max() - norms.min()) / GRAVITY) if len(norms) else float("nan")
