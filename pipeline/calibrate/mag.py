"""Magnetometer calibration (thesis §4.1.3): hard/soft-iron ellipsoid fit, the heading check,
and the thesis's own fit against the gyroscope's heading (:func:`mag_gyro_fit`).

Hard iron (a constant field of the board: the bias) and soft iron (a field induced in nearby
metal, proportional to the Earth's: a 3x3 distortion) turn the sphere that an ideal
magnetometer traces while the device turns into an ellipsoid. :func:`mag_fit` fits the
quadric ``x^T A x + 2 b^T x + k = 0`` to the raw readings (algebraic total least squares on
the readings thinned to one per 0.5 uT cell, so held poses count once), refines it by
Gauss-Newton on the readings' distances to it, and returns ``matrix = F A'^(1/2)`` and
``bias = c = -A^-1 b`` (``A' = A / (c^T A c - k)``, ``F`` the field strength), so calibrated
readings lie on a sphere of radius ``F``. That needs field
directions that span 3-D: turns about several axes or still poses in many orientations
(headmon.simulate's ``multi-pose`` calibration part, or several sessions fitted together).

The thesis turned the device only about its z axis (130 deg start, 300 deg clockwise, 600
deg counter-clockwise, 300 deg clockwise back). Such readings lie in a plane: the ellipsoid is
not determined, only the ellipse in that plane; the offset and gain along the rotation axis
cannot be told from the vertical component of the Earth's field. :func:`mag_fit` sees this
(the spread of the readings along their least-spread direction), fits the 2-D ellipse in the
plane (hard and soft iron there, area-preserving), keeps the rotation axis exactly as the
previous (or the nominal) calibration has it, warns, and records it in the calibration
(``observed: "plane"``, ``unobservable_axis``). That is enough for heading while the device
stays near that plane, but it does not correct the field norm.

The thesis checked the result by comparing the heading from the magnetometer (eqs. 13-16,
tilt-compensated with the accelerometer) with the heading from the calibrated gyroscope
(:func:`heading_check`). Eqs. 13-16 are implemented in vector form by :func:`compass_heading`:
with ``u`` the accelerometer's up direction, ``e = m x u`` (east) and ``n = u x e`` (north) in the
sensor frame, the compass heading of the x axis is ``atan2(e_x, n_x)`` — the same quantity as
eq. 15/16's ``90 - atan(M'x/M'y)`` / ``270 - atan(...)``, without the quadrant cases (and for
the FLU axes headmon uses; the printed eq. 14 pairs My and Mz with the same angle, which the
vector form avoids).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from headmon import quat
from headmon.calibrate.model import SensorCalibration
from headmon.calibrate.static import check_saturation
from headmon.errors import DegenerateInput, HeadmonWarning


def compass_heading(accel, mag) -> np.ndarray:
    """Compass heading (deg, clockwise from magnetic north, [0, 360)) of the sensor x axis.

    accel: (N, 3) specific force (reads +g up at rest), mag: (N, 3); the thesis's eqs. 13-16.
    """
    a = np.asarray(accel, float)
    m = np.asarray(mag, float)
    u = a / np.linalg.norm(a, axis=-1, keepdims=True)
    e = np.cross(m, u)
    e /= np.linalg.norm(e, axis=-1, keepdims=True)
    n = np.cross(u, e)
    return np.degrees(np.arctan2(e[..., 0], n[..., 0])) % 360.0


def wrap_deg(x):
    return (np.asarray(x, float) + 180.0) % 360.0 - 180.0


def _thin(x, cell=0.5):
    """One mean reading per occupied ``cell``-sized (uT) grid cell: long still periods (a pose
    held for seconds, thousands of readings at one point) would otherwise dominate the
    algebraic fit and bias it by their noise; thinning weights the field directions evenly."""
    k = np.floor(x / cell).astype(np.int64)
    _, inv, cnt = np.unique(k, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    out = np.empty((len(cnt), x.shape[1]))
    for j in range(x.shape[1]):
        out[:, j] = np.bincount(inv, weights=x[:, j], minlength=len(cnt)) / cnt
    return out


def _quadric(D, where, what):
    """Algebraic quadric fit: the unit vector v minimising |D v| (D built from readings scaled
    to unit RMS radius). The constant term is free, so the fit does not depend on
    where the data's mean lies (a "= 1" normalisation breaks down when the mean of unevenly
    covered readings lies near the surface)."""
    w, V = np.linalg.eigh(D.T @ D)
    v = V[:, 0]
    if not np.all(np.isfinite(v)):
        raise DegenerateInput(f"{where}: the magnetometer {what} fit failed (non-finite values)")
    return v


def _ellipsoid(m, where="session"):
    """(An, c) with ``(x - c)^T An (x - c) = 1`` fitted to (N, 3) readings (best centred and thinned)."""
    s = float(np.sqrt(np.mean(np.sum(m ** 2, axis=1)))) or 1.0
    x = m / s
    D = np.column_stack([x[:, 0] ** 2, x[:, 1] ** 2, x[:, 2] ** 2, 2 * x[:, 0] * x[:, 1], 2 * x[:, 0] * x[:, 2],
                         2 * x[:, 1] * x[:, 2], 2 * x[:, 0], 2 * x[:, 1], 2 * x[:, 2], np.ones(len(x))])
    v = _quadric(D, where, "ellipsoid")
    A = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]]) / s ** 2
    return _normalise(A, v[6:9] / s, v[9], where, "ellipsoid")


def _ellipse(p, where="session"):
    """(A2n, c2) with ``(x - c2)^T A2n (x - c2) = 1`` fitted to (N, 2) points."""
    p = _thin(p)
    s = float(np.sqrt(np.mean(np.sum(p ** 2, axis=1)))) or 1.0
    x = p / s
    D = np.column_stack([x[:, 0] ** 2, x[:, 1] ** 2, 2 * x[:, 0] * x[:, 1], 2 * x[:, 0], 2 * x[:, 1],
                         np.ones(len(x))])
    v = _quadric(D, where, "ellipse")
    A = np.array([[v[0], v[2]], [v[2], v[1]]]) / s ** 2
    return _normalise(A, v[3:5] / s, v[5], where, "ellipse")


def _normalise(A, b, k, where, what):
    """``x^T A x + 2 b^T x + k = 0`` -> (An, c): ``(x - c)^T An (x - c) = 1``, An positive definite."""
    try:
        c = -np.linalg.solve(A, b)
    except np.linalg.LinAlgError as e:
        raise DegenerateInput(f"{where}: the magnetometer {what} fit failed ({e})") from e
    r = c @ A @ c - k
    if r == 0 or not np.isfinite(r):
        raise DegenerateInput(f"{where}: the magnetometer {what} fit failed (degenerate quadric)")
    An = A / r
    if np.any(np.linalg.eigvalsh(An) <= 0):
        hint = ("turn the device through a full circle" if what == "ellipse" else
                "disturbed field or too little rotation; turn the device about several axes away from metal")
        raise DegenerateInput(f"{where}: the magnetometer readings do not trace an {what} ({hint})")
    return An, c


def _sqrtm_spd(A):
    w, V = np.linalg.eigh(A)
    return (V * np.sqrt(w)) @ V.T


_SYM = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def _unpack(v):
    W = np.empty((3, 3))
    for (j, k), x in zip(_SYM, v[:6]):
        W[j, k] = W[k, j] = x
    return W, v[6:]


def _distances(xs, v):
    """Approximate orthogonal distances (uT) of readings to the ellipsoid ``|W (x - c)| = 1``:
    ``(|y| - 1) / |W n|``, ``y = W (x - c)``, ``n = y / |y|`` (first order in the residual)."""
    W, c = _unpack(v)
    y = (xs - c) @ W.T
    ny = np.linalg.norm(y, axis=1)
    g = np.linalg.norm((y / ny[:, None]) @ W, axis=1)
    return (ny - 1.0) / g


def _sphere_residuals(xs, c, W):
    """Distances and their Jacobian (forward differences) in (W's 6 entries, c)."""
    v = np.concatenate([[W[j, k] for j, k in _SYM], c])
    r = _distances(xs, v)
    J = np.empty((len(r), 9))
    for i in range(9):
        h = 1e-6 * max(abs(v[i]), 1e-3 * np.max(np.abs(v[:6])) if i < 6 else 1e-3)
        dv = v.copy()
        dv[i] += h
        J[:, i] = (_distances(xs, dv) - r) / h
    return r, J


def _refine(x, c, W, max_rows=200_000, iters=20):
    """Gauss-Newton (Levenberg-damped) refinement of the algebraic ellipsoid on the readings'
    distances to it (:func:`_distances`): the algebraic fit is biased by noise when the readings cover
    only part of the sphere (tens of uT on a cap), this is not. Returns (c, W, cov_c): the
    centre's covariance (uT^2) with the offset/shape correlation included, from at most
    ``max_rows`` evenly spaced rows (scaled to all of them)."""
    step = max(1, len(x) // max_rows)
    xs = x[::step]
    r, J = _sphere_residuals(xs, c, W)
    cost = float(r @ r)
    lam = 1e-6
    for _ in range(iters):
        H = J.T @ J
        g = J.T @ r
        try:
            delta = -np.linalg.solve(H + lam * np.diag(np.diag(H)), g)
        except np.linalg.LinAlgError:
            break
        W2 = W.copy()
        for (j, k), v in zip(_SYM, delta[:6]):
            W2[j, k] += v
            if j != k:
                W2[k, j] += v
        c2 = c + delta[6:]
        r2, J2 = _sphere_residuals(xs, c2, W2)
        cost2 = float(r2 @ r2)
        if np.isfinite(cost2) and cost2 < cost:
            done = cost - cost2 < 1e-10 * cost
            c, W, r, J, cost = c2, W2, r2, J2, cost2
            lam = max(lam / 10, 1e-12)
            if done:
                break
        else:
            lam *= 10
            if lam > 1e6:
                break
    try:
        cov = np.linalg.inv(J.T @ J)[6:, 6:] * float(np.mean(r ** 2)) * step
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.inf)
    return c, W, cov


def _unobservable_axis(normal, snap_deg=15.0):
    """The direction a planar session cannot calibrate: the sensor axis nearest the plane's
    normal when within ``snap_deg`` of it (a device turned flat on a table: z), else the normal."""
    k = int(np.argmax(np.abs(normal)))
    if np.abs(normal[k]) >= np.cos(np.radians(snap_deg)):
        u = np.zeros(3)
        u[k] = 1.0
        return u, "xyz"[k]
    return normal / np.linalg.norm(normal), None


@dataclass(frozen=True)
class _MagFit:
    """What one of mag_fit's fits (planar or 3-D) found: the calibration ``M``, ``bias``, its
    residuals, its part of the fit quality record and its ``extra``."""

    M: np.ndarray
    bias: np.ndarray
    residuals: dict
    quality: dict
    extra: dict


def mag_fit(mag, *, field_uT=None, full_scale=None, planar_ratio=0.15, max_centre_sd_uT=1.0, prior=None,
            up=None, where="session") -> SensorCalibration:
    """Hard- and soft-iron fit of raw magnetometer readings (N, 3) uT taken while turning.

    The readings' spread along their principal directions decides what can be fitted:

    - 3-D (the field directions span a sphere: turns about several axes, still poses in many
      orientations, e.g. headmon.simulate's multi-pose part, or several sessions together):
      the full ellipsoid, hard iron and symmetric soft iron, scaled so the calibrated field norm
      is ``field_uT`` (the local field, e.g. from a geomagnetic model), or without it the
      ellipsoid's own mean radius (then the absolute scale is that of the nominal
      sensitivities: the geometric mean of the three axes' gain errors remains).
    - planar (spread along the thinnest direction below ``planar_ratio`` of the widest: one
      rotation axis, the thesis's §4.1.3 session): only the ellipse in the rotation plane is
      observable. The fit corrects hard and soft iron in that plane, area-preserving (the
      in-plane scale stays that of ``prior``), and leaves the unobservable axis (the sensor
      axis nearest the plane normal, or the normal itself) exactly as ``prior`` has it: offset
      and gain along it, and its coupling to the plane. ``prior``: a previous magnetometer
      :class:`SensorCalibration`, or None for the nominal one (identity, zero offset). The
      result says so in ``extra`` (``observed``, ``unobservable_axis``, ``unobservable_kept``)
      and a :class:`HeadmonWarning` is issued; it never invents the vertical offset (which
      would remove the vertical component of the Earth's field from every reading).

    up: (3,) the sensor-frame up direction during a planar session (mean calibrated
    accelerometer), used when the rotation axis is within 10 deg of it: the in-plane hard iron
    is then freed of the vertical field's leakage into the plane (see the code).
    The 3-D fit is algebraic (free constant term) on the readings thinned to one per 0.5 uT cell
    (held poses count once), then refined by Gauss-Newton on the distances to the ellipsoid;
    the hard iron's 1-sd uncertainty is reported (``hard_iron_sd_uT``) and warned about above
    ``max_centre_sd_uT`` (too little of the sphere covered).
    """
    m = np.asarray(mag, float)
    m = m[np.all(np.isfinite(m), axis=1)]
    if len(m) < 50:
        raise DegenerateInput(f"{where}: {len(m)} magnetometer readings; the fit needs at least 50, taken while "
                              "turning the device")
    check_saturation(m, full_scale, "magnetometer", where)
    mt, c0, spread, V = _coverage(m, where)
    quality = {"samples": int(len(m)), "thinned_readings": int(len(mt)), "thin_cell_uT": 0.5,
               "spread_uT": spread[::-1].tolist(),
               "thinnest_direction": V[:, 0].tolist()}
    if spread[0] < planar_ratio * spread[2]:
        fit = _planar_fit(m, spread, prior=prior, up=up, field_uT=field_uT, where=where)
    else:
        fit = _ellipsoid_fit(m, mt, c0, field_uT=field_uT, max_centre_sd_uT=max_centre_sd_uT, where=where)
    quality.update(fit.quality)
    quality["condition_number"] = float(np.linalg.cond(fit.M))
    return SensorCalibration("mag", "mag", fit.M, fit.bias, residuals=fit.residuals, fit_quality=quality,
                             extra=fit.extra)


def _coverage(m: np.ndarray, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Coverage of field directions: the readings thinned (a held pose counts once), their
    centroid, their spread (uT, ascending) along their principal directions ``V`` (columns);
    :class:`DegenerateInput` when they barely change."""
    mt = _thin(m)
    c0 = mt.mean(axis=0)
    s, V = np.linalg.eigh(np.cov((mt - c0).T)) if len(mt) > 3 else (np.zeros(3), np.eye(3))
    spread = np.sqrt(np.maximum(s, 0))
    if spread[2] < 1e-3 or spread[1] < 0.05 * spread[2] or spread[2] < 1.0:
        raise DegenerateInput(f"{where}: the magnetometer readings barely change (spread {np.round(spread, 2).tolist()} "
                              "uT along their principal directions); turn the device through a full circle, "
                              "ideally about several axes")
    return mt, c0, spread, V


def _kept_words(prior) -> str:
    """What a planar fit keeps along the unobservable axis, in words."""
    return ("nominal (offset 0 uT, gain 1, no cross-coupling)" if prior is None else
            f"the previous magnetometer calibration ({prior.method}, {prior.date or 'undated'})")


def _planar_fit(m: np.ndarray, spread: np.ndarray, *, prior, up, field_uT, where: str) -> _MagFit:
    """The planar case of :func:`mag_fit`: the ellipse in the rotation plane, area-preserving,
    the unobservable axis kept from ``prior``; warns (stacklevel: mag_fit's caller)."""
    M0 = np.eye(3) if prior is None else np.asarray(prior.matrix, float)
    b0 = np.zeros(3) if prior is None else np.asarray(prior.bias, float)
    y = (m - b0) @ M0.T                          # readings through the prior calibration
    cy = y.mean(axis=0)
    _, Vy = np.linalg.eigh(np.cov((y - cy).T))
    u, axis_name = _unobservable_axis(Vy[:, 0])
    # orthonormal basis E (3, 2) of the plane perpendicular to u; readings projected along u
    E = np.linalg.svd(np.eye(3) - np.outer(u, u))[0][:, :2]
    p = (y - cy) @ E
    A2n, c2 = _ellipse(p, where)
    W2 = _sqrtm_spd(A2n)                         # maps the ellipse to the unit circle
    K = W2 / np.sqrt(np.linalg.det(W2))          # ... to the circle of the same area
    C = E @ K @ E.T + np.outer(u, u)             # identity along u
    c3 = E @ (E.T @ cy + c2) + u * (u @ cy)      # centre of the traced circle (3-D)
    d, leak = _in_plane_centre(c3, E, u, Vy[:, 0], up)
    M = C @ M0
    bias = b0 + np.linalg.solve(M0, d)
    cal = (m - bias) @ M.T
    r = np.linalg.norm(cal @ E, axis=1)
    nrm = np.linalg.norm(cal, axis=1)
    ax_txt = f"the sensor {axis_name} axis" if axis_name else f"the direction {np.round(u, 3).tolist()}"
    kept = _kept_words(prior)
    quality = {"vertical_field_leakage_removed_uT": leak if leak is not None else (
                   "not corrected (no up direction given, or the rotation axis is not vertical)"),
               "fit": "planar ellipse", "plane_normal": Vy[:, 0].tolist(),
               "unobservable": f"offset and gain along {ax_txt}: kept from {kept}"}
    extra = {"observed": "plane", "unobservable_axis": axis_name or u.tolist(), "unobservable_kept": kept}
    if prior is not None and "field_uT" in prior.extra:
        extra["field_uT"] = prior.extra["field_uT"]
    residuals = {"unit": "uT", "in_plane_radius_mean": float(r.mean()),
                 "in_plane_radius_rms_error": float(np.sqrt(np.mean((r - r.mean()) ** 2))),
                 "field_norm_mean": float(nrm.mean()), "field_norm_std": float(nrm.std())}
    if field_uT is not None:
        residuals["field_norm_error_vs_field_uT"] = float(nrm.mean() - field_uT)
    warnings.warn(
        f"{where}: the magnetometer turned about one axis only (spread {spread[0]:.2f} uT across the rotation "
        f"plane vs {spread[2]:.1f} uT in it): fitted hard and soft iron in that plane only; the offset and gain "
        f"along {ax_txt} are not observable and are kept from {kept}, so the field norm is not corrected. "
        "For a full calibration also fit a session that turns the device about several axes (e.g. "
        "`headmon calibrate fit --method mag poses.mcap turn.mcap`)", HeadmonWarning, stacklevel=3)
    return _MagFit(M, bias, residuals, quality, extra)


def _in_plane_centre(c3: np.ndarray, E: np.ndarray, u: np.ndarray, normal: np.ndarray,
                     up) -> tuple[np.ndarray, float | None]:
    """The in-plane part of the traced circle's centre ``c3`` (none along ``u``), and the
    vertical field's leakage removed from it (uT; None when not removed)."""
    d = E @ (E.T @ c3)
    if up is None:
        return d, None
    # the circle's centre is hard iron + the field along the rotation axis (for a turn
    # about the vertical: the field's vertical component along ``up``, the accelerometer's
    # up direction); remove that component's leakage into the plane (a table tilted by
    # a degree puts ~1 uT of it into x/y, 2-3 deg of heading at a 74 deg dip), its size
    # taken along u from the kept (prior) calibration
    a = np.asarray(up, float) / np.linalg.norm(up)
    a = a if a @ normal >= 0 else -a
    # written as "not within 10 deg" so that a NaN ``up`` (an accelerometer row missing) keeps
    # the centre uncorrected, as a comparison that is false on NaN would not
    if not abs(a @ normal) >= np.cos(np.radians(10.0)):
        return d, None
    a = a if a @ u >= 0 else -a
    bv = (u @ c3) / (u @ a)
    return E @ (E.T @ (c3 - bv * a)), float(np.linalg.norm(E.T @ (bv * a)))


def _ellipsoid_fit(m: np.ndarray, mt: np.ndarray, c0: np.ndarray, *, field_uT, max_centre_sd_uT: float,
                   where: str) -> _MagFit:
    """The 3-D case of :func:`mag_fit`: the ellipsoid (algebraic on the thinned readings ``mt``,
    refined by Gauss-Newton), scaled to ``field_uT`` or its mean radius; warns (stacklevel:
    mag_fit's caller) when the hard iron is uncertain."""
    An, c = _ellipsoid(mt - c0, where)
    c, W, cov = _refine(mt - c0, c, _sqrtm_spd(An))
    if np.any(np.linalg.eigvalsh(W) <= 0):
        raise DegenerateInput(f"{where}: the magnetometer readings do not trace an ellipsoid (disturbed field or "
                              "too little rotation); turn the device about several axes away from metal")
    An = W @ W
    ew, ev = np.linalg.eigh(cov)
    sd = float(np.sqrt(max(ew[-1], 0.0))) if np.all(np.isfinite(ew)) else float("inf")
    W = _sqrtm_spd(An)
    F = float(field_uT) if field_uT is not None else float(np.linalg.det(An) ** (-1 / 6))
    M = F * W
    bias = c0 + c
    cal = (m - bias) @ M.T
    r = np.linalg.norm(cal, axis=1)
    quality = {"hard_iron_sd_uT": sd, "hard_iron_sd_direction": ev[:, -1].tolist(),
               "fit": "ellipsoid", "scale_from": "field_uT" if field_uT is not None else
               "the ellipsoid's mean radius (nominal sensitivities; give field_uT for the absolute scale)"}
    residuals = {"unit": "uT", "radius_rms_error": float(np.sqrt(np.mean((r - F) ** 2))), "radius_uT": F,
                 "field_norm_mean": float(r.mean()), "field_norm_std": float(r.std())}
    if sd > max_centre_sd_uT:
        warnings.warn(f"{where}: the magnetometer readings cover too little of the sphere: the hard iron along "
                      f"{np.round(ev[:, -1], 2).tolist()} is determined only to +-{sd:.1f} uT (1 sd); turn the "
                      "device about more axes (or hold still poses in more orientations)", HeadmonWarning,
                      stacklevel=3)
    return _MagFit(M, bias, residuals, quality, {"observed": "3-D", "field_uT": F})


def gyro_heading(accel, gyro, fs_hz, heading0_deg) -> np.ndarray:
    """Compass heading (deg) of the x axis from integrating calibrated gyro (N, 3) rad/s.

    The start orientation is the accelerometer's tilt at the first sample with compass
    heading ``heading0_deg`` (the thesis used a handheld compass: 130 deg).
    """
    a0 = np.asarray(accel, float)[:20].mean(axis=0)
    u = a0 / np.linalg.norm(a0)
    # sensor-to-ENU start orientation: rotate the up vector onto z, then set the heading
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(u, z)
    s = float(np.linalg.norm(axis))
    q_tilt = quat.from_axis_angle(axis / s, np.arcsin(min(1.0, s))) if s > 1e-9 else np.array([1.0, 0, 0, 0])
    if np.dot(u, z) < 0 and s <= 1e-9:
        q_tilt = np.array([0.0, 1.0, 0.0, 0.0])
    x_w = quat.rotate(q_tilt, np.array([1.0, 0, 0]))
    yaw_now = np.arctan2(x_w[1], x_w[0])
    yaw_want = np.radians(90.0 - heading0_deg)     # compass (cw from north) -> ENU yaw (ccw from east)
    q0 = quat.mul(quat.from_axis_angle(z, yaw_want - yaw_now), q_tilt)
    q = quat.integrate_gyro(q0, np.asarray(gyro, float), 1.0 / fs_hz)[:-1]
    x_w = quat.rotate(q, np.array([1.0, 0, 0]))
    return (90.0 - np.degrees(np.arctan2(x_w[:, 1], x_w[:, 0]))) % 360.0


def level_run(accel, fs_hz, gyro=None, max_tilt_deg=30.0, min_s=10.0):
    """(start, stop) of the near-level stretch (z axis within ``max_tilt_deg`` of vertical, 1 s
    moving mean of the accelerometer, at least ``min_s``) that turns furthest about z (range of
    the integrated z rate; the longest stretch without ``gyro``), or None."""
    from headmon.calibrate.static import runs
    from headmon.stillness import moving_mean

    a = moving_mean(np.asarray(accel, float), max(1, int(fs_hz)))
    cos = a[:, 2] / np.linalg.norm(a, axis=1)
    cands = [r for r in runs(cos >= np.cos(np.radians(max_tilt_deg))) if r[1] - r[0] >= min_s * fs_hz]
    if not cands:
        return None
    if gyro is None:
        best = max(cands, key=lambda r: r[1] - r[0])
    else:
        gz = np.asarray(gyro, float)[:, 2]

        def turned(r):
            c = np.cumsum(gz[r[0]:r[1]])
            return c.max() - c.min()
        best = max(cands, key=turned)
    return int(best[0]), int(best[1])


def heading_check(accel_cal, gyro_cal, mag_raw, mag_cal, fs_hz, true_heading_deg=None, level_only=True) -> dict:
    """The thesis's check (Figure 4.5): magnetometer heading, raw and calibrated, vs the gyro's.

    The heading of the x axis is only defined while the device is near level, and the
    gyroscope heading drifts with time, so the check runs on the near-level stretch (z axis
    within 30 deg of vertical, at least 10 s) that turns furthest about z — the thesis's
    rotation on a table — unless ``level_only`` is False. The gyroscope heading starts at the calibrated magnetometer's
    heading of its first samples. Returns a dict of RMS and max differences in deg (and
    against ``true_heading_deg``, (N,) compass deg, when given — the simulator's truth).
    """
    n = len(mag_raw)
    a, b = 0, n
    if level_only:
        run = level_run(accel_cal, fs_hz, gyro_cal)
        if run is None:
            return {"skipped": "no near-level stretch of 10 s (z axis within 30 deg of vertical): the heading "
                               "check needs the device turned about its z axis on a table"}
        a, b = run
    accel_cal, gyro_cal, mag_raw, mag_cal = (np.asarray(x, float)[a:b] for x in (accel_cal, gyro_cal, mag_raw, mag_cal))
    if true_heading_deg is not None:
        true_heading_deg = np.asarray(true_heading_deg, float)[a:b]
    h_raw = compass_heading(accel_cal, mag_raw)
    h_cal = compass_heading(accel_cal, mag_cal)
    h0 = float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(h_cal[:20]))))) % 360)
    h_gyr = gyro_heading(accel_cal, gyro_cal, fs_hz, h0)
    # tilt compensation needs gravity alone: score only samples whose |accel| is within 1 % of its
    # median (a turntable's lever arm or a hand's jerk tilts the apparent vertical)
    an = np.linalg.norm(accel_cal, axis=1)
    ok = np.abs(an / np.median(an) - 1) <= 0.01
    out = {"samples": [a, b], "start_heading_deg": h0, "scored_fraction": float(ok.mean())}
    for name, h in (("raw", h_raw), ("calibrated", h_cal)):
        d = wrap_deg(h - h_gyr)[ok]
        out[f"{name}_vs_gyro_rms_deg"] = float(np.sqrt(np.mean(d ** 2)))
        out[f"{name}_vs_gyro_max_deg"] = float(np.max(np.abs(d)))
        if true_heading_deg is not None:
            t = wrap_deg(h - np.asarray(true_heading_deg, float))[ok]
            out[f"{name}_vs_truth_rms_deg"] = float(np.sqrt(np.mean(t ** 2)))
    turned = np.cumsum(wrap_deg(np.diff(h_gyr)))
    out["gyro_turned_deg"] = {"min": float(turned.min(initial=0)), "max": float(turned.max(initial=0))}
    return out


# ----------------------------------------------------------------------------- thesis §4.1.3

def level_turn_heading(accel_cal, gyro_cal, fs_hz, *, min_turn_deg=300.0):
    """The gyroscope's heading during a level turn about z: ``(start, stop, heading_deg)`` or None.

    The near-level stretch that turns furthest (:func:`level_run`), and the compass heading
    (deg, clockwise) of the x axis integrated from the calibrated gyroscope over it, starting
    at 0 (the start heading is unknown; :func:`mag_gyro_fit` finds it). None when there is no
    such stretch or it turns through less than ``min_turn_deg`` (the thesis's first turn: 300).
    """
    run = level_run(accel_cal, fs_hz, gyro_cal)
    if run is None:
        return None
    a, b = run
    h = gyro_heading(np.asarray(accel_cal, float)[a:b], np.asarray(gyro_cal, float)[a:b], fs_hz, 0.0)
    turned = np.degrees(np.unwrap(np.radians(h)))
    if turned.max() - turned.min() < min_turn_deg:
        return None
    return a, b, h


def _circle_lstsq(x, c, s, onehot):
    """Least squares of x (N, k) on per-session [cos, sin] columns and one shared constant:
    returns (coef (2 * n_sessions + 1, k), residual rows (N, k))."""
    D = np.column_stack([np.column_stack([c * w, s * w]) for w in onehot.T] + [np.ones(len(c))])
    coef, *_ = np.linalg.lstsq(D, x, rcond=None)
    return coef, x - D @ coef


def mag_gyro_fit(mag, heading_deg, *, session=None, up=None, prior=None, where="session") -> SensorCalibration:
    """The thesis's magnetometer calibration (§4.1.3): scale and offset per horizontal axis, by
    least squares against the heading integrated from the calibrated gyroscope.

    mag: (N, 3) raw readings, uT, taken while the device, near level (z up), turns about its z
    axis (the thesis: 300 deg clockwise, 600 counter-clockwise, 300 back); heading_deg: (N,)
    the gyroscope's compass heading of the x axis (deg, clockwise; any start, e.g.
    :func:`level_turn_heading`); session: (N,) labels when several turns are fitted together
    (each has its own, unknown, start heading); up: (3,) the sensor-frame up direction (mean
    calibrated accelerometer); prior: the magnetometer calibration to keep for z (or None:
    nominal).

    Model. With the device level and turned to compass heading ``psi``, the Earth's horizontal
    field H reads ``m_x = g_x cos(psi) + o_x`` and ``m_y = g_y sin(psi) + o_y`` (FLU axes); the
    gyro gives ``psi = psi0 + heading_deg`` up to the start heading ``psi0``. Written as
    ``m_x = a1 cos(h) + a2 sin(h) + o_x`` (and so for y) this is linear: one least-squares
    solve per axis (the thesis's eq. 5 relation, against a reference from the gyroscope
    instead of gravity), giving the amplitude ``g = |(a1, a2)|``, the offset ``o`` and the
    start heading per axis (the two agree unless the axes are skewed; a disagreement near 180
    deg means the gyroscope and the magnetometer turn opposite ways, an error).

    The result calibrates x and y as ``(m - o) * k / g`` per axis (no cross-coupling, as the
    thesis's model), with ``k`` the geometric mean of the two amplitudes read through
    ``prior`` (the horizontal field as the prior scales it: nominal or, after a full 3-D fit,
    that fit's field strength), and keeps z (offset, gain, coupling) exactly as ``prior``:
    a turn about z cannot observe it. ``up`` removes the vertical field's leakage into x and y
    when the table is not level (``bv * up_xy``, ``bv`` the field along up as read through
    ``prior``), which is the table's tilt, not the device's offset.
    Unlike :func:`mag_fit`'s ellipse, this uses the gyroscope as the reference, so it needs a
    calibrated gyroscope (a z gain error of 1 % bends a 600 deg turn by 6 deg), but not a
    full circle of evenly spread readings.
    """
    m, h, lab = _level_turn_readings(mag, heading_deg, session, where)
    onehot = np.eye(int(lab.max()) + 1)[lab]
    c, s = np.cos(h), np.sin(h)
    circ = _HeadingCircle.fit(m, c, s, onehot, where)
    M0 = np.eye(3) if prior is None else np.asarray(prior.matrix, float)
    b0 = np.zeros(3) if prior is None else np.asarray(prior.bias, float)
    y = (m - b0) @ M0.T                                     # readings through the prior calibration
    coef_p, _ = _circle_lstsq(y, c, s, onehot)
    ap = coef_p[:2 * circ.sessions].reshape(circ.sessions, 2, 3)
    k = float(np.sqrt(np.prod([circ.weights @ np.hypot(ap[:, 0, j], ap[:, 1, j]) for j in range(2)])))
    offset = circ.coef[-1].copy()
    leak = None
    if up is not None:
        u = np.asarray(up, float) / np.linalg.norm(up)
        if u[2] >= np.cos(np.radians(10.0)):
            bv = coef_p[-1, 2] / u[2]                      # the field along up, as read through the prior
            offset -= (circ.amp / k) * bv * u[:2]
            leak = float(np.linalg.norm(bv * u[:2]))
    M, bias = _per_axis_calibration(M0, b0, k / circ.amp, offset)
    cal = (m - bias) @ M.T
    psi0 = np.degrees(np.angle(np.exp(1j * np.radians(circ.psi0_x)) + np.exp(1j * np.radians(circ.psi0_y))))
    level_heading = np.degrees(np.arctan2(cal[:, 1], cal[:, 0]))
    hres = wrap_deg(level_heading - (psi0[lab] + np.degrees(h)))
    kept = _kept_words(prior)
    residuals = {"unit": "uT", "axis_rms_error_uT": np.sqrt(np.mean(circ.res ** 2, axis=0)).tolist(),
                 "heading_vs_gyro_rms_deg": float(np.sqrt(np.mean(hres ** 2))),
                 "heading_vs_gyro_max_deg": float(np.max(np.abs(hres))),
                 "horizontal_field_uT": k}
    quality = {"fit": "per-axis scale and offset against the gyro heading",
               "samples": int(len(m)), "sessions": int(circ.sessions),
               "amplitude_uT": circ.amp.tolist(), "offset_uT": offset.tolist(),
               "start_heading_deg": (psi0 % 360).tolist(), "axes_skew_deg": circ.skew.tolist(),
               "scale_from": "the horizontal field as read through the previous calibration" if prior is not None
               else "the nominal sensitivities (geometric mean of the two amplitudes)",
               "vertical_field_leakage_removed_uT": leak if leak is not None else
               "not corrected (no up direction given, or the device was not within 10 deg of level)",
               "unobservable": f"offset and gain along the sensor z axis: kept from {kept}"}
    extra = {"observed": "plane", "unobservable_axis": "z", "unobservable_kept": kept}
    if prior is not None and "field_uT" in prior.extra:
        extra["field_uT"] = prior.extra["field_uT"]
    quality["condition_number"] = float(np.linalg.cond(M))
    return SensorCalibration("mag", "mag-gyro", M, bias, residuals=residuals, fit_quality=quality, extra=extra)


def _level_turn_readings(mag, heading_deg, session, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The finite readings (N, 3), headings (rad) and session numbers (0, 1, ...) of
    :func:`mag_gyro_fit`; :class:`DegenerateInput` below 50."""
    m = np.asarray(mag, float)
    h = np.radians(np.asarray(heading_deg, float))
    lab = np.zeros(len(m), np.int64) if session is None else np.unique(np.asarray(session), return_inverse=True)[1]
    ok = np.all(np.isfinite(m), axis=1) & np.isfinite(h)
    m, h, lab = m[ok], h[ok], lab[ok]
    if m.shape[0] < 50:
        raise DegenerateInput(f"{where}: {m.shape[0]} magnetometer readings during a level turn; the mag-gyro fit "
                              "needs at least 50, taken while turning the device about its z axis on a table")
    return m, h, lab


@dataclass(frozen=True)
class _HeadingCircle:
    """The raw x and y readings against the gyro heading (mag_gyro_fit's model,
    ``m_x = a1 cos(h) + a2 sin(h) + o_x``): the least-squares coefficients and residuals, the
    session-weighted amplitude per axis, each session's start heading per axis and their skew."""

    coef: np.ndarray       # (2 * sessions + 1, 2): per session [cos, sin], then the offsets
    res: np.ndarray        # (N, 2) residuals
    sessions: int
    weights: np.ndarray    # (sessions,) each session's share of the readings
    amp: np.ndarray        # (2,) uT
    psi0_x: np.ndarray     # (sessions,) deg
    psi0_y: np.ndarray
    skew: np.ndarray       # (sessions,) psi0_y - psi0_x, deg

    @classmethod
    def fit(cls, m: np.ndarray, c: np.ndarray, s: np.ndarray, onehot: np.ndarray, where: str) -> _HeadingCircle:
        """The fit; :class:`DegenerateInput` when the readings do not follow the heading or turn the
        opposite way, a warning (stacklevel: mag_gyro_fit's caller) when x and y disagree."""
        coef, res = _circle_lstsq(m[:, :2], c, s, onehot)
        ns = onehot.shape[1]
        a = coef[:2 * ns].reshape(ns, 2, 2)                    # [session, (cos, sin), axis]
        w = onehot.sum(axis=0) / len(m)
        amp = np.array([w @ np.hypot(a[:, 0, j], a[:, 1, j]) for j in range(2)])
        if np.any(amp < 1.0):
            raise DegenerateInput(f"{where}: the horizontal magnetometer readings do not follow the gyroscope's "
                                  f"heading (amplitude {np.round(amp, 2).tolist()} uT); turn the device about its z "
                                  "axis, level, away from metal")
        psi0_x = np.degrees(np.arctan2(-a[:, 1, 0], a[:, 0, 0]))
        psi0_y = np.degrees(np.arctan2(a[:, 0, 1], a[:, 1, 1]))
        skew = wrap_deg(psi0_y - psi0_x)
        if np.any(np.abs(skew) > 90):
            raise DegenerateInput(f"{where}: the magnetometer's x and y turn the opposite way to the gyroscope's z "
                                  f"(start headings differ by {np.abs(skew).max():.0f} deg): a mirrored axis or a "
                                  "gyro of the wrong sign; check the sensor axes")
        if np.any(np.abs(skew) > 10):
            warnings.warn(f"{where}: the x and y magnetometer axes disagree on the start heading by "
                          f"{np.abs(skew).max():.1f} deg (strong soft iron or skewed axes), which the per-axis model "
                          "of the thesis cannot correct; `--method mag` with a multi-axis session fits the full "
                          "ellipsoid", HeadmonWarning, stacklevel=3)
        return cls(coef, res, ns, w, amp, psi0_x, psi0_y, skew)


def _per_axis_calibration(M0: np.ndarray, b0: np.ndarray, gain: np.ndarray,
                          offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The thesis's per-axis model: x and y calibrated as ``(m - offset) * gain`` (no
    cross-coupling), z keeping the prior's row ``M0[2]`` and its reading."""
    M = M0.copy()
    M[0] = [gain[0], 0.0, 0.0]
    M[1] = [0.0, gain[1], 0.0]
    bias = b0.copy()
    bias[:2] = offset
    # z keeps the prior's row: M0[2] . (m - bias) must equal M0[2] . (m - b0)
    bias[2] = b0[2] - (M0[2, 0] * (offset[0] - b0[0]) + M0[2, 1] * (offset[1] - b0[1])) / M0[2, 2]
    return M, bias
