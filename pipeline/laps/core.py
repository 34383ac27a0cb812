"""``headmon.laps`` core: half laps, speeds and skating-aware orientation on whole arrays.

:func:`analyse` is the array-level entry point (the file wrapper
:func:`headmon.laps.files.laps_file` and ``headmon laps`` call it). The steps, each a
function of its own module:

1. First-pass orientation: given (``headmon fuse``'s ``/orientation``), or computed here
   with :func:`headmon.fuse.core.fuse` (VQF by default).
2. Half-lap boundaries (:mod:`headmon.laps.halflaps`, thesis §5.3.1, Figure 5.6): minima of
   the lateral head acceleration at the curve exits, gated by the turning of the head.
3. Speed per half lap, ``(L/2) / (t_{k+1} - t_k)`` (§5.3.3, Figure 5.10), and the continuous
   Kalman speed fusing the half laps with the forward acceleration
   (:mod:`headmon.laps.speed`, §5.3.3, Figure 5.12, Appendix B's modified state).
4. Track position of every sample (for the track map of Figure 5.14) from the Kalman
   distance, anchored at the curve exits.
5. Skating-aware passes (:mod:`headmon.laps.orient`; ``LapsParams.passes`` in all, default 3:
   the general one and two skating-aware): subtract the track's centripetal
   and tangential acceleration from the accelerometer and fuse again; then steps 3-4 again
   with the corrected forward acceleration.
6. Per half lap statistics (:func:`half_lap_table`): times, duration, distance, mean speed,
   the Kalman speed's mean and spread, peak lateral acceleration, roll and pitch ranges
   (of the corrected orientation; thesis Figure 5.8) and stroke rate.

Stroke rate: the head sways sideways once per stride (a left and a right push); the
dominant frequency of the lateral acceleration (after removing the track's centripetal
part) between 0.3 and 2.5 Hz is the stride rate, and ``stroke_rate_spm`` = 2 x that
(pushes per minute); ``stride_rate_hz`` is reported too.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from headmon import quat as Q
from headmon.errors import DegenerateInput, HeadmonWarning, InputError
from headmon.laps.halflaps import DetectParams, HalfLapBoundaries, detect_half_laps, lowpass
from headmon.laps.orient import corrected_specific_force, rink_heading, solve_tilt, track_acceleration
from headmon.laps.speed import SpeedParams, distance_fixes, integrate_speed, kalman_speed
from headmon.laps.track import Track
from headmon.params import check, param

GRAVITY_ENU = np.array([0.0, 0.0, -Q.GRAVITY])


@dataclass(frozen=True)
class LapsParams:
    """Tuning of ``headmon laps``: the one place its defaults live (the command's options are
    generated from the :func:`headmon.params.param` fields here and in ``detect`` and
    ``speed``, so ``headmon laps`` with no options is :func:`analyse` with ``LapsParams()``)."""

    detect: DetectParams = DetectParams()
    # accel_noise 1.0 (m/s^2)^2/Hz, not the filter's 0.05: the thesis (§5.3.3) gives the
    # half-lap speeds the weight and the integrated acceleration little, and it is the tuning
    # pipeline/laps/ACCURACY.md measured (on the simulator 0.05 is as good or better in some
    # sessions: see there)
    speed: SpeedParams = SpeedParams(accel_noise=1.0)
    passes: int = param(3, "Orientation passes: 1 = the input orientation only, 2 = one skating-aware pass, "
                           "3 = two (the second with the better speed and the estimated heading offset).",
                        range={"at_least": 1, "at_most": 5})
    centripetal: str = param("yaw", "Centripetal model of the skating-aware pass: speed x yaw rate (v * low-passed "
                                    "world yaw rate), or speed^2 x track curvature.", choices=("yaw", "track"))
    travel_cutoff_hz: float = 1.5      # low-pass of heading / yaw rate for the direction of travel
    rink_window_s: float = 30.0        # low-pass window of the rink-heading estimate ("track")
    track_accel_cutoff_hz: float = 1.0  # smoothing of the modelled track acceleration
    still_gyro_rad_s: float = 0.1      # standing still: mean rotation below this ...
    still_accel_m_s2: float = 0.15     # ... and accelerometer sd below this, over still_window_s
    still_window_s: float = 1.0
    max_gap_s: float = 1.0             # no half lap spans a gap in the data longer than this (s)
    onset_accel_m_s2: float = 0.3      # motion onset after a still start: accelerometer change ...
    onset_gyro_rad_s: float = 0.3      # ... or rotation above these
    fuse_params: object = None         # headmon.fuse FuseParams for the orientation passes (None: defaults)
    # None: the first pass's tau_acc
    aware_tau_acc_s: float | None = param(10.0, "VQF accelerometer time constant of the skating-aware passes (the "
                                                "first pass keeps its own): the corrected accelerometer still "
                                                "carries the head's stroke sway.", unit="s", range={"above": 0},
                                          option="--aware-tau-acc")

    def __post_init__(self):
        check(self)


@dataclass
class LapsResult:
    """Output of :func:`analyse`. Per half lap: ``table`` (dict of columns, see
    :func:`half_lap_table`). Per sample (N,): ``speed`` (m/s), ``speed_variance``
    ((m/s)^2), ``track_position`` (m from the start line, wraps at the lap), ``distance``
    (m since the first boundary), ``forward_accel`` (m/s^2), ``half_lap`` (int, 0 outside),
    ``orientation`` (N, 4) corrected, ``orientation_first`` (N, 4) first pass, ``rpy`` (N, 3),
    ``accel_world`` (N, 3) corrected, ``lateral_accel`` (N,) (m/s^2, towards the curve
    centre), ``speed_integrated`` (N,) the acceleration-only baseline (the corrected forward
    acceleration integrated from rest), ``speed_integrated_first`` the same with the first
    pass's forward acceleration (along the head's heading). ``boundaries`` the
    detector's output; ``messages`` human-readable notes (e.g. no skating found)."""

    t_ns: np.ndarray
    table: dict
    speed: np.ndarray
    speed_variance: np.ndarray
    track_position: np.ndarray
    distance: np.ndarray
    forward_accel: np.ndarray
    half_lap: np.ndarray
    orientation: np.ndarray
    orientation_first: np.ndarray
    rpy: np.ndarray
    gyro_bias: np.ndarray
    flags: np.ndarray
    accel_world: np.ndarray
    lateral_accel: np.ndarray
    speed_integrated: np.ndarray
    boundaries: HalfLapBoundaries
    track: Track
    rate_hz: float
    speed_integrated_first: np.ndarray | None = None
    passes: list = field(default_factory=list)
    messages: list = field(default_factory=list)

    @property
    def n_half_laps(self) -> int:
        return len(self.table["half_lap"])


# ------------------------------------------------------------------------------ orientation
def orientation_pass(t_ns, gyro, accel, mag=None, sample_index=None, fuse_params=None,
                     rate_hz=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One orientation pass: ``(q (N, 4), gyro_bias (N, 3), flags (N,))``.

    Uses ``headmon.fuse`` (its :func:`fuse` array API); if that stage is not installed,
    falls back to the ``vqf`` package's offline VQF with its default tuning.
    """
    try:
        from headmon.fuse.core import FuseParams, fuse
        have_fuse = True
    except ImportError:  # pragma: no cover - fuse not there yet
        have_fuse = False
    if have_fuse:
        p = fuse_params if fuse_params is not None else FuseParams()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", HeadmonWarning)
            r = fuse(t_ns, gyro, accel, mag, sample_index=sample_index, params=p, rate_hz=rate_hz)
        if len(r.orientation) != len(t_ns):
            raise DegenerateInput(f"orientation pass returned {len(r.orientation)} rows for {len(t_ns)} samples")
        return r.orientation, r.gyro_bias, r.flags
    from vqf import offlineVQF  # pragma: no cover
    ts = 1.0 / (rate_hz or 100.0)
    out = offlineVQF(np.ascontiguousarray(gyro, float), np.ascontiguousarray(accel, float),
                     None if mag is None else np.ascontiguousarray(mag, float), ts)
    q = out["quat9D"] if mag is not None else out["quat6D"]
    return q, out["bias"], np.zeros(len(q), np.uint8)


def _rate(t_ns, sample_index=None):
    from headmon.fuse.core import estimate_rate_hz
    return estimate_rate_hz(t_ns, sample_index)


def _rolling(x, w):
    from scipy.ndimage import uniform_filter1d
    return uniform_filter1d(np.asarray(x, dtype=float), size=max(1, int(w)), axis=0, mode="nearest")


def still_mask(gyro, accel, rate_hz, gyro_tol=0.1, accel_tol=0.15, window_s=1.0):
    """Samples where the head is still (:func:`headmon.stillness.still_mask`, the detector of
    every stage): over a centred ``window_s`` the spread (sd, each axis) of the accelerometer
    and of the gyroscope is below ``accel_tol`` (m/s^2) and 0.05 rad/s, or below 2.5x the
    recording's own noise floor (the 2nd percentile) if that is higher, up to 1 m/s^2 and
    0.15 rad/s (so that a stretch of recording without any stillness, whose "floor" is motion,
    is not taken as still); and the mean rotation (the bias already removed) below ``gyro_tol``
    (rad/s)."""
    from headmon.stillness import StillParams, still_mask as mask
    p = StillParams(window_s=window_s, noise_factor=2.5, floor_percentile=2.0, accel_sd_range=(accel_tol, 1.0),
                    gyro_sd_range=(0.05, 0.15), gyro_rate_max=gyro_tol, gyro_bias="zero")
    return mask(np.nan_to_num(accel), np.nan_to_num(gyro), rate_hz, p)


# ------------------------------------------------------------------------------ main entry
def fill_gaps(t_ns, rate_hz, arrays, max_gap_s=None):
    """Put interpolated samples into the gaps of a stream (lost packets, a bad SD block).

    Returns ``(t_filled, arrays_filled, pos, gaps)``: ``pos`` (N,) the positions of the
    original samples in the filled stream, ``gaps`` a list of (t_before_ns, t_after_ns) of
    every gap. The filters of this stage assume uniform sampling; values inside a gap are
    linear interpolations and never reported (outputs are taken at ``pos``)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    dt = np.diff(t_ns)
    step = 1e9 / rate_hz
    g = np.flatnonzero(dt > 1.5 * step)
    if len(g) == 0:
        return t_ns, arrays, np.arange(len(t_ns)), []
    extra = np.rint(dt[g] / step).astype(np.int64) - 1
    inc = np.ones(len(t_ns), np.int64)
    inc[0] = 0
    inc[g + 1] += extra
    pos = np.cumsum(inc)
    m = int(pos[-1]) + 1
    k = np.arange(m)
    t_f = np.interp(k, pos, t_ns.astype(float)).astype(np.int64)
    t_f[pos] = t_ns
    out: list[np.ndarray | None] = []
    for a in arrays:
        if a is None:
            out.append(None)
            continue
        a = np.asarray(a, dtype=float)
        if a.ndim == 1:
            out.append(np.interp(k, pos, a))
        else:
            out.append(np.stack([np.interp(k, pos, a[:, j]) for j in range(a.shape[1])], axis=1))
    gaps = [(int(t_ns[i]), int(t_ns[i + 1])) for i in g]
    return t_f, out, pos, gaps


def analyse(t_ns, gyro, accel, mag=None, orientation=None, gyro_bias=None, sample_index=None,
            track: Track = Track(), params: LapsParams = LapsParams(), rate_hz=None) -> LapsResult:
    """Half laps, speeds, track positions and skating-aware orientation of a session.

    ``t_ns`` (N,) int64 ns; ``gyro`` (N, 3) rad/s, ``accel`` (N, 3) m/s^2 (calibrated,
    sensor FLU), ``mag`` (N, 3) uT or None; ``orientation`` (N, 4) first-pass sensor-to-ENU
    quaternions (None: computed with ``headmon.fuse``), ``gyro_bias`` (N, 3) its bias
    estimate (None: zero or the fuse pass's).

    Gaps in the time stamps (lost packets, bad blocks) are filled by interpolation for the
    filters (:func:`fill_gaps`; the first orientation pass is then recomputed over the
    filled stream, since a general filter restarts at a gap); no boundary is taken inside a
    gap, and no half lap spans a gap longer than ``params.max_gap_s``. Every per-sample
    output is at the input samples.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    n = len(t_ns)
    if n < 2:
        raise DegenerateInput("laps: the session has fewer than two samples")
    gyro = np.asarray(gyro, dtype=float)
    accel = np.asarray(accel, dtype=float)
    if gyro.shape != (n, 3) or accel.shape != (n, 3):
        raise InputError(f"laps: gyro and accel must be (N, 3) with N = {n} (got {gyro.shape}, {accel.shape})")
    if np.any(np.diff(t_ns) <= 0):
        raise InputError("laps: time stamps must increase (sort the samples and drop duplicates first)")
    rate = float(rate_hz or _rate(t_ns, sample_index))
    t_f, (g_f, a_f, m_f), pos, gaps = fill_gaps(t_ns, rate, [gyro, accel, mag])
    if not gaps:
        return _analyse(t_ns, gyro, accel, mag, orientation, gyro_bias, sample_index, track, params, rate, [])
    r = _analyse(t_f, g_f, a_f, m_f, None, None, None, track, params, rate, gaps)
    r.messages.append(f"{len(gaps)} gap(s) in the time stamps ({sum(b - a for a, b in gaps) / 1e9:.2f} s) "
                      "bridged by interpolation for the filters; first orientation pass recomputed")
    for name in ("speed", "speed_variance", "track_position", "distance", "forward_accel", "half_lap", "orientation",
                 "orientation_first", "rpy", "gyro_bias", "flags", "accel_world", "lateral_accel", "speed_integrated",
                 "speed_integrated_first"):
        v = getattr(r, name)
        if v is not None and len(v) == len(t_f):
            setattr(r, name, v[pos])
    r.t_ns = t_ns
    bd = r.boundaries
    for name in ("yaw_rate", "lateral", "heading"):
        v = getattr(bd, name)
        if v is not None and len(v) == len(t_f):
            setattr(bd, name, v[pos])
    bd.index = np.clip(np.searchsorted(t_ns, t_ns[0] + np.round(bd.t_s * 1e9).astype(np.int64)), 0, n - 1)
    return r


def _horizontal(angle):
    """Unit vectors (N, 3) in ENU along the horizontal direction ``angle`` (rad from east)."""
    return np.stack([np.cos(angle), np.sin(angle), np.zeros(len(angle))], axis=1)


def _left_of(angle):
    """Unit vectors (N, 3) in ENU a quarter turn left of the horizontal direction ``angle``."""
    return np.stack([-np.sin(angle), np.cos(angle), np.zeros(len(angle))], axis=1)


def _first_pass(t_ns, gyro, accel, mag, orientation, gyro_bias, sample_index, rate, p) -> tuple:
    """The general filter's orientation: ``(gyro, q, bias, flags, passes, messages)``.

    The gyroscope bias is ``headmon fuse``'s (measured on the still spans,
    :mod:`headmon.fuse.bias`): in the given orientation's ``gyro_bias``, or measured by
    :func:`headmon.fuse.core.fuse` when the first pass is computed here."""
    n = len(t_ns)
    passes: list[str] = []
    messages: list[str] = []
    flags = np.zeros(n, np.uint8)
    if orientation is None:
        q, bias, flags = orientation_pass(t_ns, gyro, accel, mag, sample_index, p.fuse_params, rate)
        passes.append("fuse (first pass, computed here)")
    else:
        q = Q.normalize(np.asarray(orientation, dtype=float))
        bias = np.zeros((n, 3)) if gyro_bias is None else np.asarray(gyro_bias, dtype=float)
        passes.append("input orientation (first pass)")
    return gyro, q, np.nan_to_num(bias), flags, passes, messages


def _skating_aware_passes(t, t_ns, gyro, accel, mag, sample_index, q, bias, flags, accel_world, forward_accel,
                          bounds, trk, still, rate, p, passes):
    """Passes 2..``p.passes`` (thesis §5.3.3 needs the forward acceleration right; the general
    filter leans into every curve): from the current speed and track position model the
    skater's acceleration (centripetal + tangential), remove it from the accelerometer, fuse
    again, and estimate the speed again from the new forward acceleration. From the third
    pass on (or in a two-pass run) the sensor's heading offset from the direction of travel
    is estimated too. Returns ``(q, bias, flags, accel_world, forward_accel, speed,
    heading_offset_rad)``."""
    speed = _speed(t, forward_accel, bounds, trk, still, p)
    t_bound = bounds.t_s
    skating = (t >= t_bound[0]) & (t <= t_bound[-1]) & ~still
    heading_offset_rad = 0.0   # of the sensor's x axis from the direction of travel
    aware_params = _aware_params(p.fuse_params, p)
    for k in range(1, max(1, p.passes)):
        s_origin = _origin_position(speed.distance, trk)
        travel, turn_rate = _travel(t, q, gyro - bias, s_origin, trk, rate, p)
        travel = travel - heading_offset_rad
        a_centripetal = _centripetal(p, trk, s_origin, np.maximum(speed.speed, 0.0), turn_rate, rate)
        dv_dt = lowpass(np.gradient(speed.speed, t), rate, p.track_accel_cutoff_hz)
        dv_dt = np.where(still, 0.0, dv_dt)
        a_track = track_acceleration(travel, a_centripetal, dv_dt)
        q_tilt = solve_tilt(Q.to_rpy(q)[:, 2], accel, a_track)
        specific_force = corrected_specific_force(q_tilt, accel, a_track)
        q, bias, flags = orientation_pass(t_ns, gyro, specific_force, mag, sample_index, aware_params, rate)
        bias = np.nan_to_num(bias)
        passes.append(f"skating-aware pass {k + 1} ({p.centripetal} centripetal model)")
        accel_world = Q.rotate(q, accel) + GRAVITY_ENU
        travel, turn_rate = _travel(t, q, gyro - bias, s_origin, trk, rate, p)
        if k >= 2 or p.passes == 2:
            # forward acceleration must not follow the centripetal one: what does is the
            # sensor's heading offset from the direction of travel (mount yaw, head turned)
            along = np.sum(accel_world * _horizontal(travel - heading_offset_rad), axis=1)
            heading_offset_rad += heading_offset(along, a_centripetal, skating, rate)
        forward_accel = np.sum(accel_world * _horizontal(travel - heading_offset_rad), axis=1)
        speed = _speed(t, forward_accel, bounds, trk, still, p)
    return q, bias, flags, accel_world, forward_accel, speed, heading_offset_rad


def _analyse(t_ns, gyro, accel, mag, orientation, gyro_bias, sample_index, track, params, rate, gaps):
    """:func:`analyse` on a gap-free stream (``gaps``: the filled gaps, (t0_ns, t1_ns) each)."""
    n = len(t_ns)
    t = (t_ns - t_ns[0]) / 1e9
    p = params
    gyro, q_first, bias, flags, passes, messages = _first_pass(t_ns, gyro, accel, mag, orientation, gyro_bias,
                                                               sample_index, rate, p)
    still = still_mask(gyro - bias, accel, rate, p.still_gyro_rad_s, p.still_accel_m_s2, p.still_window_s)

    # -- detection on the first pass: lateral acceleration (left of the head's heading) and
    #    world yaw rate
    accel_world_first = Q.rotate(q_first, accel) + GRAVITY_ENU
    heading_first = Q.to_rpy(q_first)[:, 2]
    lateral_first = np.sum(accel_world_first * _left_of(heading_first), axis=1)
    yaw_rate_world = Q.rotate(q_first, gyro - bias)[:, 2]
    gaps_s = [tuple(g) for g in (np.array(gaps, dtype=np.int64).reshape(-1, 2) - t_ns[0]) / 1e9]
    bounds = detect_half_laps(t, lateral_first, yaw_rate_world, rate, track.radius_m, track.straight_m, p.detect,
                              gaps_s=gaps_s)
    if gaps_s:
        _respect_gaps(bounds, gaps_s, p.max_gap_s)
    _add_start(bounds, t, gyro - bias, accel, still, rate, track, p)
    pairs = bounds.pairs()
    forward_accel_first = np.sum(accel_world_first * _horizontal(heading_first), axis=1)
    if len(pairs) == 0:
        messages.append(f"no skating found in {t[-1]:.1f} s: {len(bounds.curves)} curve(s) (half a turn of the head "
                        "while accelerating towards the curve centre, over "
                        f"{p.detect.min_speed_mps:g} m/s on a {track.radius_m:g} m radius) and no two consecutive "
                        "curve exits; the laps table is empty (wrong --track, or not a skating session?)")
        return _empty_result(t_ns, q_first, bias, flags, accel_world_first, lateral_first, bounds, track, rate,
                             passes, messages, integrate_speed(t, forward_accel_first))
    direction = bounds.direction
    trk = track if direction == track.direction else _with_direction(track, direction)
    radius_ratio = bounds.curve_radius_m / track.radius_m
    if np.isfinite(radius_ratio) and not 0.6 <= radius_ratio <= 1.6:
        messages.append(f"the curves were skated on a radius of about {bounds.curve_radius_m:.1f} m, not the "
                        f"{track.radius_m:g} m of the {track.length_m:g} m track: check --track / --radius "
                        "(half-lap distances and speeds assume that track)")

    # -- speed from the first pass's forward acceleration, then the skating-aware passes
    q, bias, flags, accel_world, forward_accel, speed, heading_offset_rad = _skating_aware_passes(
        t, t_ns, gyro, accel, mag, sample_index, q_first, bias, flags, accel_world_first, forward_accel_first,
        bounds, trk, still, rate, p, passes)

    # -- per sample and per half lap outputs of the last pass
    s_origin = _origin_position(speed.distance, trk)
    travel, _ = _travel(t, q, gyro - bias, s_origin, trk, rate, p)
    towards_centre = _left_of(travel - heading_offset_rad) * direction
    lateral = np.sum(accel_world * towards_centre, axis=1)
    if heading_offset_rad:
        messages.append(f"sensor heading {np.degrees(heading_offset_rad):+.1f} deg from the direction of travel "
                        "(estimated)")
    half_lap = np.zeros(n, np.int32)
    for j, (k0, k1) in enumerate(pairs):
        i0, i1 = np.searchsorted(t, [bounds.t_s[k0], bounds.t_s[k1]])
        half_lap[i0:i1] = j + 1
    rpy = Q.to_rpy(q)
    table = half_lap_table(t_ns, t, bounds, pairs, trk, speed.speed, speed.variance, lateral, rpy, s_origin,
                           rate_hz=rate, curvature=trk.curvature(s_origin))
    return LapsResult(t_ns=t_ns, table=table, speed=speed.speed, speed_variance=speed.variance,
                      track_position=trk.from_start(s_origin), distance=speed.distance, forward_accel=forward_accel,
                      half_lap=half_lap, orientation=q, orientation_first=q_first, rpy=rpy, gyro_bias=bias,
                      flags=flags, accel_world=accel_world, lateral_accel=lateral,
                      speed_integrated=integrate_speed(t, forward_accel),
                      speed_integrated_first=integrate_speed(t, forward_accel_first),
                      boundaries=bounds, track=trk, rate_hz=rate, passes=passes, messages=messages)


def _respect_gaps(b, gaps_s, max_gap_s, short_s=0.5):
    """Gaps in the data: a boundary inside a gap longer than ``short_s`` is dropped (its time
    would be an interpolation's) and, like every gap longer than ``max_gap_s``, ends the
    skating bout, so no half lap spans it; boundaries in shorter gaps are kept."""
    if len(b.t_s) == 0:
        return
    drop = np.zeros(len(b.t_s), bool)
    breaks = []
    for a, c in gaps_s:
        inside = (b.t_s > a) & (b.t_s < c)
        if c - a > short_s and inside.any():
            drop |= inside
            breaks.append(c)
        elif c - a > max_gap_s:
            breaks.append(c)
    if not breaks:
        return
    bump = np.searchsorted(np.sort(np.array(breaks)), b.t_s, side="right")
    keep = ~drop
    b.t_s, b.index, b.source = b.t_s[keep], b.index[keep], b.source[keep]
    b.bout = (b.bout + bump)[keep]
    b.entry_t_s = b.entry_t_s[keep]
    if len(b.bout):
        _, b.bout = np.unique(b.bout, return_inverse=True)


def start_distance(track: Track) -> float:
    """Distance (m) from the start line to the first curve exit reached after it."""
    first_exit = track.half_lap_m if track.start_offset_m < track.half_lap_m else track.length_m
    return first_exit - track.start_offset_m


def motion_onset(t, gyro, accel, i_still_end, rate_hz, accel_tol=0.3, gyro_tol=0.3, smooth_s=0.1):
    """Time (s) the head starts moving after the still run ending at ``i_still_end``: the
    first sample whose accelerometer (centred ``smooth_s`` moving average) deviates from its
    mean over the last still second by more than ``accel_tol`` (m/s^2, or 4 sd of that
    average's noise if higher), or whose mean rotation exceeds ``gyro_tol`` (rad/s),
    interpolated to the threshold crossing."""
    i0 = max(0, i_still_end - int(rate_hz))
    w = max(1, int(round(smooth_s * rate_hz)))
    ref = np.mean(accel[i0:i_still_end + 1], axis=0)
    noise = float(np.sqrt(np.sum(np.var(accel[i0:i_still_end + 1], axis=0)) / w))
    accel_tol = max(accel_tol, 4 * noise)
    seg = slice(max(0, i_still_end - w), None)
    off = i_still_end - max(0, i_still_end - w)
    dev = np.linalg.norm(_rolling(accel[seg], w)[off:] - ref, axis=1)
    g = np.linalg.norm(_rolling(gyro[seg], w)[off:], axis=1)
    score = np.maximum(dev / accel_tol, g / gyro_tol)
    k = np.flatnonzero(score > 1.0)
    if len(k) == 0:
        return None
    j = i_still_end + int(k[0])
    if j > 0:
        s0, s1 = max(dev[k[0] - 1] / accel_tol, g[k[0] - 1] / gyro_tol) if k[0] > 0 else 0.0, score[k[0]]
        f = (1.0 - s0) / (s1 - s0) if s1 > s0 else 0.0
        return float(t[j - 1] + np.clip(f, 0, 1) * (t[j] - t[j - 1]))
    return float(t[j])


def _standing_start(t, gyro, accel, still, rate, t_lo, t_first, dist0, p):
    """Motion onset (s) of a standing start between ``t_lo`` and the first exit ``t_first``
    of a bout, or None: the skater stood still (a run of at least ``still_window_s``) and
    then reached the exit at a plausible mean speed."""
    i_lo, i1 = int(np.searchsorted(t, t_lo)), int(np.searchsorted(t, t_first))
    st = np.flatnonzero(still[i_lo:i1])
    if len(st) == 0:
        return None
    i_end = i_lo + int(st[-1])
    moving = np.flatnonzero(~still[i_lo:i_end + 1])
    run = i_end - (i_lo + int(moving[-1]) + 1 if len(moving) else i_lo)
    if run < int(p.still_window_s * rate):
        return None
    on = motion_onset(t, gyro, accel, i_end, rate, p.onset_accel_m_s2, p.onset_gyro_rad_s)
    if on is None or on >= t_first:
        return None
    if not (p.detect.min_speed_mps * 0.5 <= dist0 / (t_first - on) <= 20.0):
        return None
    return on


def _add_start(b, t, gyro, accel, still, rate, track, p) -> None:
    """Add standing starts and set the distance of every boundary (``b.d_m``).

    When the skater stood still shortly before the first curve exit of a skating bout (a
    standing start on the start line), a boundary is put at the motion onset
    (``source="start"``) so that half lap (start line to first exit,
    :func:`start_distance`) is counted too. Distances: 0 at the first curve exit of the
    session, ``L/2`` per half lap; a later bout that starts standing starts again on the
    start line (the next distance that is the start line's), one without a standing start
    simply continues (the distance between bouts is released in the filter anyway)."""
    k = len(b.t_s)
    b.d_m = np.zeros(k)
    if k == 0:
        return
    L, L2 = track.length_m, track.half_lap_m
    dist0 = start_distance(track)
    first_exit = track.half_lap_m if track.start_offset_m < track.half_lap_m else track.length_m
    cols: dict[str, list] = {"t_s": [], "index": [], "source": [], "bout": [], "entry_t_s": [], "d_m": []}
    last_d = None
    bouts = list(dict.fromkeys(b.bout.tolist()))
    for j, bo in enumerate(bouts):
        idx = np.flatnonzero(b.bout == bo)
        t_lo = t[0] if j == 0 else b.t_s[np.flatnonzero(b.bout == bouts[j - 1])[-1]]
        on = _standing_start(t, gyro, accel, still, rate, t_lo, b.t_s[idx[0]], dist0, p)
        if last_d is None:
            d_first = 0.0
        elif on is not None:
            # the start line's distance: s(origin) = first_exit + d = start_offset (mod L)
            d_start = last_d + np.mod(track.start_offset_m - first_exit - last_d, L)
            if d_start - last_d < 1.0:
                d_start += L
            d_first = d_start + dist0
        else:
            d_first = last_d + L2
        if on is not None:
            cols["t_s"].append(on)
            cols["index"].append(min(int(np.searchsorted(t, on)), len(t) - 1))
            cols["source"].append("start")
            cols["bout"].append(bo)
            cols["entry_t_s"].append(np.nan)
            cols["d_m"].append(d_first - dist0)
        for n_i, i in enumerate(idx):
            cols["t_s"].append(b.t_s[i])
            cols["index"].append(b.index[i])
            cols["source"].append(b.source[i])
            cols["bout"].append(bo)
            cols["entry_t_s"].append(b.entry_t_s[i])
            cols["d_m"].append(d_first + n_i * L2)
        last_d = cols["d_m"][-1]
    b.t_s = np.array(cols["t_s"], dtype=float)
    b.index = np.array(cols["index"], dtype=np.int64)
    b.source = np.array(cols["source"], dtype=b.source.dtype)
    b.bout = np.array(cols["bout"], dtype=np.int64)
    b.entry_t_s = np.array(cols["entry_t_s"], dtype=float)
    b.d_m = np.array(cols["d_m"], dtype=float)


def _with_direction(track, direction):
    from dataclasses import replace
    return replace(track, direction=int(direction))


def _speed(t, a_fwd, b, trk, still, p):
    # a lone boundary (a bout of one: e.g. a cool-down glide that ended in a partial curve)
    # makes no half lap and its distance is unknown: it gives the filter no fix
    _, inv, cnt = np.unique(b.bout, return_inverse=True, return_counts=True)
    ok = cnt[inv] >= 2
    ft, fd, fs, resets = distance_fixes(b.t_s[ok], b.d_m[ok], b.bout[ok], b.entry_t_s[ok], trk.curve_m, p.speed)
    return kalman_speed(t, a_fwd, ft, fd, fs, still=still, reset_t_s=resets, params=p.speed)


def _origin_position(distance, trk):
    """Track coordinate (from the curve-2 exit) of every sample: the first boundary is the
    exit of the curve reached first after the start line (the skater starts there)."""
    first_exit = trk.half_lap_m if trk.start_offset_m < trk.half_lap_m else trk.length_m
    return np.mod(first_exit + distance, trk.length_m)


def _aware_params(fp, p):
    """Fuse parameters of the skating-aware passes: the first pass's, with VQF's
    accelerometer time constant set to ``aware_tau_acc_s`` when given."""
    if p.aware_tau_acc_s is None:
        return fp
    from dataclasses import replace

    from headmon.fuse.core import FuseParams
    base = fp if fp is not None else FuseParams()
    return replace(base, tau_acc_s=float(p.aware_tau_acc_s))


def _centripetal(p, trk, s_origin, v, omega, rate):
    if p.centripetal == "track":
        return lowpass(trk.curvature(s_origin), rate, p.track_accel_cutoff_hz) * v * v
    return v * omega


def heading_offset(a_fwd, a_c, mask, rate_hz, cutoff_hz=0.5, limit=0.35):
    """Least-squares angle (rad) by which the assumed direction of travel is turned left of
    the true one: ``a_fwd = a_t + eps a_c`` (forward acceleration picks up ``eps`` of the
    centripetal one), fitted on low-passed signals over ``mask``; clipped to +-``limit``."""
    if not np.any(mask):
        return 0.0
    af = lowpass(a_fwd, rate_hz, cutoff_hz)[mask]
    ac = lowpass(a_c, rate_hz, cutoff_hz)[mask]
    den = float(np.sum(ac * ac))
    if den <= 0:
        return 0.0
    return float(np.clip(np.sum(af * ac) / den, -limit, limit))


def _travel(t, q, gyro, s_origin, trk, rate, p):
    """Direction of travel in ENU (rad) and its turn rate (rad/s) per sample.

    ``centripetal="track"``: the track tangent at the estimated position plus the rink's
    heading in ENU (:func:`headmon.laps.orient.rink_heading`), and the track curvature.
    ``"yaw"``: the head's heading and world yaw rate low-passed at ``travel_cutoff_hz``
    (the head's own yaw sway averages out; no position needed)."""
    yaw = Q.to_rpy(q)[:, 2]
    if p.centripetal == "track":
        tang = trk.tangent_angle(s_origin)
        phi = rink_heading(t, yaw, tang, rate, p.rink_window_s)
        return tang + phi, None
    th = lowpass(np.unwrap(yaw), rate, p.travel_cutoff_hz)
    wz = lowpass(Q.rotate(q, gyro)[:, 2], rate, p.travel_cutoff_hz)
    return th, wz


def _stride_rate(x, rate_hz, fmin=0.3, fmax=2.5):
    """Dominant frequency (Hz) of ``x`` between ``fmin`` and ``fmax`` (Hann-windowed FFT,
    zero-padded to 0.01 Hz resolution), NaN when too short."""
    n = len(x)
    if n < 2 * rate_hz / fmin:
        if n < rate_hz * 2:
            return float("nan")
    x = (x - np.mean(x)) * np.hanning(n)
    nfft = max(n, int(rate_hz / 0.01))
    f = np.fft.rfftfreq(nfft, 1 / rate_hz)
    s = np.abs(np.fft.rfft(x, nfft))
    m = (f >= fmin) & (f <= fmax)
    if not m.any():
        return float("nan")
    return float(f[m][np.argmax(s[m])])


HALF_LAP_UNITS = {
    "half_lap": "1-based half-lap number", "lap": "1-based lap number (two half laps)",
    "bout": "skating bout (half laps only join boundaries of one bout)",
    "t_start_ns": "ns since the Unix epoch (curve exit)", "t_end_ns": "ns since the Unix epoch (next curve exit)",
    "duration_s": "s", "distance_m": "m (half the lap length)", "speed_mps": "m/s, distance / duration",
    "kalman_speed_mean_mps": "m/s, mean of the Kalman speed", "kalman_speed_sd_mps": "m/s, sd of the Kalman speed",
    "kalman_speed_min_mps": "m/s", "kalman_speed_max_mps": "m/s",
    "speed_sd_mps": "m/s, mean Kalman error sd", "peak_lateral_accel_mps2": "m/s^2, towards the curve centre",
    "roll_range_deg": "deg, max - min of roll", "pitch_range_deg": "deg, max - min of pitch",
    "roll_mean_deg": "deg", "pitch_mean_deg": "deg",
    "stride_rate_hz": "Hz, lateral head sway (one per stride)", "stroke_rate_spm": "pushes per minute (2 per stride)",
    "start_position_m": "m from the start line", "start_source": "how the start boundary was found",
    "end_source": "how the end boundary was found",
}


def half_lap_table(t_ns, t, b, pairs, trk, speed, variance, lat, rpy, s_origin, rate_hz,
                   curvature) -> dict[str, list]:
    """Per half lap columns (see :data:`HALF_LAP_UNITS`)."""
    cols: dict[str, list] = {k: [] for k in HALF_LAP_UNITS}
    tb = b.t_s
    dist = (b.d_m[pairs[:, 1]] - b.d_m[pairs[:, 0]]) if len(pairs) else np.zeros(0)
    hv = dist / (tb[pairs[:, 1]] - tb[pairs[:, 0]]) if len(pairs) else np.zeros(0)
    t0 = int(t_ns[0])
    # lateral acceleration minus the modelled centripetal part (for the stride rate)
    sway = lat - curvature * trk.direction * speed ** 2
    for j, (k0, k1) in enumerate(pairs):
        i0, i1 = np.searchsorted(t, [tb[k0], tb[k1]])
        i1 = max(i1, i0 + 1)
        sl = slice(i0, i1)
        cols["half_lap"].append(j + 1)
        cols["lap"].append(j // 2 + 1)
        cols["bout"].append(int(b.bout[k0]))
        cols["t_start_ns"].append(t0 + int(round(tb[k0] * 1e9)))
        cols["t_end_ns"].append(t0 + int(round(tb[k1] * 1e9)))
        cols["duration_s"].append(float(tb[k1] - tb[k0]))
        cols["distance_m"].append(float(dist[j]))
        cols["speed_mps"].append(float(hv[j]))
        v = speed[sl]
        cols["kalman_speed_mean_mps"].append(float(np.mean(v)))
        cols["kalman_speed_sd_mps"].append(float(np.std(v)))
        cols["kalman_speed_min_mps"].append(float(np.min(v)))
        cols["kalman_speed_max_mps"].append(float(np.max(v)))
        cols["speed_sd_mps"].append(float(np.sqrt(np.mean(np.maximum(variance[sl], 0)))))
        cols["peak_lateral_accel_mps2"].append(float(np.max(lowpass(lat[sl], rate_hz, 5.0))) if i1 - i0 > 16
                                               else float(np.max(lat[sl])))
        r, pch = np.degrees(rpy[sl, 0]), np.degrees(rpy[sl, 1])
        cols["roll_range_deg"].append(float(np.ptp(r)))
        cols["pitch_range_deg"].append(float(np.ptp(pch)))
        cols["roll_mean_deg"].append(float(np.mean(r)))
        cols["pitch_mean_deg"].append(float(np.mean(pch)))
        fs = _stride_rate(sway[sl], rate_hz)
        cols["stride_rate_hz"].append(fs)
        cols["stroke_rate_spm"].append(2 * 60 * fs)
        cols["start_position_m"].append(float(trk.from_start(s_origin[i0])))
        cols["start_source"].append(str(b.source[k0]))
        cols["end_source"].append(str(b.source[k1]))
    return cols


def _empty_result(t_ns, q1, bias, flags, aw1, lat1, b, track, rate, passes, messages, v_int) -> LapsResult:
    n = len(t_ns)
    table: dict[str, list] = {k: [] for k in HALF_LAP_UNITS}
    z = np.zeros(n)
    return LapsResult(t_ns=t_ns, table=table, speed=z.copy(), speed_variance=np.full(n, np.nan),
                      track_position=np.full(n, np.nan), distance=np.full(n, np.nan), forward_accel=z.copy(),
                      half_lap=np.zeros(n, np.int32), orientation=q1, orientation_first=q1, rpy=Q.to_rpy(q1),
                      gyro_bias=bias, flags=flags, accel_world=aw1, lateral_accel=lat1, speed_integrated=v_int,
                      boundaries=b, track=track, rate_hz=rate, passes=passes, messages=messages)


# ------------------------------------------------------------------------------ comparison
COMPARE_UNITS = {
    "half_lap": "half-lap number", "phase": "fraction of the half lap's distance (0..1)",
    "time_s": "s since the half lap's start", "distance_m": "m since the half lap's start",
    "track_position_m": "m from the start line", "speed_mps": "m/s (Kalman)",
    "accel_lateral_mps2": "m/s^2 world frame, towards the curve centre",
    "accel_forward_mps2": "m/s^2 world frame, along the track", "accel_up_mps2": "m/s^2 world frame, gravity-free",
    "roll_deg": "deg", "pitch_deg": "deg",
    "gyro_x_rad_s": "rad/s sensor frame", "gyro_y_rad_s": "rad/s", "gyro_z_rad_s": "rad/s",
}


def pick_compare(table, which=None):
    """The two half laps to compare: ``which`` (two 1-based numbers) or the fastest and the
    slowest — of the flying half laps (a standing-start half lap is left out of the default
    choice when there are at least two others, since it is slow for another reason).

    ``table``: the half-lap columns it reads (``half_lap``, ``speed_mps``, ``start_source``),
    as a dict (a windowed run's rows, the report's table) or a :class:`LapsResult`."""
    table = table.table if isinstance(table, LapsResult) else table
    hl = np.asarray(table["half_lap"])
    if len(hl) == 0:
        raise DegenerateInput("no half laps to compare: the session has no skating")
    if which:
        a, c = (int(x) for x in which)
        for x in (a, c):
            if x not in hl:
                raise InputError(f"--compare: there is no half lap {x} (the session has half laps 1-{hl.max()})")
        return a, c
    v = np.asarray(table["speed_mps"], dtype=float)
    flying = np.asarray(table["start_source"]) != "start"
    if flying.sum() >= 2:
        hl, v = hl[flying], v[flying]
    return int(hl[np.argmax(v)]), int(hl[np.argmin(v)])


def compare_traces(result: LapsResult, gyro, which=None, points=500) -> dict[str, np.ndarray]:
    """Head-motion traces of two half laps aligned on distance (thesis §5.3.4, Figure 5.13):
    a dict of equal-length columns (:data:`COMPARE_UNITS`), ``points`` rows per half lap."""
    sel = pick_compare(result.table, which)
    t = (result.t_ns - result.t_ns[0]) / 1e9
    cols: dict[str, list] = {k: [] for k in COMPARE_UNITS}
    rpy = np.degrees(result.rpy)
    for h in sel:
        j = list(result.table["half_lap"]).index(h)
        ts = (result.table["t_start_ns"][j] - result.t_ns[0]) / 1e9
        te = (result.table["t_end_ns"][j] - result.t_ns[0]) / 1e9
        i0, i1 = np.searchsorted(t, [ts, te])
        sl = slice(i0, max(i1, i0 + 2))
        d = result.distance[sl] - np.interp(ts, t, result.distance)
        d = np.maximum.accumulate(d)
        dist_total = result.track.half_lap_m
        ph = np.linspace(0, 1, points)
        dq = ph * dist_total
        # interpolate on distance (monotone), fall back to time where the distance stalls
        tq = np.interp(dq, d, t[sl]) if d[-1] > d[0] else np.linspace(ts, te, points)

        def at(x, tq=tq):
            return np.interp(tq, t, x)
        aw = result.accel_world
        # forward = along the direction of travel: tangent from the lateral/forward split
        fwd = result.forward_accel
        cols["half_lap"].append(np.full(points, h))
        cols["phase"].append(ph)
        cols["time_s"].append(tq - ts)
        cols["distance_m"].append(dq)
        cols["track_position_m"].append(np.mod(result.table["start_position_m"][j] + dq, result.track.length_m))
        cols["speed_mps"].append(at(result.speed))
        cols["accel_lateral_mps2"].append(at(result.lateral_accel))
        cols["accel_forward_mps2"].append(at(fwd))
        cols["accel_up_mps2"].append(at(aw[:, 2]))
        cols["roll_deg"].append(at(rpy[:, 0]))
        cols["pitch_deg"].append(at(rpy[:, 1]))
        g = np.asarray(gyro)
        cols["gyro_x_rad_s"].append(at(g[:, 0]))
        cols["gyro_y_rad_s"].append(at(g[:, 1]))
        cols["gyro_z_rad_s"].append(at(g[:, 2]))
    return {k: np.concatenate(v) for k, v in cols.items()}
