"""Skating speed: per half lap from the boundary times, and continuous from a Kalman filter.

Per half lap (thesis §5.3.3, Figure 5.10)::

    v_k = (L / 2) / (t_{k+1} - t_k)          L the lap length, t_k the curve-exit times

Continuous speed (thesis §5.3.3, Figure 5.12; the filter of §2.3.3 eqs. 9-10 and Figure 2.4
with the state of eq. 26 / Appendix B "modified for the speed of speed skaters"): where the
orientation filter of Appendix B keeps ``[angle, gyro bias]`` per axis and predicts with the
gyroscope, this one keeps the distance travelled, the speed and the forward accelerometer
bias, and predicts with the forward (along-track) world-frame acceleration ``u = a_fwd``::

    x = [d, v, b]^T                                   m, m/s, m/s^2
    x_{k+1} = A x_k + B u_k + w_k                     (eq. 9)
    A = [[1, dt, -dt^2/2], [0, 1, -dt], [0, 0, 1]],   B = [dt^2/2, dt, 0]^T

(the thesis's ``theta_k = theta_{k-1} + (omega - bias) dt`` of eq. 25, one integration
higher). ``Q`` is the exact discretisation of white acceleration noise (spectral density
``accel_noise``, which also covers head sway relative to the body and the orientation's
error) plus a bias random walk.

Measurements (eq. 10): the thesis fused the *average* speed of a half lap as if it were the
instantaneous speed; that is only right when the speed is constant. Here the same
information enters exactly: at every half-lap boundary ``t_k`` the distance state is
measured, ``d(t_k) = k L / 2`` (H = [1, 0, 0]), with a standard deviation of
``v * boundary_sd_s`` (the timing jitter of a detected minimum). Two consecutive distance
fixes constrain the mean speed between them to ``v_k`` and leave the shape of ``v(t)``
inside the half lap to the accelerometer. When the skater stands still (no rotation and
the accelerometer at 1 g) the speed is measured as zero (H = [0, 1, 0]).

The entry of each curve (the yaw rate rising through half its median, so the timing is
that of the head's turning) is a second, looser distance fix: ``d = k L/2 - pi r``.

By default the filter (``filterpy.kalman.KalmanFilter.batch_filter``) runs forward and is
then smoothed backwards (Rauch-Tung-Striebel, with the control input that filterpy's own
``rts_smoother`` leaves out): a half lap's average is known only at its
end, so a recorded session is best served acausally; ``causal=True`` gives the forward
filter alone (what a live display could show). The filter steps at ``rate_hz`` (5 Hz by
default; the forward acceleration is averaged over each step exactly, by a cumulative sum)
plus one step at every distance fix, and the result is interpolated back to the samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon.errors import DegenerateInput
from headmon.params import check, param


@dataclass(frozen=True)
class SpeedParams:
    """Kalman tuning. Units in the names."""

    rate_hz: float = 5.0             # filter step rate (plus one step at every distance fix)
    # (m/s^2)^2/Hz: white noise on the forward acceleration input (the filter's own default;
    # ``headmon laps`` uses LapsParams.speed, which sets its own)
    accel_noise: float = 0.05
    bias_noise: float = 1e-4         # (m/s^2)^2/s: random walk of the forward-acceleration bias
    bias_sd0: float = 0.5            # m/s^2: prior sd of that bias
    speed_sd0: float = 3.0           # m/s: prior sd of the speed at the start (0 prior mean)
    boundary_sd_s: float = 0.08      # s: timing sd of one detected half-lap boundary
    entry_sd_s: float = 0.25         # s: timing sd of a curve entry (0: do not use entries)
    still_speed_sd: float = 0.05     # m/s: sd of the zero-speed measurement while standing still
    causal: bool = param(False, "Forward Kalman filter only (no backward smoothing), as a live display would "
                               "show. Default: smoothed.")

    def __post_init__(self):
        check(self)


def half_lap_speeds(t_bound_s, half_lap_m):
    """Mean speed (m/s) of each half lap between consecutive boundary times (s)."""
    t = np.asarray(t_bound_s, dtype=float)
    if len(t) < 2:
        return np.zeros(0)
    return half_lap_m / np.diff(t)


@dataclass
class SpeedEstimate:
    """Per-sample Kalman output: ``speed`` (m/s), ``variance`` ((m/s)^2), ``distance`` (m,
    along the track since the first boundary; negative before it), ``distance_variance``
    (m^2), ``bias`` (m/s^2)."""

    speed: np.ndarray
    variance: np.ndarray
    distance: np.ndarray
    distance_variance: np.ndarray
    bias: np.ndarray


def _cumint(t, a):
    """Cumulative trapezoid integral of ``a`` over ``t`` (same length, starts at 0)."""
    out = np.zeros(len(t))
    if len(t) > 1:
        out[1:] = np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))
    return out


def distance_fixes(t_bound_s, d_bound_m, bout, entry_t_s, curve_m,
                   params: SpeedParams = SpeedParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The filter's distance measurements from detected boundaries (and curve entries).

    Boundary ``i`` is at distance ``d_bound_m[i]`` (``k L/2`` for curve exits, counted within
    a bout); the entry of the curve that ends at it at ``d_bound_m[i] - pi r`` (a half lap is
    a straight then a curve). Returns ``(t_s, d_m, sd_m, reset_t_s)``: ``reset_t_s`` are the
    starts of later skating bouts, where the distance is released (the distance between
    bouts is unknown).
    """
    tb = np.asarray(t_bound_s, dtype=float)
    db = np.asarray(d_bound_m, dtype=float)
    k = len(tb)
    if k == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0)
    bout = np.asarray(bout)
    # local speed at each boundary for the sd in metres
    v = np.full(k, 8.0)
    if k >= 2:
        hv = np.diff(db) / np.maximum(np.diff(tb), 1e-3)
        same = bout[1:] == bout[:-1]
        hv = np.where(same, hv, np.nan)
        left = np.concatenate([[np.nan], hv])
        right = np.concatenate([hv, [np.nan]])
        v = np.where(np.isfinite(left) & np.isfinite(right), 0.5 * (left + right),
                     np.where(np.isfinite(left), left, np.where(np.isfinite(right), right, v)))
    ft, fd, fs = [tb], [db], [np.maximum(v, 1.0) * params.boundary_sd_s]
    if entry_t_s is not None and params.entry_sd_s > 0:
        te = np.asarray(entry_t_s, dtype=float)
        prev = np.concatenate([[-np.inf], tb[:-1]])
        first = np.concatenate([[True], bout[1:] != bout[:-1]])
        ok = np.isfinite(te) & (te < tb) & ((te > prev) | first)
        ft.append(te[ok])
        fd.append(db[ok] - curve_m)
        fs.append(np.maximum(v[ok], 1.0) * params.entry_sd_s)
    fix_t, fix_d, fix_sd = np.concatenate(ft), np.concatenate(fd), np.concatenate(fs)
    o = np.argsort(fix_t, kind="stable")
    resets = tb[np.concatenate([[False], bout[1:] != bout[:-1]])]
    # a reset releases the distance just before the bout's first fix (its curve entry)
    if len(resets) and entry_t_s is not None:
        te = np.asarray(entry_t_s, dtype=float)
        first_idx = np.flatnonzero(np.concatenate([[False], bout[1:] != bout[:-1]]))
        resets = np.where(np.isfinite(te[first_idx]) & (te[first_idx] < tb[first_idx]), te[first_idx], tb[first_idx])
    return fix_t[o], fix_d[o], fix_sd[o], resets


def kalman_speed(t_s, a_fwd, fix_t_s, fix_d_m, fix_sd_m, still=None, reset_t_s=(),
                 params: SpeedParams = SpeedParams()) -> SpeedEstimate:
    """Continuous speed from forward acceleration and distance fixes (:func:`distance_fixes`).

    ``t_s`` (N,) s, increasing; ``a_fwd`` (N,) m/s^2 forward world-frame (gravity-free)
    acceleration; ``fix_t_s``, ``fix_d_m``, ``fix_sd_m`` (K,) distance measurements (time,
    distance along the track, sd); ``still`` (N,) bool, samples where the skater stands
    still (zero-speed updates); ``reset_t_s`` times where the distance is released.
    """
    from filterpy.kalman import KalmanFilter

    t = np.asarray(t_s, dtype=float)
    a = np.nan_to_num(np.asarray(a_fwd, dtype=float))
    n = len(t)
    if n < 2:
        raise DegenerateInput("speed filter: fewer than two samples")
    p = params
    ft = np.asarray(fix_t_s, dtype=float)
    keep = (ft >= t[0]) & (ft <= t[-1])
    ft, fd, fsd = ft[keep], np.asarray(fix_d_m, float)[keep], np.asarray(fix_sd_m, float)[keep]
    rt = np.asarray(reset_t_s, dtype=float)
    # time grid: uniform steps plus the fix instants (a reset gets its own step just before)
    grid = np.arange(t[0], t[-1], 1.0 / p.rate_hz)
    grid = np.unique(np.concatenate([grid, ft, rt - 1e-3, [t[-1]]]))
    grid = grid[(grid >= t[0]) & (grid <= t[-1])]
    m = len(grid)
    A_int = _cumint(t, a)
    Ag = np.interp(grid, t, A_int)
    dts = np.diff(grid, prepend=grid[0])
    u = np.zeros(m)
    ok = dts > 0
    u[ok] = np.diff(Ag, prepend=Ag[0])[ok] / dts[ok]
    zs: list[np.ndarray | None] = [None] * m   # per grid step: measurement (None: prediction only)
    Hs: list[np.ndarray | None] = [None] * m
    Rs: list[np.ndarray | None] = [None] * m
    Hd = np.array([[1.0, 0.0, 0.0]])
    Hv = np.array([[0.0, 1.0, 0.0]])
    if still is not None:
        st = np.asarray(still, bool)
        js = np.clip(np.searchsorted(t, grid), 0, n - 1)
        Rv = np.array([[p.still_speed_sd ** 2]])
        for k in np.flatnonzero(st[js]):
            zs[k], Hs[k], Rs[k] = np.array([[0.0]]), Hv, Rv
    kf_idx = np.searchsorted(grid, ft)
    for k, d, sd in zip(kf_idx, fd, fsd):
        zs[k], Hs[k], Rs[k] = np.array([[d]]), Hd, np.array([[sd ** 2]])
    dt = dts
    Fs = np.zeros((m, 3, 3))
    Fs[:, 0, 0] = Fs[:, 1, 1] = Fs[:, 2, 2] = 1
    Fs[:, 0, 1] = dt
    Fs[:, 0, 2] = -dt * dt / 2
    Fs[:, 1, 2] = -dt
    Bs = np.zeros((m, 3, 1))
    Bs[:, 0, 0] = dt * dt / 2
    Bs[:, 1, 0] = dt
    qa, qb = p.accel_noise, p.bias_noise
    Qs = np.zeros((m, 3, 3))
    Qs[:, 0, 0] = qa * dt ** 3 / 3 + qb * dt ** 5 / 20
    Qs[:, 0, 1] = Qs[:, 1, 0] = qa * dt ** 2 / 2
    Qs[:, 1, 1] = qa * dt + qb * dt ** 3 / 3
    Qs[:, 2, 2] = qb * dt
    for r in np.searchsorted(grid, rt - 1e-3):
        if r < m:
            Qs[r, 0, 0] += 1e8
    kf = KalmanFilter(dim_x=3, dim_z=1, dim_u=1)
    # prior: the distance before the first fix is unknown (that fix sets it)
    kf.x = np.zeros((3, 1))
    kf.P = np.diag([1e8, p.speed_sd0 ** 2, p.bias_sd0 ** 2])
    us = [np.array([[ui]]) for ui in u]
    Fl, Ql = list(Fs), list(Qs)
    means, covs, means_p, covs_p = kf.batch_filter(zs, Fs=Fl, Qs=Ql, Hs=Hs, Rs=Rs, Bs=list(Bs), us=us)
    if not p.causal:
        means, covs, _, _ = _rts(means, covs, means_p, covs_p, Fs)
    means = means.reshape(m, 3)
    return SpeedEstimate(
        speed=np.interp(t, grid, means[:, 1]),
        variance=np.interp(t, grid, covs[:, 1, 1]),
        distance=np.interp(t, grid, means[:, 0]),
        distance_variance=np.interp(t, grid, covs[:, 0, 0]),
        bias=np.interp(t, grid, means[:, 2]),
    )


def _rts(means, covs, means_p, covs_p, Fs):
    """Rauch-Tung-Striebel smoother using the filter's own predictions (``means_p``,
    ``covs_p`` of :meth:`filterpy.kalman.KalmanFilter.batch_filter`, which include the
    control input ``B u``; filterpy's ``rts_smoother`` recomputes them without it, which is
    wrong here where the input is the acceleration). Gains are computed in one batch."""
    n = len(means)
    x = means.reshape(n, 3).copy()
    P = covs.copy()
    xp = means_p.reshape(n, 3)
    if n < 2:
        return x, P, None, None
    # K_k = P_k F_{k+1}^T Pp_{k+1}^-1 for all k at once
    PFt = np.einsum("kij,klj->kil", covs[:-1], Fs[1:])
    K = np.linalg.solve(np.transpose(covs_p[1:], (0, 2, 1)), np.transpose(PFt, (0, 2, 1)))
    K = np.transpose(K, (0, 2, 1))
    Pp = covs_p[1:]
    for k in range(n - 2, -1, -1):
        Kk = K[k]
        x[k] += Kk @ (x[k + 1] - xp[k + 1])
        P[k] += Kk @ (P[k + 1] - Pp[k]) @ Kk.T
    return x, P, None, None


def integrate_speed(t_s, a_fwd, v0=0.0):
    """Speed from integrating the forward acceleration alone (the baseline the thesis warns
    about, §5.3.3: 25 mg of error grows to 3.6 m/s in 15 s)."""
    t = np.asarray(t_s, dtype=float)
    return v0 + _cumint(t, np.nan_to_num(np.asarray(a_fwd, dtype=float)))
