"""Orientation estimators: VQF (default), the thesis's complementary and Kalman filters.

Every estimator is a small stateful object with the same shape (the VQF/Fusion pattern):
constructed with its parameters and the sample period, ``update(gyr, acc, mag)`` on
``(N, 3)`` batches returns a dict of per-sample outputs, and the state carries across calls,
so a stream fed in any number of batches gives the same result as one call (tested).

Outputs of ``update``: ``q`` (N, 4) sensor-to-ENU (w, x, y, z); ``bias`` (N, 3) estimated
gyro bias (rad/s, sensor frame); ``rest`` (N,) bool; ``mag_dist`` (N,) bool (magnetometer
judged disturbed and rejected). ``mag=None`` means 6-axis (no magnetometer); rows of ``mag``
that are all zero are skipped (VQF's convention) -- the caller maps NaN magnetometer rows to
zero.

- :class:`VqfEstimator`: VQF (Laidig & Seel, Information Fusion 91, 2023) through the
  ``vqf`` package's C++ ``updateBatch``: rest detection, gyro bias estimation in rest and
  motion, magnetic disturbance detection and rejection. The default method.
- :func:`vqf_offline`: VQF's acausal offline variant (``vqf.offlineVQF``) for recorded data.
- :class:`ComplementaryEstimator`: thesis §2.3.3, Figure 2.3.
- :class:`KalmanEstimator`: thesis §4.5.2 eqs. (25)-(26) and Appendix B.

Units: rad/s, m/s^2, microtesla (only directions and the field's norm/dip matter).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from headmon import quat as Q
from headmon.fuse.align import initial_orientation, roll_pitch_from_accel, tilt_compensated_yaw

# --------------------------------------------------------------------------------------
# VQF


def _c(a):
    return None if a is None else np.ascontiguousarray(a, dtype=np.float64)


class VqfEstimator:
    """Online VQF (9-axis if ``use_mag`` else 6-axis); ``params`` are VQF's own (``tauAcc``...)."""

    def __init__(self, ts_s, use_mag=True, params=None):
        from vqf import VQF

        self.ts_s = float(ts_s)
        self.use_mag = bool(use_mag)
        self.params = dict(params or {})
        self._vqf = VQF(self.ts_s, **self.params)

    def reset(self):
        self._vqf.resetState()

    def update(self, gyr, acc, mag=None):
        n = len(gyr)
        if n == 0:
            return _empty_out()
        if self.use_mag and mag is not None:
            r = self._vqf.updateBatch(_c(gyr), _c(acc), _c(mag))
            q, dist = r["quat9D"], np.asarray(r["magDistDetected"], bool)
        else:
            r = self._vqf.updateBatch(_c(gyr), _c(acc))
            q, dist = r["quat6D"], np.zeros(n, bool)
        return {"q": q, "bias": r["bias"], "rest": np.asarray(r["restDetected"], bool), "mag_dist": dist}


def vqf_offline(gyr, acc, mag, ts_s, params=None):
    """VQF's offline (acausal) estimator on a whole gap-free segment; same outputs as ``update``."""
    from vqf import offlineVQF

    n = len(gyr)
    if n == 0:
        return _empty_out()
    r = offlineVQF(_c(gyr), _c(acc), _c(mag), float(ts_s), dict(params) if params else None)
    if mag is not None:
        q, dist = r["quat9D"], np.asarray(r["magDistDetected"], bool)
    else:
        q, dist = r["quat6D"], np.zeros(n, bool)
    return {"q": q, "bias": r["bias"], "rest": np.asarray(r["restDetected"], bool), "mag_dist": dist}


def _empty_out():
    return {"q": np.empty((0, 4)), "bias": np.empty((0, 3)), "rest": np.empty(0, bool), "mag_dist": np.empty(0, bool)}


def _measured_angles(acc, mag, use_mag):
    """Per-sample roll, pitch (eqs. 11-12) and tilt-compensated yaw (eqs. 13-16) or NaN yaw."""
    roll, pitch = roll_pitch_from_accel(acc)
    no_acc = np.all(np.asarray(acc) == 0, axis=1)  # all-zero rows: no accelerometer update
    roll = np.where(no_acc, np.nan, roll)
    pitch = np.where(no_acc, np.nan, pitch)
    if use_mag and mag is not None:
        yaw = tilt_compensated_yaw(mag, roll, pitch)
        yaw = np.where(np.all(np.asarray(mag) == 0, axis=1), np.nan, yaw)
    else:
        yaw = np.full(len(acc), np.nan)
    return roll, pitch, yaw


# --------------------------------------------------------------------------------------
# Complementary filter (Figure 2.3)


class ComplementaryEstimator:
    """The thesis's complementary filter (Figure 2.3) in quaternion form.

    Figure 2.3 low-passes the accelerometer/magnetometer angles and high-passes the
    integrated gyroscope angles with complementary first-order filters and sums them. The
    equivalent recursion, written on the quaternion so that large rotations, gimbal lock
    and yaw wrap-around cannot break it, is per sample

        q_gyro = q[k-1] * exp(omega[k] dt)             (gyro path: integration)
        q[k]   = slerp(q_gyro, q_meas[k], dt / (tau + dt))   (measurement path: low-pass)

    where ``q_meas`` is the orientation of eqs. (11)-(16) from that sample's accelerometer
    (and magnetometer). The correction is split: inclination (roll/pitch) with time
    constant ``tau_acc_s``, heading with ``tau_mag_s``. Without a magnetometer only the
    inclination is corrected. No bias estimation (bias output is zero). A per-sample
    Python loop (about 4 us per sample).
    """

    def __init__(self, ts_s, use_mag=True, tau_acc_s=1.0, tau_mag_s=5.0):
        self.ts_s = float(ts_s)
        self.use_mag = bool(use_mag)
        self.k_acc = self.ts_s / (tau_acc_s + self.ts_s)
        self.k_mag = self.ts_s / (tau_mag_s + self.ts_s)
        self.q = None

    def reset(self):
        self.q = None

    def set_initial(self, q0):
        """Start from ``q0`` (e.g. the initial alignment of eqs. 11-16) instead of the first sample."""
        self.q = tuple(float(v) for v in Q.normalize(q0))

    def update(self, gyr, acc, mag=None):
        n = len(gyr)
        if n == 0:
            return _empty_out()
        use_mag = self.use_mag and mag is not None
        out = np.empty((n, 4))
        if self.q is None:
            self.q = tuple(initial_orientation(acc[:1], mag[:1] if use_mag else None))
        w, x, y, z = self.q
        dt, ka, km = self.ts_s, self.k_acc, self.k_mag
        A = np.asarray(acc, dtype=float)
        M = np.asarray(mag, dtype=float) if use_mag else None
        G = np.asarray(gyr, dtype=float) * (0.5 * dt)
        sqrt, atan2, cos, sin = math.sqrt, math.atan2, math.cos, math.sin
        for k in range(n):
            # gyro path: q <- q * exp(omega dt / 2) (first order, renormalised)
            gx, gy, gz = G[k]
            w, x, y, z = (w - x * gx - y * gy - z * gz, x + w * gx + y * gz - z * gy,
                          y + w * gy - x * gz + z * gx, z + w * gz + x * gy - y * gx)
            # inclination: rotate the measured "up" (acc in world) towards +z by ka of the angle
            ax, ay, az = A[k]
            # world-frame acc direction: R(q) a
            tx, ty, tz = 2 * (y * az - z * ay), 2 * (z * ax - x * az), 2 * (x * ay - y * ax)
            vx = ax + w * tx + y * tz - z * ty
            vy = ay + w * ty + z * tx - x * tz
            vz = az + w * tz + x * ty - y * tx
            nv = sqrt(vx * vx + vy * vy + vz * vz)
            if nv > 0:
                vx, vy, vz = vx / nv, vy / nv, vz / nv
                # rotation taking v to +z: axis (vy, -vx, 0), angle acos(vz)
                ang = atan2(sqrt(vx * vx + vy * vy), vz) * ka
                s = sqrt(vx * vx + vy * vy)
                if s > 1e-12:
                    h = 0.5 * ang
                    c, sn = cos(h), sin(h) / s
                    ex, ey = vy * sn, -vx * sn
                    # q <- e * q (world-frame correction), e = (c, ex, ey, 0)
                    w, x, y, z = (c * w - ex * x - ey * y, c * x + ex * w + ey * z,
                                  c * y - ex * z + ey * w, c * z + ex * y - ey * x)
            if use_mag:
                mx, my, mz = M[k]
                if mx != 0 or my != 0 or mz != 0:
                    tx, ty, tz = 2 * (y * mz - z * my), 2 * (z * mx - x * mz), 2 * (x * my - y * mx)
                    hx = mx + w * tx + y * tz - z * ty
                    hy = my + w * ty + z * tx - x * tz
                    if hx != 0 or hy != 0:
                        # heading error: the horizontal field should point north (+y)
                        d = atan2(hx, hy) * km  # rotate about +z by +d
                        c, sn = cos(0.5 * d), sin(0.5 * d)
                        w, x, y, z = c * w - sn * z, c * x - sn * y, c * y + sn * x, c * z + sn * w
            nq = sqrt(w * w + x * x + y * y + z * z)
            w, x, y, z = w / nq, x / nq, y / nq, z / nq
            out[k] = (w, x, y, z)
        self.q = (w, x, y, z)
        return {"q": out, "bias": np.zeros((n, 3)), "rest": np.zeros(n, bool), "mag_dist": np.zeros(n, bool)}


# --------------------------------------------------------------------------------------
# Kalman filter (eqs. 25-26, Appendix B)


@dataclass(frozen=True)
class KalmanNoise:
    """Noise figures of the thesis's Kalman filter (Appendix B), continuous-time.

    Appendix B fills Q with the accelerometer noise variances aX, aY, aZ on the angle
    states and the gyro noise variances gX, gY, gZ on the bias states (off-diagonal
    gX*dt^2), and R with the variances of the accelerometer and magnetometer angles. Those
    per-step numbers only make sense at the thesis's 100 Hz and in its units; we keep the
    structure and scale by the sample period: per step, Q_angle = angle_rw_rad2_s * dt,
    Q_bias = bias_rw_rad2_s3 * dt, Q_cross = Q_bias * dt^2 (Appendix B's gX*dt^2, mirrored so
    Q is a covariance: the printed Q is not symmetric). Defaults are physically sized for a
    consumer MEMS IMU on a moving head; ``calibrate noise`` figures can replace them.
    """

    angle_rw_rad2_s: float = 1e-4  # angle process noise (gyro noise + model error), rad^2/s
    bias_rw_rad2_s3: float = 1e-8  # gyro bias random walk, (rad/s)^2/s
    acc_angle_var_rad2: float = 0.03  # R: roll/pitch from the accelerometer, incl. motion, rad^2
    mag_angle_var_rad2: float = 0.1  # R: heading from the magnetometer, rad^2

    def __post_init__(self):
        from headmon.errors import check_number
        for name in ("angle_rw_rad2_s", "bias_rw_rad2_s3", "acc_angle_var_rad2", "mag_angle_var_rad2"):
            check_number(f"Kalman noise {name}", getattr(self, name), above=0,
                         hint="; check the --noise file (`headmon calibrate noise` writes it)")


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


class KalmanEstimator:
    """The thesis's 6-state Kalman filter: x = [th_x b_x th_y b_y th_z b_z] (eq. 26).

    Predict (eq. 25, Appendix B's A and B): ``th += (omega - b) dt``, using only the gyro;
    correct with H = [angles] by roll/pitch from the accelerometer (eqs. 11-12) and the
    tilt-compensated magnetic heading (eqs. 13-16; tilt from the filter's own roll and
    pitch, not the accelerometer's, so linear acceleration does not corrupt the heading). The angles are the thesis's
    roll/pitch/yaw (z-y'-x''), output as a quaternion.

    Our reading of Appendix B (documented choices):

    - R is printed with a stray "1" at row 2, column 3 (pitch-heading). A measurement
      covariance must be symmetric, and 1 rad^2 of correlation between the accelerometer's
      pitch and the magnetometer's heading would dwarf both variances; it is a typo. R is
      diagonal: diag(accAngleNoise, accAngleNoise, magAngleNoise).
    - With A, Q and R block-diagonal the filter is three independent 2-state filters (angle
      and bias per axis), which is how it is implemented.
    - Q's printed off-diagonal is one-sided; it is mirrored (see :class:`KalmanNoise`).
    - Eq. (25) adds body rates to Euler angles, exact only near level. With
      ``euler_rates=True`` (default) the body rates are first mapped to z-y'-x'' angle rates
      with the current estimate (identical to eq. 25 near level); the bias states are
      then the bias of those angle rates (reported as the sensor-frame bias, which they
      equal near level). Innovations of roll and yaw are wrapped to (-pi, pi] so heading
      wrap-around does not kick the filter, and a pitch passing +-90 deg is re-expressed in
      the canonical range (roll + pi, pi - pitch, yaw + pi) so the accelerometer's
      |pitch| <= 90 deg measurement stays comparable. Near pitch +-90 deg roll and yaw are
      ill-defined (gimbal lock) and this filter is inaccurate there -- one reason it is not
      the default.
    - Without a magnetometer (6-axis) the heading is not corrected (H has two rows).
    - The bias states are clipped to +-``bias_clip_rad_s`` (default 2 deg/s, VQF's
      ``biasClip``): fast rotations near gimbal lock otherwise push model error into them
      and the filter stays wrong long after the motion ends.
    """

    def __init__(self, ts_s, use_mag=True, noise=KalmanNoise(), euler_rates=True, bias_clip_rad_s=0.035):
        self.bias_clip_rad_s = float(bias_clip_rad_s)
        self.ts_s = float(ts_s)
        self.use_mag = bool(use_mag)
        self.noise = noise
        self.euler_rates = bool(euler_rates)
        dt = self.ts_s
        qa = noise.angle_rw_rad2_s * dt
        qb = noise.bias_rw_rad2_s3 * dt
        self.Qm = (qa, qb * dt * dt, qb)  # (Q00, Q01 = Q10, Q11)
        self.R = (noise.acc_angle_var_rad2, noise.acc_angle_var_rad2, noise.mag_angle_var_rad2)
        self.x = None  # [[angle, bias] * 3]
        self.P = None  # per axis (p00, p01, p11)

    def reset(self):
        self.x = None
        self.P = None

    def set_initial(self, q0):
        """Start from ``q0`` (e.g. the initial alignment of eqs. 11-16) instead of the first sample."""
        rpy0 = Q.to_rpy(q0)
        self.x = [[float(rpy0[i]), 0.0] for i in range(3)]
        self.P = [[0.1, 0.0, 1e-4] for _ in range(3)]

    def update(self, gyr, acc, mag=None):
        n = len(gyr)
        if n == 0:
            return _empty_out()
        use_mag = self.use_mag and mag is not None
        roll_m, pitch_m, yaw_m = _measured_angles(acc, mag, use_mag)
        if self.x is None:
            rpy0 = Q.to_rpy(initial_orientation(acc[:1], mag[:1] if use_mag else None))
            self.x = [[float(rpy0[i]), 0.0] for i in range(3)]
            self.P = [[0.1, 0.0, 1e-4] for _ in range(3)]
        dt = self.ts_s
        q00, q01, q11 = self.Qm
        R = self.R
        G = np.asarray(gyr, dtype=float)
        Mg = np.asarray(mag, dtype=float) if use_mag else None
        meas = np.stack([roll_m, pitch_m, yaw_m], axis=1)
        rpy = np.empty((n, 3))
        bias = np.empty((n, 3))
        x, P = self.x, self.P
        sin, cos, isnan = math.sin, math.cos, math.isnan
        er = self.euler_rates
        bclip = self.bias_clip_rad_s
        for k in range(n):
            p, qq, r = G[k]
            if er:
                phi, th = x[0][0], x[1][0]
                cth = cos(th)
                if abs(cth) < 1e-3:
                    cth = math.copysign(1e-3, cth)
                sp, cp = sin(phi), cos(phi)
                tth = sin(th) / cth
                u = (p + sp * tth * qq + cp * tth * r, cp * qq - sp * r, (sp * qq + cp * r) / cth)
            else:
                u = (p, qq, r)
            mk = meas[k]
            th = x[1][0] + u[1] * dt
            if abs(th) > 0.5 * math.pi:
                # the same orientation in the canonical angle range |pitch| <= 90 deg:
                # (roll, pitch, yaw) == (roll + pi, pi - pitch, yaw + pi)
                x[1][0] = math.copysign(math.pi, th) - x[1][0]
                x[0][0] = _wrap(x[0][0] + math.pi)
                x[2][0] = _wrap(x[2][0] + math.pi)
                u = (u[0], -u[1], u[2])
            for i in range(3):
                xi, Pi = x[i], P[i]
                # predict: A = [[1, -dt], [0, 1]], B = [dt, 0]
                a = xi[0] + (u[i] - xi[1]) * dt
                b = xi[1]
                p00 = Pi[0] - dt * 2 * Pi[1] + dt * dt * Pi[2] + q00
                p01 = Pi[1] - dt * Pi[2] + q01
                p11 = Pi[2] + q11
                y = mk[i]
                if i == 2 and use_mag:
                    # eqs. (13)-(16) with the filter's own (just corrected) roll and pitch,
                    # which, unlike the accelerometer's, are not thrown by linear acceleration
                    mx, my, mz = Mg[k]
                    if mx != 0 or my != 0 or mz != 0:
                        sr, cr = sin(x[0][0]), cos(x[0][0])
                        sp_, cp_ = sin(x[1][0]), cos(x[1][0])
                        y = math.atan2(cp_ * mx + sp_ * (sr * my + cr * mz), cr * my - sr * mz)
                    else:
                        y = math.nan
                if not isnan(y):
                    inn = y - a
                    if i != 1:
                        inn = _wrap(inn)
                    s = p00 + R[i]
                    k0, k1 = p00 / s, p01 / s
                    a += k0 * inn
                    b += k1 * inn
                    p00, p01, p11 = (1 - k0) * p00, (1 - k0) * p01, p11 - k1 * p01
                if i != 1:
                    a = _wrap(a)
                if b > bclip:
                    b = bclip
                elif b < -bclip:
                    b = -bclip
                xi[0], xi[1] = a, b
                Pi[0], Pi[1], Pi[2] = p00, p01, p11
                rpy[k, i] = a
                bias[k, i] = b
        return {"q": Q.from_rpy(rpy), "bias": bias, "rest": np.zeros(n, bool), "mag_dist": np.zeros(n, bool)}
