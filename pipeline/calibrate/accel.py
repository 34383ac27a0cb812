"""Accelerometer (and Ferraris gyroscope) calibration from still poses.

- :func:`six_pose` — the thesis's least squares (§2.3.1, eqs. 3 and 5; §4.1.1): six still
  poses, each axis up and down, against the known gravity vectors, giving the 3x3
  gain/cross-talk matrix and the bias. The poses are found and named automatically.
- :func:`ferraris` — Ferraris, Grimaldi & Parvis (1995), "Procedure for effortless in-field
  calibration of three-axis rate gyros and accelerometers", as the imucal library computes
  it (same equations, same parameters: accel scale ``K_a``, misalignment ``R_a``, bias
  ``b_a``; gyro scale ``K_g``, misalignment ``R_g``, bias ``b_g`` and g-sensitivity
  ``K_ga``): six still poses plus one full rotation about each axis.
- :func:`multi_pose_accel` — calibration without equipment (Tedaldi, Pretto & Menegatti
  2014, "A robust and easy to implement method for IMU calibration without external
  equipments", ICRA): at least nine arbitrary still poses; the 9 parameters (3 scales, 3
  non-orthogonalities, 3 biases) make the calibrated gravity norm constant.

Inputs are (N, 3) arrays in SI units (m/s^2, rad/s) in the sensor frame FLU; the sample rate
is in Hz. Results are :class:`headmon.calibrate.model.SensorCalibration` objects whose
``residuals`` and ``fit_quality`` say how well the fit went.
"""
from __future__ import annotations

import numpy as np

from headmon.calibrate.model import SensorCalibration
from headmon.calibrate.static import (AXIS_NAMES, POSE_WORDS, SIX_POSES, StaticParams, StillPeriod,
                                      check_saturation, find_still_periods, identify_six_poses)
from headmon.errors import ConfigError, DegenerateInput
from headmon.quat import GRAVITY

FERRARIS_SECTIONS = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a", "x_rot", "y_rot", "z_rot")
_POSE_OF_SECTION = {"x_p": "+x", "x_a": "-x", "y_p": "+y", "y_a": "-y", "z_p": "+z", "z_a": "-z"}


def known_gravity(pose, gravity=GRAVITY):
    """The accelerometer reading (3,) of an ideal sensor in a pose ("+x" = x up)."""
    v = np.zeros(3)
    v[AXIS_NAMES.index(pose[1])] = gravity if pose[0] == "+" else -gravity
    return v


# ----------------------------------------------------------------------------- six-pose

def six_pose_from_means(means: dict, gravity=GRAVITY, counts=None, refine_norm=True) -> SensorCalibration:
    """Eq. (5) least squares from the mean reading (3,) of each of the six poses.

    ``means`` maps "+x", "-x", "+y", "-y", "+z", "-z" to the mean raw accel (m/s^2).
    Solves ``[A_x A_y A_z 1] B = [A_x1 A_y1 A_z1]`` (eq. 5) by eq. (3) (``numpy.linalg.lstsq``),
    each pose weighted equally, so ``matrix = B[:3].T`` (eq. 4's ACC) and the eq. (4) offset
    ``B[3]`` becomes ``bias = -matrix^-1 B[3]``.

    refine_norm: then re-estimate the three gains (row scales of the matrix) and the bias so
    that every pose's calibrated reading has norm ``gravity`` (6 equations, 6 unknowns). A
    pose levelled 0.2 deg off tilts gravity by 3.5 mg onto the other axes; eq. (5) takes that
    for cross-talk and bias (about 2-3 mg of bias error), while the norm does not change to
    first order, so the refined gains and bias are free of levelling errors. The cross-talk
    terms stay as eq. (5) gives them (six poses cannot tell them from levelling errors).
    """
    missing = [p for p in SIX_POSES if p not in means]
    if missing:
        raise DegenerateInput("six-pose calibration needs all six poses; missing: "
                              + ", ".join(f"{m} ({POSE_WORDS[m]})" for m in missing))
    X = np.array([np.append(means[p], 1.0) for p in SIX_POSES])
    Y = np.array([known_gravity(p, gravity) for p in SIX_POSES])
    cond = float(np.linalg.cond(X))
    if not np.isfinite(cond) or cond > 1e6:
        raise DegenerateInput(f"the six pose readings do not determine a calibration (condition number {cond:.3g}): "
                              "are the six poses really different?")
    B, *_ = np.linalg.lstsq(X, Y, rcond=None)
    M = B[:3].T
    offset = B[3]
    bias = -np.linalg.solve(M, offset)
    refined = None
    if refine_norm:
        M, bias, refined = _refine_norm(M, bias, np.array([means[p] for p in SIX_POSES]), gravity)
    cal = (X[:, :3] - bias) @ M.T
    res = cal - Y
    res_mg = res / GRAVITY * 1000
    sc = SensorCalibration(
        "accel", "six-pose", M, bias,
        residuals={"unit": "mg", "per_pose": {p: res_mg[i].tolist() for i, p in enumerate(SIX_POSES)},
                   "rms_mg": float(np.sqrt(np.mean(res_mg ** 2)))},
        fit_quality={"condition_number": cond, "poses": 6,
                     "samples_per_pose": dict(counts) if counts else None,
                     "raw_gravity_norm_mps2": {p: float(np.linalg.norm(means[p])) for p in SIX_POSES}},
        extra={"offset_eq4": offset.tolist(), "gravity_mps2": gravity,
               "refined": refined if refined is not None else "no (pure eq. 5)"})
    _check_plausible(sc, "six-pose")
    return sc


def _refine_norm(M0, b0, means, gravity):
    """Row scales ``d`` and bias ``b`` with ``|diag(d) M0 (a_i - b)| = g`` for every pose."""
    from scipy.optimize import least_squares

    def resid(p):
        c = (means - p[3:]) @ (np.diag(p[:3]) @ M0).T
        return np.linalg.norm(c, axis=1) / gravity - 1.0

    r = least_squares(resid, np.concatenate([np.ones(3), b0]), method="lm", xtol=1e-15, ftol=1e-15)
    d, b = r.x[:3], r.x[3:]
    return np.diag(d) @ M0, b, {"gain_change": (d - 1).tolist(), "bias_change_mg": ((b - b0) / GRAVITY * 1000).tolist()}


def six_pose(accel, fs_hz, gyro=None, *, params: StaticParams = StaticParams(), gravity=GRAVITY,
             full_scale=None, max_tilt_deg=20.0, refine_norm=True, where="session") -> SensorCalibration:
    """Six-pose accelerometer calibration (thesis §4.1.1) of one recording with the six poses.

    accel: (N, 3) raw m/s^2; gyro: (N, 3) rad/s or None (helps to find still periods);
    full_scale: (3,) accel full scale, m/s^2, to reject saturated poses.
    """
    periods = find_still_periods(accel, gyro, fs_hz, params)
    poses, notes = identify_six_poses(periods, max_tilt_deg, where)
    for p, sp in poses.items():
        check_saturation(np.asarray(accel)[sp.start:sp.stop], full_scale, f"accelerometer in pose {p}", where)
    sc = six_pose_from_means({p: sp.accel_mean for p, sp in poses.items()}, gravity,
                             counts={p: sp.n for p, sp in poses.items()}, refine_norm=refine_norm)
    sc.fit_quality["notes"] = notes
    sc.fit_quality["pose_samples"] = {p: [sp.start, sp.stop] for p, sp in poses.items()}
    sc.fit_quality["noise_std_mg"] = {p: (sp.accel_std / GRAVITY * 1000).tolist() for p, sp in poses.items()}
    return sc


def _check_plausible(sc: SensorCalibration, method):
    d = np.diag(sc.matrix)
    if np.any(d <= 0.5) or np.any(d >= 2.0):
        raise DegenerateInput(f"{method}: the fitted {sc.sensor} gains {np.round(d, 3).tolist()} are implausible "
                              "(a sensitivity off by more than a factor 2, or an axis reversed): check the poses")


# ----------------------------------------------------------------------------- Ferraris

def ferraris_from_regions(regions: dict, fs_hz, *, gravity=GRAVITY, rotation_deg=None,
                          rot_bias=None) -> tuple[dict, dict]:
    """Ferraris calibration from the nine sections (imucal's ``FerrarisCalibration.compute``).

    regions: {"x_p": (acc (n,3), gyr (n,3)), ..., "z_rot": (acc, gyr)} with acc and gyr in any
    consistent units (SI for headmon; imucal's example data is in counts).
    rotation_deg: the rotation angle of each ``*_rot`` section in the gyro's unit x s (e.g.
    -360 as imucal assumes: clockwise about the axis pointing up, for deg/s data; -2 pi for
    rad/s data); a scalar or one per axis. Required.
    rot_bias: {"x_rot": (3,), ...} optional: the raw gyro reading during each turn were the
    device not turning (measured still just before and after it), used instead of
    ``b_g + K_ga a`` for that turn. This follows a drifting bias (imucal uses one bias from the
    poses, recorded minutes earlier); without it the result is exactly imucal's.
    Returns ``(accel_params, gyro_params)``: dicts with K_a, R_a, b_a and K_g, R_g, K_ga, b_g as
    imucal defines them (raw = K R cal + b), plus the integrated angles.
    """
    missing = [s for s in FERRARIS_SECTIONS if s not in regions]
    if missing:
        raise DegenerateInput("Ferraris calibration needs the six poses and three rotations; missing: "
                              + ", ".join(missing))
    for s in FERRARIS_SECTIONS:
        if len(regions[s][0]) == 0:
            raise DegenerateInput(f"Ferraris section {s} is empty")
    acc = {s: np.asarray(regions[s][0], float) for s in FERRARIS_SECTIONS}
    gyr = {s: np.asarray(regions[s][1], float) for s in FERRARIS_SECTIONS}
    mean = {s: acc[s].mean(axis=0) for s in FERRARIS_SECTIONS}
    U_p = np.stack([mean["x_p"], mean["y_p"], mean["z_p"]], axis=1)
    U_n = np.stack([mean["x_a"], mean["y_a"], mean["z_a"]], axis=1)
    b_a = np.diag((U_p + U_n) / 2)                      # Ferraris eqs. 19-20
    U_d = U_p - U_n                                     # eq. 21
    K_a = np.diag(np.sqrt(np.diag(U_d @ U_d.T) / (4 * gravity ** 2)))   # eq. 23
    R_a = np.linalg.inv(K_a) @ U_d / (2 * gravity)     # eq. 22
    statics = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
    b_g = np.vstack([gyr[s] for s in statics]).mean(axis=0)
    G_p = np.stack([gyr["x_p"].mean(0), gyr["y_p"].mean(0), gyr["z_p"].mean(0)], axis=1)
    G_a = np.stack([gyr["x_a"].mean(0), gyr["y_a"].mean(0), gyr["z_a"].mean(0)], axis=1)
    K_ga = (G_p - G_a) / (2 * gravity)                  # eq. 9
    A = np.linalg.inv(R_a) @ np.linalg.inv(K_a)
    W = np.zeros((3, 3))
    for i, ax in enumerate(AXIS_NAMES):                 # eqs. 13-14: integrate the corrected rate
        if rot_bias is not None and rot_bias.get(f"{ax}_rot") is not None:
            g_cor = gyr[f"{ax}_rot"] - np.asarray(rot_bias[f"{ax}_rot"], float)
        else:
            a_cal = (acc[f"{ax}_rot"] - b_a) @ A.T
            g_cor = gyr[f"{ax}_rot"] - a_cal @ K_ga.T - b_g
        W[:, i] = g_cor.sum(axis=0) / fs_hz
    if rotation_deg is None:
        raise ConfigError("ferraris_from_regions needs rotation_deg (the angle in the gyro unit x s)")
    angles = np.broadcast_to(np.asarray(rotation_deg, dtype=float), (3,)).copy()
    M = W @ np.linalg.inv(np.diag(angles))              # eq. 15
    K_g = np.diag(np.sqrt(np.diag(M @ M.T)))            # eq. 12
    R_g = np.linalg.inv(K_g) @ M
    return ({"K_a": K_a, "R_a": R_a, "b_a": b_a},
            {"K_g": K_g, "R_g": R_g, "K_ga": K_ga, "b_g": b_g, "integrated": W})


def detect_ferraris_regions(accel, gyro, fs_hz, params: StaticParams = StaticParams(), *, max_tilt_deg=20.0,
                            turn_rad=2 * np.pi, turn_tolerance=0.2, where="session") -> tuple[dict, list]:
    """Find the six poses and the three full rotations of a Ferraris session automatically.

    Poses: the longest still period of each of the six axis-up/axis-down poses. Rotations: the
    movement between two consecutive still periods whose bias-corrected integrated rate is a
    turn (``turn_rad`` within ``turn_tolerance`` relative) about one axis (the other two axes
    below a quarter of it). Returns {section: (start, stop)} sample ranges in imucal's names.
    """
    accel = np.asarray(accel, float)
    gyro = np.asarray(gyro, float)
    periods = find_still_periods(accel, gyro, fs_hz, params)
    poses, notes = identify_six_poses(periods, max_tilt_deg, where)
    bias = np.vstack([gyro[p.start:p.stop] for p in periods]).mean(axis=0)
    best: dict[str, tuple[float, tuple[int, int]]] = {}    # turn section -> (|angle error|, its samples)
    for p, q in zip(periods[:-1], periods[1:]):
        theta = (gyro[p.stop:q.start] - bias).sum(axis=0) / fs_hz
        k = int(np.argmax(np.abs(theta)))
        main = abs(theta[k])
        others = np.delete(np.abs(theta), k)
        if abs(main - turn_rad) > turn_tolerance * turn_rad or np.any(others > 0.25 * main):
            continue
        err = abs(main - turn_rad)
        name = f"{AXIS_NAMES[k]}_rot"
        if name not in best or err < best[name][0]:
            best[name] = (err, (int(p.stop), int(q.start)))
    missing = [f"{a}_rot" for a in AXIS_NAMES if f"{a}_rot" not in best]
    if missing:
        raise DegenerateInput(
            f"{where}: Ferraris calibration needs one full turn about each axis between two still periods; "
            f"missing: {', '.join(missing)} (no movement between still periods integrates to "
            f"{np.degrees(turn_rad):.0f} deg +-{turn_tolerance:.0%} about that axis). Hold still, turn the device "
            "once about the axis, hold still again; or give the sections with --regions.")
    out = {sec: (poses[pose].start, poses[pose].stop) for sec, pose in _POSE_OF_SECTION.items()}
    out.update({k: v[1] for k, v in best.items()})
    return out, notes


def ferraris(accel, gyro, fs_hz, regions=None, *, params: StaticParams = StaticParams(), gravity=GRAVITY,
             rotation_rad=None, accel_full_scale=None, gyro_full_scale=None, local_bias=True,
             where="session") -> tuple[SensorCalibration, SensorCalibration]:
    """Ferraris accelerometer + gyroscope calibration of one session (SI arrays, FLU).

    regions: {section: (start, stop)} in imucal's names (x_p ... z_rot), or None to find them
    (:func:`detect_ferraris_regions`). rotation_rad: the angle of each rotation section, rad
    (imucal's convention is -2 pi: clockwise seen from above); None = one full turn with the
    measured sign (an axis wired backwards then goes unnoticed: give the sign if you know it).
    local_bias: integrate each turn against the gyro reading in the still periods just before
    and after it (linearly interpolated; it includes the g-sensitivity, since gravity is the
    same in the sensor frame during a turn about the vertical) instead of imucal's single bias
    from the poses. A MEMS gyro bias drifts by a tenth of a deg/s in the minutes between the
    poses and the turns, which is 0.2 % of a turn of 8 s; False reproduces imucal exactly.
    Returns ``(accel_cal, gyro_cal)`` SensorCalibrations.
    """
    accel = np.asarray(accel, float)
    gyro = np.asarray(gyro, float)
    notes: list[str] = []
    if regions is None:
        regions, notes = detect_ferraris_regions(accel, gyro, fs_hz, params, where=where)
    for s in FERRARIS_SECTIONS:
        if s not in regions:
            raise DegenerateInput(f"{where}: Ferraris section {s} is missing from the regions")
        a, b = regions[s]
        if not (0 <= a < b <= len(accel)):
            raise DegenerateInput(f"{where}: Ferraris section {s} = samples {a}..{b} is outside the recording "
                                  f"(0..{len(accel)})")
        check_saturation(accel[a:b], accel_full_scale, f"accelerometer in section {s}", where)
        check_saturation(gyro[a:b], gyro_full_scale, f"gyroscope in section {s}", where)
    reg = {s: (accel[a:b], gyro[a:b]) for s, (a, b) in regions.items() if s in FERRARIS_SECTIONS}
    rot_bias, bias_note = (None, "imucal (one bias from the poses)")
    if local_bias:
        rot_bias, bias_note = _local_turn_bias(accel, gyro, fs_hz, regions, params)
    if rotation_rad is None:
        # sign from the measured, roughly corrected, rotation about each axis
        b_g = np.vstack([reg[s][1] for s in FERRARIS_SECTIONS[:6]]).mean(axis=0)
        signs = [np.sign((reg[f"{ax}_rot"][1][:, i] - b_g[i]).sum()) or 1.0 for i, ax in enumerate(AXIS_NAMES)]
        rotation_rad = 2 * np.pi * np.array(signs)
    pa, pg = ferraris_from_regions(reg, fs_hz, gravity=gravity, rotation_deg=rotation_rad, rot_bias=rot_bias)
    Ma = np.linalg.inv(pa["K_a"] @ pa["R_a"])
    Mg = np.linalg.inv(pg["K_g"] @ pg["R_g"])
    # residuals: the calibrated poses against gravity, and the calibrated turns against the turn
    res_a = {}
    for s, pose in _POSE_OF_SECTION.items():
        cal = (reg[s][0].mean(0) - pa["b_a"]) @ Ma.T
        res_a[s] = ((cal - known_gravity(pose, gravity)) / GRAVITY * 1000).tolist()
    allres = np.array(list(res_a.values()))
    angles = np.broadcast_to(np.asarray(rotation_rad, float), (3,))
    sections = {s: [int(v[0]), int(v[1])] for s, v in regions.items() if s in FERRARIS_SECTIONS}
    acc = SensorCalibration(
        "accel", "ferraris", Ma, pa["b_a"],
        residuals={"unit": "mg", "per_pose": res_a, "rms_mg": float(np.sqrt(np.mean(allres ** 2)))},
        fit_quality={"sections": sections, "notes": notes, "gravity_mps2": gravity},
        extra={"imucal": {"K_a": pa["K_a"].tolist(), "R_a": pa["R_a"].tolist(), "b_a": pa["b_a"].tolist()}})
    cal_turn = Mg @ pg["integrated"]   # columns: calibrated integrated rotation vectors
    turn_err = [float(np.degrees(cal_turn[i, i] - angles[i])) for i in range(3)]
    cross = [float(np.degrees(np.linalg.norm(np.delete(cal_turn[:, i], i)))) for i in range(3)]
    gyr = SensorCalibration(
        "gyro", "ferraris", Mg, pg["b_g"], g_sensitivity=pg["K_ga"],
        residuals={"unit": "deg", "turn_error_deg": dict(zip(("x_rot", "y_rot", "z_rot"), turn_err)),
                   "off_axis_deg": dict(zip(("x_rot", "y_rot", "z_rot"), cross))},
        fit_quality={"sections": sections, "rotation_rad": angles.tolist(), "turn_bias": bias_note,
                     "rotation_sign": "given" if rotation_rad is not None else "measured"},
        extra={"imucal": {"K_g": pg["K_g"].tolist(), "R_g": pg["R_g"].tolist(), "K_ga": pg["K_ga"].tolist(),
                          "b_g": pg["b_g"].tolist()}})
    _check_plausible(acc, "ferraris")
    _check_plausible(gyr, "ferraris")
    return acc, gyr


def _local_turn_bias(accel, gyro, fs_hz, regions, params, max_gap_s=30.0) -> tuple[dict[str, np.ndarray | None], str]:
    """Per turn, the gyro reading the device would show still: interpolated between the still
    periods that end just before the turn and start just after it (None when not found)."""
    periods = find_still_periods(accel, gyro, fs_hz, params)
    out: dict[str, np.ndarray | None] = {}
    used: list[str] = []
    gap = int(max_gap_s * fs_hz)
    for ax in AXIS_NAMES:
        name = f"{ax}_rot"
        a, b = regions[name]
        before = [p for p in periods if p.stop <= a + 1 and a - p.stop <= gap]
        after = [p for p in periods if p.start >= b - 1 and p.start - b <= gap]
        if not before or not after:
            out[name] = None
            continue
        p, q = before[-1], after[0]
        assert p.gyro_mean is not None and q.gyro_mean is not None   # found with the gyroscope given
        t = np.arange(a, b)
        tp, tq = (p.start + p.stop) / 2, (q.start + q.stop) / 2
        w = ((t - tp) / (tq - tp))[:, None]
        out[name] = (1 - w) * p.gyro_mean + w * q.gyro_mean
        used.append(name)
    note = (f"local (still before/after) for {', '.join(used)}" if used else "imucal (one bias from the poses)")
    if len(used) < 3:
        note += "; no still period within 30 s of " + ", ".join(n for n in out if out[n] is None) if len(used) else ""
    return out, note


# ----------------------------------------------------------------------------- multi-pose

def _upper(p):
    """Upper-triangular 3x3 from 6 parameters (diagonal first)."""
    return np.array([[p[0], p[3], p[4]], [0.0, p[1], p[5]], [0.0, 0.0, p[2]]])


def multi_pose_accel(periods, gravity=GRAVITY, min_poses=9, min_spread=0.05, where="session") -> SensorCalibration:
    """Accelerometer calibration from >= ``min_poses`` arbitrary still poses (Tedaldi 2014).

    periods: :class:`StillPeriod` list (or (k, 3) mean readings). Minimises
    ``sum_i (|M (a_i - b)|^2 - g^2)^2`` over an upper-triangular ``M`` (3 gains + 3
    non-orthogonalities) and ``b`` (3): 9 unknowns, hence at least 9 poses. Without known
    orientations the rotation between the accelerometer and the housing is not observable:
    the calibrated frame is the accelerometer's own, orthogonalised (x along the accelerometer's
    x axis, y in its x-y plane; Tedaldi eq. 1). min_spread: smallest eigenvalue of the scatter
    of gravity directions (1/3 for an even spread): below it the poses are too alike.
    """
    from scipy.optimize import least_squares

    means = np.array([p.accel_mean if isinstance(p, StillPeriod) else p for p in periods], dtype=float)
    if len(means) < min_poses:
        raise DegenerateInput(f"{where}: multi-pose calibration needs at least {min_poses} still poses, found "
                              f"{len(means)}; hold the device still in more, different orientations (2-5 s each)")
    u = means / np.linalg.norm(means, axis=1, keepdims=True)
    lam = np.linalg.eigvalsh(u.T @ u / len(u))
    if lam[0] < min_spread:
        raise DegenerateInput(f"{where}: the {len(means)} still poses are too alike (gravity directions span too "
                              f"little: smallest scatter eigenvalue {lam[0]:.3f} < {min_spread}); turn the device "
                              "to point each axis up and down and in between")

    def resid(p):
        c = (means - p[6:]) @ _upper(p[:6]).T
        return (np.sum(c * c, axis=1) - gravity ** 2) / gravity ** 2

    p0 = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0], float)
    # start from a diagonal scale that makes the mean norm right
    p0[:3] = gravity / np.mean(np.linalg.norm(means, axis=1))
    r = least_squares(resid, p0, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    J = r.jac
    cond = float(np.linalg.cond(J))
    M, b = _upper(r.x[:6]), r.x[6:]
    if cond > 1e8:
        raise DegenerateInput(f"{where}: the multi-pose accelerometer fit is ill-conditioned (condition number "
                              f"{cond:.2g}); add poses with each axis pointing up and down")
    cal_norm = np.linalg.norm((means - b) @ M.T, axis=1)
    err_mg = (cal_norm - gravity) / GRAVITY * 1000
    sc = SensorCalibration(
        "accel", "multi-pose", M, b,
        residuals={"unit": "mg", "gravity_norm_error_mg": err_mg.tolist(),
                   "rms_mg": float(np.sqrt(np.mean(err_mg ** 2)))},
        fit_quality={"poses": int(len(means)), "condition_number": cond, "direction_spread_min_eig": float(lam[0]),
                     "frame": "accelerometer's own (x = accel x axis, y in the accel x-y plane)",
                     "raw_norm_error_mg": ((np.linalg.norm(means, axis=1) - gravity) / GRAVITY * 1000).tolist()})
    _check_plausible(sc, "multi-pose")
    return sc


# ----------------------------------------------------------------------------- validation

def validation_table(accel_raw, accel_cal, expected_mps2, fs_hz, gyro=None, params: StaticParams = StaticParams(),
                     where="session") -> dict:
    """The thesis's Table 4.1 check on a still validation pose (e.g. 45 deg: -707, -707, 0 mg).

    Takes the longest still period of the recording; returns the mean readings before and
    after calibration (mg), and the error in % of the expected value per axis (None where the
    expected value is below 10 mg, where a percentage means nothing; Table 4.1 prints "n/a"
    for its z axis, whose expected value is 0 mg; the 10 mg threshold is ours).
    """
    periods = find_still_periods(accel_raw, gyro, fs_hz, params)
    if not periods:
        raise DegenerateInput(f"{where}: no still period of at least {params.min_still_s} s; the validation pose "
                              "must be held still")
    p = max(periods, key=lambda q: q.n)
    pre = np.asarray(accel_raw, float)[p.start:p.stop].mean(axis=0) / GRAVITY * 1000
    post = np.asarray(accel_cal, float)[p.start:p.stop].mean(axis=0) / GRAVITY * 1000
    exp = np.asarray(expected_mps2, float) / GRAVITY * 1000
    err = [None if abs(e) < 10 else float(abs(q - e) / abs(e) * 100) for q, e in zip(post, exp)]
    err_pre = [None if abs(e) < 10 else float(abs(q - e) / abs(e) * 100) for q, e in zip(pre, exp)]
    return {"samples": [p.start, p.stop], "expected_mg": exp.tolist(), "pre_calibration_mg": pre.tolist(),
            "post_calibration_mg": post.tolist(), "error_pct": err, "pre_error_pct": err_pre,
            "post_error_mg": (post - exp).tolist()}
