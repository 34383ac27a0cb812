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
- :class:`KalmanEstimator`: thesis §4.5.2 eqs. (25)-(26) and Appendix B, as defined in
  ``schemas/kalman.md`` (the device's filter too).

Units: rad/s, m/s^2, microtesla (only directions and the field's norm/dip matter).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from headmon import quat as Q
from headmon.fuse.align import initial_orientation, tilt_compensated_yaw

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

    where ``q_meas`` is the orientation of ``headmon.fuse.align`` (eqs. 12-16 and the Euler
    form of eq. 11) from that sample's accelerometer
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
        """Start from ``q0`` (e.g. the initial alignment of ``headmon.fuse.align``) instead of the first sample."""
        self.q = tuple(float(v) for v in Q.normalize(q0))

    def update(self, gyr, acc, mag=None) -> dict:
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
        M = np.asarray(mag, dtype=float) if use_mag else np.empty((0, 3))   # not read without use_mag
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
    """Noise figures of the Kalman filter (Appendix B as read in ``schemas/kalman.md``).

    Q per step = [[q_a, q_c], [q_c, q_b]] per axis with q_a = angle_rw_rad2_s * dt,
    q_b = bias_rw_rad2_s3 * dt, q_c = q_b * dt^2 (Appendix B's gX*dt^2, mirrored: the printed
    Q is not symmetric). Appendix B's figures are per step at 100 Hz; these are per second
    so another rate means the same filter. R = diag(acc, acc, mag) (the printed R's stray
    "1" is a typo; see schemas/kalman.md). The defaults are the device's (the same numbers in
    ``firmware/device/src/dsp.rs``, ``KfNoise::DEFAULT``); ``calibrate noise`` figures can
    replace the process noise.
    """

    angle_rw_rad2_s: float = 1e-5  # angle process noise (gyro noise + model error), rad^2/s
    bias_rw_rad2_s3: float = 1e-8  # gyro bias random walk, (rad/s)^2/s
    acc_angle_var_rad2: float = 0.2  # R: roll/pitch from the (FIR-filtered) accelerometer, rad^2
    mag_angle_var_rad2: float = 1.0  # R: heading from the (FIR-filtered) magnetometer, rad^2

    def __post_init__(self):
        from headmon.errors import check_number
        for name in ("angle_rw_rad2_s", "bias_rw_rad2_s3", "acc_angle_var_rad2", "mag_angle_var_rad2"):
            check_number(f"Kalman noise {name}", getattr(self, name), above=0,
                         hint="; check the --noise file (`headmon calibrate noise` writes it)")


def _wrap(a):
    """Wrap to (-pi, pi] (as the device's ``wrap_pi``)."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi


KALMAN_TILTS = ("euler", "thesis")
KALMAN_P0 = (0.1, 0.0, 1e-4)  # initial (p00, p01, p11) per axis: rad^2, -, (rad/s)^2
KALMAN_BIAS_CLIP_RAD_S = 0.035


class KalmanEstimator:
    """The orientation Kalman filter of thesis §4.5.2 (eqs. 25-26) and Appendix B, exactly as
    ``schemas/kalman.md`` defines it -- the same filter as the device's COMPUTE_ORIENTATION
    mode (``firmware/device/src/dsp.rs``, ``OrientationKf``; agreement tested end to end).

    In short: the accelerometer and magnetometer through the causal Kaiser FIR of §4.5.1
    (``taps``; the gyroscope is not filtered); state x = [th_x b_x th_y b_y th_z b_z]
    (eq. 26) as three 2-state filters (A, Q, R are block-diagonal; R's stray "1" is a typo);
    prediction th += (u - b) dt (eq. 25 with the body rates mapped to z-y'-x'' angle rates);
    correction by roll/pitch from the accelerometer (``tilt="euler"``: atan2, the exact
    Euler angles, default; ``tilt="thesis"``: eqs. 11-12 as printed) and the heading
    tilt-compensated (eqs. 13-16) with the filter's own just-corrected roll and pitch.
    Initialised from the first sample (the filter starts itself: :meth:`set_initial` is not
    used by ``headmon fuse``). The ``bias`` output is the bias states: biases of the angle
    rates, which equal the sensor-frame gyro bias near level. Near pitch +-90 deg roll and yaw are ill-defined (gimbal lock)
    and this filter is inaccurate there -- one reason it is not the default method.
    """

    def __init__(self, ts_s, use_mag=True, noise=KalmanNoise(), taps=None, tilt="euler",
                 bias_clip_rad_s=KALMAN_BIAS_CLIP_RAD_S):
        from headmon.fuse import fir as F
        from headmon.fuse.align import TILT_FORMS
        if tilt not in KALMAN_TILTS:
            raise ValueError(f"Kalman tilt form {tilt!r} is not one of {', '.join(KALMAN_TILTS)}")
        self.bias_clip_rad_s = float(bias_clip_rad_s)
        self.ts_s = float(ts_s)
        self.use_mag = bool(use_mag)
        self.noise = noise
        self.tilt = tilt
        self._tilt_fn = TILT_FORMS[tilt]
        if taps is None:
            taps = F.kaiser_taps(rate_hz=1.0 / self.ts_s)
        self.taps = np.asarray(taps, dtype=float)
        self._fir_acc = F.FirFilter(self.taps)
        self._fir_mag = F.FirFilter(self.taps)
        dt = self.ts_s
        qb = noise.bias_rw_rad2_s3 * dt
        self.Qm = (noise.angle_rw_rad2_s * dt, qb * dt * dt, qb)  # (Q00, Q01 = Q10, Q11)
        self.R = (noise.acc_angle_var_rad2, noise.acc_angle_var_rad2, noise.mag_angle_var_rad2)
        self.x: list[list[float]] | None = None  # [[angle, bias] * 3]
        self.P: list[list[float]] | None = None  # per axis (p00, p01, p11)

    def reset(self):
        self.x = None
        self.P = None
        self._fir_acc.reset()
        self._fir_mag.reset()

    def set_initial(self, q0):
        """Start from ``q0`` instead of the first sample (not part of schemas/kalman.md)."""
        rpy0 = Q.to_rpy(q0)
        self.x = [[float(rpy0[i]), 0.0] for i in range(3)]
        self.P = [list(KALMAN_P0) for _ in range(3)]

    def _filtered(self, fir, x, present):
        """FIR over the rows that hold a measurement (absent rows stay absent: NaN)."""
        out = np.full(x.shape, np.nan)
        if present.any():
            out[present] = fir.update(x[present])
        return out

    def update(self, gyr, acc, mag=None) -> dict:
        n = len(gyr)
        if n == 0:
            return _empty_out()
        G = np.asarray(gyr, dtype=float)
        roll_m, pitch_m, Mg = self._measurements(acc, mag if self.use_mag else None, n)
        rpy = np.empty((n, 3))
        bias = np.empty((n, 3))
        start = 0
        if self.x is None:
            self._start(roll_m[0], pitch_m[0], Mg[0])
            rpy[0] = [v[0] for v in self._state()[0]]
            bias[0] = 0.0
            start = 1
        self._run(G, roll_m, pitch_m, Mg, start, rpy, bias)
        return {"q": Q.from_rpy(rpy), "bias": bias, "rest": np.zeros(n, bool), "mag_dist": np.zeros(n, bool)}

    def _measurements(self, acc, mag, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll and pitch from the FIR-filtered accelerometer (``self.tilt``'s form of eqs.
        11-12) and the FIR-filtered magnetometer (NaN rows: no measurement; all NaN without
        ``mag``). All-zero rows are absent (VQF's convention) and skip the FIR."""
        A = np.asarray(acc, dtype=float)
        Af = self._filtered(self._fir_acc, A, ~np.all(A == 0, axis=1))
        roll_m, pitch_m = self._tilt_fn(Af)
        if mag is not None:
            Mr = np.asarray(mag, dtype=float)
            Mg = self._filtered(self._fir_mag, Mr, ~np.all(Mr == 0, axis=1))
        else:
            Mg = np.full((n, 3), np.nan)
        return roll_m, pitch_m, Mg

    def _start(self, roll0, pitch0, mag0) -> None:
        """Initialise the state from the first sample: roll and pitch measured, yaw
        tilt-compensated (eqs. 13-16) when the magnetometer is there (else 0), biases 0."""
        if np.isnan(roll0):
            raise ValueError("the Kalman filter starts from its first sample's accelerometer, which is all zero")
        yaw0 = 0.0
        if not np.isnan(mag0[0]):
            yaw0 = float(tilt_compensated_yaw(mag0, roll0, pitch0))
        self.x = [[float(roll0), 0.0], [float(pitch0), 0.0], [_wrap(yaw0), 0.0]]
        self.P = [list(KALMAN_P0) for _ in range(3)]

    def _state(self) -> tuple[list[list[float]], list[list[float]]]:
        """``(x, P)``, set (by :meth:`_start` or :meth:`set_initial`) before any step."""
        assert self.x is not None and self.P is not None
        return self.x, self.P

    def _run(self, G, roll_m, pitch_m, Mg, start: int, rpy, bias) -> None:
        """The filter's steps over samples ``start:`` (one Python loop, the state in locals),
        writing each step's angles and biases into ``rpy`` and ``bias``."""
        dt = self.ts_s
        q00, q01, q11 = self.Qm
        R = self.R
        x, P = self._state()
        sin, cos, isnan, atan2 = math.sin, math.cos, math.isnan, math.atan2
        bclip = self.bias_clip_rad_s
        for k in range(start, len(G)):
            p, qq, r = G[k]
            # body rates -> z-y'-x'' angle rates with the estimate before the step
            phi, th = x[0][0], x[1][0]
            cth = cos(th)
            if abs(cth) < 1e-3:
                cth = math.copysign(1e-3, cth)
            sp, cp = sin(phi), cos(phi)
            tth = sin(th) / cth
            u = (p + (sp * qq + cp * r) * tth, cp * qq - sp * r, (sp * qq + cp * r) / cth)
            thp = x[1][0] + (u[1] - x[1][1]) * dt
            if abs(thp) > 0.5 * math.pi:
                # the same orientation in the canonical range |pitch| <= 90 deg:
                # (roll, pitch, yaw) == (roll + pi, +-pi - pitch, yaw + pi)
                x[1][0] = math.copysign(math.pi, thp) - x[1][0]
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
                if i == 0:
                    y = roll_m[k]
                elif i == 1:
                    y = pitch_m[k]
                else:
                    mx, my, mz = Mg[k]
                    if isnan(mx):
                        y = math.nan
                    else:
                        # eqs. (13)-(16) with the filter's own, just corrected roll and pitch
                        sr, cr = sin(x[0][0]), cos(x[0][0])
                        sq, cq = sin(x[1][0]), cos(x[1][0])
                        y = atan2(cq * mx + sq * (sr * my + cr * mz), cr * my - sr * mz)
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
