"""Half-lap detection: one boundary per curve exit (thesis §5.3.1, Figure 5.6).

The thesis finds the half-lap boundaries from the lateral head acceleration: at the curve
exits (the red lines of its Figure 5.4) the centripetal acceleration of the curve vanishes,
the skater straightens the head and transfers the weight to the outside of the track, and the
lateral acceleration has its minimum. A bare search for minima finds one per stroke as well,
and noise, a standing start, a cool-down or a look over the shoulder add more; so boundaries
are only looked for where a curve ends, and curves are found from the turning of the head:

1. Curves. The world-frame yaw rate (gyroscope rotated to ENU by the first-pass
   orientation, z component) is low-passed (``turn_cutoff_hz``); on a track of radius ``r`` a
   skater at speed ``v`` turns at ``v / r`` in the curves and hardly at all on the straights.
   A curve is a run with yaw rate above ``min_speed_mps / r`` (runs closer than
   ``merge_s`` merged) whose heading change is half a turn (``pi``, accepted within
   ``heading_tol``) and whose median lateral acceleration reaches ``centripetal_frac`` of
   ``omega^2 r`` (moving on the curve, the head accelerates towards its centre at
   ``v^2 / r = omega^2 r``; a turn on the spot, as walkers make at the end of a corridor,
   turns as much with almost none). The skating direction (counter-clockwise normally) is
   the sign of the turning. A pirouette, a look around while standing or a wobble fail the
   heading test; so does the partial curve of a cool-down glide.
2. Yaw exit. Where the yaw rate falls through half of the curve's median rate (linear
   interpolation between samples, so sub-sample timing).
3. Boundary (``event``):

   - ``"lateral_exit"`` (default): where the lateral acceleration (low-passed at
     ``lateral_cutoff_hz``, below the stroke rate) falls through half of its median over the
     curve, within -1.0/+1.5 s of the yaw exit (the crossing nearest to it). This is the same signal as the thesis's and
     the same place (the end of the centripetal acceleration), but the middle of the falling
     edge is a sharper time mark than the minimum after it: on the simulator's sessions
     (``headmon.simulate`` skate, 5 seeds, 40 exits) it lies +0.02 s (sd 0.04 s) from the
     true exits, the yaw exit -0.14 s (sd 0.03 s; the head turns outward as the skater
     drifts wide), and the minimum 0.5-0.8 s late and sometimes lost among stroke wobbles
     of the same depth. A constant offset cancels in the half-lap durations; scatter does not.
   - ``"lateral_min"``: the thesis's minimum, in a window around the yaw exit
     (``window_before`` of the curve's duration before it, ``window_after`` of the expected
     straight's duration after), with parabolic sub-sample refinement; when no minimum
     stands out (less than ``min_depth_frac`` of the curve's lateral acceleration below the
     level after it) the yaw exit is used.
   - ``"yaw_exit"``: step 2's crossing; ``"heading"``: where the heading has turned by pi
     since the previous boundary.

   Boundaries found by the fallback say so in ``source``.
4. Period. The expected half-lap period (median of the intervals with half a turn between)
   rejects extras: a boundary closer than ``min_period_frac`` of it to the previous one with
   less than half a turn between is dropped; a gap with about ``2 pi`` (or more) of heading
   change and a matching duration is a missed curve, filled where the heading has turned by
   ``pi`` (``source="filled"``). Intervals too long for skating (``max_period_frac`` of the
   period), without half a turn, or whose mean speed ``(L/2) / duration`` differs by more
   than ``speed_tol`` from the speed at which the head turned in the curve (``omega r``; a
   cool-down glide that ends in a curve) separate skating bouts: no half lap spans them.

The radius of the curves the head moved on, ``lateral / omega^2`` (median over the curves),
is reported (``curve_radius_m``): it tells a wrong ``--track`` (which the timing alone
cannot, as every oval's half lap is about 6.5-7.5 curve radii long).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from headmon.params import check, param

EVENTS = ("lateral_exit", "lateral_min", "yaw_exit", "heading")


@dataclass(frozen=True)
class DetectParams:
    """Half-lap detector tuning. Units in the names; fractions are dimensionless."""

    event: str = param("lateral_exit", "Half-lap boundary: middle of the lateral-acceleration drop at the curve "
                       "exit, the thesis's minimum after it, the yaw-rate drop, or pi of heading.",
                       choices=EVENTS)
    turn_cutoff_hz: float = 0.4        # low-pass of the world yaw rate
    lateral_cutoff_hz: float = 0.6     # low-pass of the lateral acceleration (below the stroke rate)
    min_speed_mps: float = param(2.0, "Slowest skating that counts (sets the curve detector's yaw-rate "
                                 "threshold).", unit="m/s", range={"above": 0}, option="--min-speed")
    merge_s: float = 1.0               # yaw-rate runs closer than this are one curve
    heading_tol: float = 0.45          # accepted curve heading change: pi * (1 +- heading_tol)
    window_before: float = 0.35        # of the curve duration, before the exit crossing
    window_after: float = 0.35         # of the expected straight duration, after it
    min_depth_frac: float = 0.05       # a minimum must lie this fraction of the curve's lateral accel below it
    min_period_frac: float = 0.55      # intervals shorter than this x the period are extras
    max_period_frac: float = 1.8       # intervals longer than this x the period end a skating bout
    speed_tol: float = 0.35            # half-lap mean speed vs curve speed (omega r): allowed relative mismatch
    centripetal_frac: float = 0.4      # a curve's lateral acceleration must reach this x omega^2 r

    def __post_init__(self):
        check(self)


@dataclass
class HalfLapBoundaries:
    """Detected boundaries. ``t_s`` (K,) boundary times (s, on the input's time axis),
    ``index`` (K,) nearest sample, ``source`` (K,) how each was found ("lateral_exit",
    "lateral_min", "yaw_exit", "heading", "filled"; "start" is added by
    :func:`headmon.laps.core.analyse` for a standing start), ``bout`` (K,) skating-bout number (half laps only join boundaries
    of the same bout), ``direction`` +1 counter-clockwise / -1 clockwise / 0 no skating,
    ``curves`` list of (i_start, i_end) sample ranges of the accepted curves,
    ``period_s`` the median half-lap period, ``yaw_rate`` the low-passed signed world yaw rate
    (rad/s, positive = in the skating direction), ``lateral`` the low-passed lateral
    acceleration (m/s^2, positive towards the inside of the curves), ``heading`` its
    cumulative integral (rad), ``entry_t_s`` (K,) the time the curve that ends at each
    boundary began (yaw rate rising through half its median; NaN for filled boundaries)."""

    t_s: np.ndarray
    index: np.ndarray
    source: np.ndarray
    bout: np.ndarray
    direction: int
    curves: list = field(default_factory=list)
    period_s: float = float("nan")
    yaw_rate: np.ndarray | None = None
    lateral: np.ndarray | None = None
    heading: np.ndarray | None = None
    rejected: int = 0
    entry_t_s: np.ndarray | None = None   # (K,) entry time of the curve each boundary ends (NaN: filled)
    d_m: np.ndarray | None = None         # (K,) distance of each boundary (m, 0 at the first exit; set by laps.core)
    speed_ratio: np.ndarray | None = None  # half-lap mean speed / curve speed (omega r) of the accepted intervals
    curve_radius_m: float = float("nan")  # radius of the curves the head moved on: median of lateral / omega^2

    def pairs(self):
        """(k, k+1) index pairs of consecutive boundaries that form a half lap."""
        if len(self.t_s) < 2:
            return np.zeros((0, 2), int)
        k = np.flatnonzero(self.bout[1:] == self.bout[:-1])
        return np.stack([k, k + 1], axis=1)


@lru_cache(maxsize=64)
def _butter(order, cutoff_hz, rate_hz):
    from scipy.signal import butter
    return butter(order, cutoff_hz, fs=rate_hz, output="sos")


def lowpass(x, rate_hz, cutoff_hz, order=2):
    """Zero-phase Butterworth low-pass along axis 0 (scipy ``sosfiltfilt``)."""
    from scipy.signal import sosfiltfilt

    x = np.asarray(x, dtype=float)
    if cutoff_hz >= rate_hz / 2 or len(x) < 16:
        return x.copy()
    sos = _butter(int(order), float(cutoff_hz), float(rate_hz))
    return sosfiltfilt(sos, x, axis=0, padlen=min(len(x) - 1, 3 * int(rate_hz / cutoff_hz)))


def _runs(mask):
    """(start, end_exclusive) of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _crossing_down(t, y, level, i0, i1, default="end", near=None):
    """Time of the last downward crossing of ``level`` by ``y`` in [i0, i1] (interpolated),
    or the one nearest to time ``near``; none: ``t[i1]`` (``default="end"``) or None."""
    seg = y[i0:i1 + 1]
    above = seg > level
    k = np.flatnonzero(above[:-1] & ~above[1:])
    if len(k) == 0:
        return t[min(i1, len(t) - 1)] if default == "end" else None
    if near is not None:
        k = k[[int(np.argmin(np.abs(t[i0 + k] - near)))]]
    j = i0 + k[-1]
    y0, y1 = y[j], y[j + 1]
    f = (y0 - level) / (y0 - y1) if y0 != y1 else 0.0
    return t[j] + f * (t[j + 1] - t[j])


def _parabolic_min(t, y, j):
    if 0 < j < len(y) - 1:
        a, b, c = y[j - 1], y[j], y[j + 1]
        den = a - 2 * b + c
        if den > 0:
            off = 0.5 * (a - c) / den
            return t[j] + np.clip(off, -1, 1) * (t[j + 1] - t[j - 1]) / 2
    return t[j]


@dataclass(frozen=True)
class _Signals:
    """The detector's signals: time ``t`` (s), the low-passed world yaw rate ``w`` and lateral
    acceleration ``lat``, signed so that the skating direction is positive, and the heading
    (cumulative integral of ``w``, rad)."""

    t: np.ndarray
    w: np.ndarray
    lat: np.ndarray
    heading: np.ndarray
    rate_hz: float


def _empty_boundaries(**kw) -> HalfLapBoundaries:
    """No boundaries (``kw``: the signals and counts there are)."""
    return HalfLapBoundaries(np.zeros(0), np.zeros(0, np.int64), np.zeros(0, "U12"), np.zeros(0, np.int64), 0, **kw)


def detect_half_laps(t_s, lateral, yaw_rate, rate_hz, radius_m, straight_m,
                     params: DetectParams = DetectParams(), gaps_s=()) -> HalfLapBoundaries:
    """Find the half-lap boundaries of a skating session (see the module docs).

    ``t_s`` (N,) s; ``lateral`` (N,) m/s^2 lateral head acceleration, world frame, gravity
    free, positive to the left of the head's heading; ``yaw_rate`` (N,) rad/s world z rate;
    ``radius_m`` and ``straight_m`` the track's curve radius and straight length;
    ``gaps_s`` (start, end) times of gaps in the data (filled by interpolation): a curve that
    touches one may have turned there at its own rate, so its heading test allows for that.
    """
    p = params
    t = np.asarray(t_s, dtype=float)
    n = len(t)
    if n < int(4 * rate_hz):
        return _empty_boundaries(period_s=float("nan"))
    w = lowpass(np.nan_to_num(yaw_rate), rate_hz, p.turn_cutoff_hz)
    thr = p.min_speed_mps / radius_m
    fast = np.abs(w) > thr
    if not fast.any():
        return _empty_boundaries(period_s=float("nan"), yaw_rate=w)
    direction = 1 if np.sum(w[fast]) >= 0 else -1
    w = w * direction
    lat = lowpass(np.nan_to_num(lateral), rate_hz, p.lateral_cutoff_hz) * direction
    dt = np.diff(t, prepend=t[0])
    s = _Signals(t, w, lat, np.cumsum(w * dt), float(rate_hz))
    # 1. curves
    starts, ends = _turning_runs(t, w > thr, p.merge_s)
    curves = [(int(a), int(b)) for a, b in zip(starts, ends) if _is_curve(s, a, b, p, radius_m, gaps_s)]
    if not curves:
        return _empty_boundaries(yaw_rate=w, lateral=lat, heading=s.heading, rejected=len(starts))
    # 2./3. one candidate per curve (and the curve's entry, a second distance fix)
    cand = [_candidate(s, curves, ci, p, radius_m, straight_m) for ci in range(len(curves))]
    cand_t = np.array([c[0] for c in cand])
    cand_psi = np.interp(cand_t, t, s.heading)
    # 4. period: bouts, extras, fills
    period = _period(cand_t, cand_psi, p)
    seq = _sequence(s, cand, cand_psi, period, p, straight_m + np.pi * radius_m)
    bt = np.array(seq.t, dtype=float)
    bsrc = seq.source
    if p.event == "heading" and len(bt) > 1:
        _heading_boundaries(s, bt, seq.bout)
        bsrc = ["heading"] * len(bt)
    idx = np.clip(np.searchsorted(t, bt), 0, n - 1)
    radius_est = float(np.median([np.median(lat[a:b]) / np.median(w[a:b]) ** 2 for a, b in curves]))
    same = np.diff(np.array(seq.bout)) == 0 if len(seq.bout) > 1 else np.zeros(0, bool)
    if same.any():
        period = float(np.median(np.diff(bt)[same]))
    return HalfLapBoundaries(bt, idx.astype(np.int64), np.array(bsrc, dtype="U12"), np.array(seq.bout, np.int64),
                             direction, curves=curves, period_s=period, yaw_rate=w, lateral=lat, heading=s.heading,
                             rejected=len(starts) - len(curves) + seq.rejected,
                             entry_t_s=np.array(seq.entry, dtype=float),
                             speed_ratio=np.array(seq.ratios, dtype=float), curve_radius_m=radius_est)


def _turning_runs(t, turning, merge_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the runs of ``turning`` samples, runs closer than ``merge_s`` merged."""
    n = len(t)
    s0, s1 = _runs(turning)
    if len(s0) <= 1:
        return s0, s1
    gap = t[np.minimum(s0[1:], n - 1)] - t[s1[:-1] - 1]
    keep = np.concatenate([[True], gap > merge_s])
    return s0[keep], np.concatenate([s1[:-1][keep[1:]], [s1[-1]]])


def _is_curve(s: _Signals, a: int, b: int, p: DetectParams, radius_m: float, gaps_s) -> bool:
    """Step 1's tests of a turning run [a, b): half a turn of heading (allowing for turning a
    gap in the data hid) and a centripetal lateral acceleration."""
    t, w = s.t, s.w
    dpsi = s.heading[b - 1] - (s.heading[a - 1] if a > 0 else 0.0)
    wmed = float(np.median(w[a:b]))
    allowance = 0.0
    for g0, g1 in gaps_s:  # turning the data could not show: the gap at the curve's rate
        ov = min(g1, t[b - 1] + 1.0) - max(g0, t[a] - 1.0)
        if ov > 0:
            allowance += ov * wmed
    if not (np.pi * (1 - p.heading_tol) - allowance <= dpsi <= np.pi * (1 + p.heading_tol)):
        return False
    # on a curve of radius r the head accelerates sideways at omega^2 r (= v^2 / r);
    # a turn on the spot (walking, standing) turns as much with almost none
    return not np.median(s.lat[a:b]) < p.centripetal_frac * wmed * wmed * radius_m


def _candidate(s: _Signals, curves, ci: int, p: DetectParams, radius_m: float,
               straight_m: float) -> tuple[float, str, float, float]:
    """Steps 2-3 for curve ``ci``: (boundary time, source, curve entry time, curve speed omega r)."""
    t, w = s.t, s.w
    n = len(t)
    a, b = curves[ci]
    wmed = float(np.median(w[a:b]))
    t_exit = _crossing_down(t, w, 0.5 * wmed, a, min(n - 1, b + int(2 * s.rate_hz)))
    t_entry = _crossing_up(t, w, 0.5 * wmed, max(0, a - int(2 * s.rate_hz)), b)
    next_start = curves[ci + 1][0] if ci + 1 < len(curves) else None
    tc, src = t_exit, "yaw_exit"
    plateau = float(np.median(s.lat[a:b]))
    if p.event == "lateral_exit" and plateau > 0:
        tl = _lateral_exit(s, t_exit, plateau, next_start)
        if tl is not None:
            tc, src = tl, "lateral_exit"
    elif p.event == "lateral_min":
        v_est = max(wmed * radius_m, p.min_speed_mps)
        tm = _lateral_min(s, t_exit, t[b - 1] - t[a], straight_m, v_est, plateau, next_start, p)
        if tm is not None:
            tc, src = tm, "lateral_min"
    return tc, src, t_entry, wmed * radius_m


def _lateral_exit(s: _Signals, t_exit, plateau: float, next_start: int | None) -> float | None:
    """``"lateral_exit"``: the lateral acceleration falling through half its curve median,
    the crossing nearest the yaw exit within -1.0/+1.5 s (not past the next curve's start); None: none."""
    t, n = s.t, len(s.t)
    lo = max(0, int(np.searchsorted(t, t_exit - 1.0)))
    hi = min(n - 1, int(np.searchsorted(t, t_exit + 1.5)))
    if next_start is not None:
        hi = min(hi, next_start)
    return _crossing_down(t, s.lat, 0.5 * plateau, lo, hi, default=None, near=t_exit)


def _lateral_min(s: _Signals, t_exit, dur_curve, straight_m: float, v_est: float, plateau: float,
                 next_start: int | None, p: DetectParams) -> float | None:
    """``"lateral_min"``: the thesis's minimum of the lateral acceleration in the window around
    the yaw exit (``window_before`` of the curve's duration before it, ``window_after`` of the
    straight's at ``v_est`` after), parabolically refined; None when it is at the window's edge
    or does not stand out by ``min_depth_frac`` of the plateau."""
    t, lat, n = s.t, s.lat, len(s.t)
    lo = t_exit - p.window_before * dur_curve
    hi = t_exit + p.window_after * straight_m / v_est
    if next_start is not None:
        hi = min(hi, t[next_start])
    i0, i1 = np.searchsorted(t, [lo, hi])
    i1 = min(i1, n - 1)
    if i1 - i0 < 3:
        return None
    j = i0 + int(np.argmin(lat[i0:i1]))
    after = float(np.median(lat[j:i1])) if i1 > j else lat[j]
    edge = j in (i0, i1 - 1)
    if not edge and plateau > 0 and after - lat[j] >= p.min_depth_frac * plateau:
        return _parabolic_min(t, lat, j)
    return None


def _period(cand_t, cand_psi, p: DetectParams) -> float:
    """The expected half-lap period: median of the intervals with half a turn between (else of all)."""
    iv = np.diff(cand_t)
    ok_iv = np.abs(np.diff(cand_psi) - np.pi) <= p.heading_tol * np.pi
    return float(np.median(iv[ok_iv])) if ok_iv.any() else (float(np.median(iv)) if len(iv) else float("nan"))


@dataclass
class _Sequence:
    """The boundaries in order (time, source, curve entry, bout), the accepted intervals'
    speed ratios and the extras dropped."""

    t: list = field(default_factory=list)
    source: list = field(default_factory=list)
    entry: list = field(default_factory=list)
    bout: list = field(default_factory=list)
    ratios: list = field(default_factory=list)
    rejected: int = 0

    def add(self, t, source, entry, bout) -> None:
        self.t.append(t)
        self.source.append(source)
        self.entry.append(entry)
        self.bout.append(bout)


def _sequence(s: _Signals, cand, cand_psi, period: float, p: DetectParams, half_lap_m: float) -> _Sequence:
    """Step 4: the candidates against the period: extras dropped, missed curves filled, bouts
    split where an interval is too long, lacks half a turn or does not match the curve speed."""
    t, heading = s.t, s.heading
    seq = _Sequence()
    seq.add(cand[0][0], cand[0][1], cand[0][2], 0)
    for k in range(1, len(cand)):
        tk, src, entry, v_curve = cand[k]
        gap = tk - seq.t[-1]
        nturn = int(np.round((cand_psi[k] - np.interp(seq.t[-1], t, heading)) / np.pi))
        if gap < p.min_period_frac * period and nturn < 1:
            seq.rejected += 1
            continue
        if nturn >= 2 and gap <= (nturn + 0.8) * period:
            # missed curve(s): fill where the heading has turned by pi each time
            psi0 = np.interp(seq.t[-1], t, heading)
            for j in range(1, nturn):
                seq.add(_time_at_heading(t, heading, psi0 + j * np.pi, seq.t[-1]), "filled", np.nan, seq.bout[-1])
            new_bout = False
        else:
            # the half lap's mean speed must match the speed at which the head turned in its
            # curve (v = omega r): a cool-down glide into a curve, or a wrong --track, fails
            ratio = (half_lap_m / gap) / max(v_curve, 1e-6)
            consistent = abs(ratio - 1) <= p.speed_tol
            seq.ratios.append(ratio)
            new_bout = (gap > p.max_period_frac * period) or nturn != 1 or not consistent
        seq.add(tk, src, entry, seq.bout[-1] + 1 if new_bout else seq.bout[-1])
    return seq


def _heading_boundaries(s: _Signals, bt, bout) -> None:
    """``"heading"``: each boundary (in place) where the heading has turned by pi since the
    previous one of its bout."""
    for k in range(1, len(bt)):
        if bout[k] == bout[k - 1]:
            bt[k] = _time_at_heading(s.t, s.heading, np.interp(bt[k - 1], s.t, s.heading) + np.pi, bt[k - 1])


def _crossing_up(t, y, level, i0, i1):
    """Time of the first upward crossing of ``level`` by ``y`` in [i0, i1] (interpolated)."""
    seg = y[i0:i1 + 1]
    above = seg > level
    k = np.flatnonzero(~above[:-1] & above[1:])
    if len(k) == 0:
        return t[i0]
    j = i0 + k[0]
    y0, y1 = y[j], y[j + 1]
    f = (level - y0) / (y1 - y0) if y0 != y1 else 0.0
    return t[j] + f * (t[j + 1] - t[j])


def _time_at_heading(t, heading, target, t_after):
    """First time after ``t_after`` at which the cumulative heading reaches ``target``."""
    i0 = int(np.searchsorted(t, t_after))
    seg = heading[i0:]
    k = np.flatnonzero(seg >= target)
    if len(k) == 0:
        return float(t[-1])
    j = i0 + k[0]
    if j == 0:
        return float(t[0])
    h0, h1 = heading[j - 1], heading[j]
    f = (target - h0) / (h1 - h0) if h1 != h0 else 0.0
    return float(t[j - 1] + f * (t[j] - t[j - 1]))
