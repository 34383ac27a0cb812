"""Initial alignment, tilt compensation and gravity removal (thesis §2.3.4, eqs. 11-19).

The thesis assumes the device is still when it is switched on and computes the initial
orientation from the first seconds: roll and pitch from the accelerometer (eqs. 11-12), a
tilt-compensated magnetic heading (eqs. 13-16), and rotation matrices (eqs. 17-19) that
project later measurements onto the world frame.

Frames here (see ``headmon.quat``): sensor FLU, world ENU, intrinsic z-y'-x'' angles,
``q = Rz(yaw) Ry(pitch) Rx(roll)`` -- i.e. ``R = Rz(gamma) Ry(beta) Rx(alpha)`` with the
thesis's eqs. (17)-(19).

Roll and pitch: the thesis prints ``roll = atan(A_x / sqrt(A_y^2 + A_z^2))`` (eq. 11) and
``pitch = atan(A_y / sqrt(A_x^2 + A_z^2))`` (eq. 12) for its board axes. Reading its A_x as
the lateral axis (our y) and A_y as the forward axis (our x) -- our inference, from roll and
pitch being rotations about the forward and lateral axes -- they are, in FLU,

- eq. (11) ``roll  = atan(a_y / sqrt(a_x^2 + a_z^2))``
- eq. (12) ``pitch = atan(-a_x / sqrt(a_y^2 + a_z^2))`` (sign: + = nose down)

each the angle of one axis to the horizontal (:func:`roll_pitch_thesis`). Our default
(:func:`roll_pitch_from_accel`) is **not** eq. (11) as printed but the exact z-y'-x'' angles
of the gravity direction, with the full-range ``atan2``:

- roll  ``alpha = atan2(a_y, a_z)``                       (the Euler roll; differs from eq. 11)
- pitch ``beta  = atan2(-a_x, sqrt(a_y^2 + a_z^2))``      (eq. 12 in FLU, identical)

The two rolls agree when either angle is small and differ by about 4 deg at roll = pitch =
30 deg; eq. (11) is also limited to +-90 deg. The Euler form is what the quaternion needs;
the printed form is offered where the thesis's tilt is reproduced (``fuse --method kalman
--kalman-tilt thesis`` and the firmware's filter, ``schemas/kalman.md``).

Eqs. (13)-(14) (de-rotating the magnetometer by roll and pitch) become
``m_h = Ry(beta) Rx(alpha) m``; the heading of eqs. (15)-(16) -- compass degrees from
north, clockwise, ``gamma = 90 - atan(M'x/M'y)`` with the quadrant fixed by the sign of
M'y -- is ``atan2`` in one line. We return the ENU yaw (counter-clockwise from east, the
sensor x axis' direction), ``yaw = atan2(m_h_x, m_h_y)``; compass heading = 90 deg - yaw.
North is magnetic north (no declination is applied; neither does VQF).
"""
from __future__ import annotations

import warnings

import numpy as np

from headmon import quat as Q
from headmon.errors import DegenerateInput, HeadmonWarning

GRAVITY_ENU = np.array([0.0, 0.0, -Q.GRAVITY])  # gravity; an accelerometer at rest reads -GRAVITY_ENU


def roll_pitch_from_accel(acc):
    """Roll and pitch (rad) from specific force (..., 3) in FLU: the exact z-y'-x'' angles.

    Pitch is thesis eq. (12); roll is ``atan2(a_y, a_z)``, *not* eq. (11) as printed (that is
    :func:`roll_pitch_thesis`); see the module docstring.
    """
    acc = np.asarray(acc, dtype=float)
    ax, ay, az = acc[..., 0], acc[..., 1], acc[..., 2]
    roll = np.arctan2(ay, az)
    pitch = np.arctan2(-ax, np.hypot(ay, az))
    return roll, pitch


def roll_pitch_thesis(acc):
    """Roll and pitch (rad) by thesis eqs. (11)-(12) as printed, in FLU.

    ``roll = atan(a_y / sqrt(a_x^2 + a_z^2))``, ``pitch = atan(-a_x / sqrt(a_y^2 + a_z^2))``:
    each axis' angle to the horizontal, both within +-90 deg. The pitch equals
    :func:`roll_pitch_from_accel`'s; the roll is not the z-y'-x'' roll once both angles are large.
    """
    acc = np.asarray(acc, dtype=float)
    ax, ay, az = acc[..., 0], acc[..., 1], acc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        roll = np.arctan(ay / np.hypot(ax, az))
        pitch = np.arctan(-ax / np.hypot(ay, az))
    return roll, pitch


TILT_FORMS = {"euler": roll_pitch_from_accel, "thesis": roll_pitch_thesis}


def tilt_compensated_yaw(mag, roll, pitch):
    """ENU yaw (rad) from magnetometer (..., 3) and roll/pitch (thesis eqs. 13-16)."""
    mag = np.asarray(mag, dtype=float)
    zero = np.zeros_like(np.asarray(roll, dtype=float))
    # m_h = Ry(pitch) Rx(roll) m: the field in the level (yaw-only) frame, eqs. (13)-(14).
    q_tilt = Q.from_rpy(np.stack([roll, pitch, zero], axis=-1))
    m_h = Q.rotate(q_tilt, mag)
    return np.arctan2(m_h[..., 0], m_h[..., 1])


def initial_orientation(acc, mag=None, yaw=0.0):
    """Sensor-to-ENU quaternion (4,) from mean still accelerometer (and magnetometer) readings.

    Without a magnetometer the heading is ``yaw`` (rad, default 0: sensor x points east).
    """
    acc = np.asarray(acc, dtype=float).reshape(-1, 3)
    a = np.nanmean(acc, axis=0)
    if not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-6:
        raise DegenerateInput("initial alignment needs accelerometer readings: the first samples are all "
                              "zero or NaN; check the /imu channel of the input")
    roll, pitch = roll_pitch_from_accel(a)
    if mag is not None:
        m = np.nanmean(np.asarray(mag, dtype=float).reshape(-1, 3), axis=0)
        if np.all(np.isfinite(m)) and np.linalg.norm(m) > 1e-9:
            yaw = float(tilt_compensated_yaw(m, roll, pitch))
    return Q.from_rpy(np.array([roll, pitch, yaw]))


def still_window(gyro, acc, rate_hz, seconds=2.0, gyro_tol_rad_s=0.1, acc_tol_m_s2=0.5):
    """Sample count of the initial window used for alignment; warns if it is not still.

    The window is the first ``seconds`` (at least one sample). "Still" means every gyro
    norm is below ``gyro_tol_rad_s`` and the accelerometer norm stays within
    ``acc_tol_m_s2`` of its median.
    """
    n = max(1, min(len(acc), int(round(seconds * rate_hz))))
    g = np.linalg.norm(np.asarray(gyro[:n], dtype=float), axis=1)
    a = np.linalg.norm(np.asarray(acc[:n], dtype=float), axis=1)
    ok = np.isfinite(g) & np.isfinite(a)
    if ok.any() and (np.nanmax(g[ok]) > gyro_tol_rad_s or np.nanmax(np.abs(a[ok] - np.nanmedian(a[ok]))) > acc_tol_m_s2):
        warnings.warn(f"the first {n / rate_hz:.1f} s are not still (max gyro {np.nanmax(g[ok]):.2f} rad/s): "
                      "the initial orientation may be off until the filter converges", HeadmonWarning, stacklevel=3)
    return n


def to_world(q, v):
    """Rotate sensor-frame vectors (N, 3) into ENU with sensor-to-ENU quaternions (eqs. 17-19)."""
    return Q.rotate(q, v)


def gravity_free(q, acc):
    """Gravity-free ENU acceleration (N, 3) m/s^2: ``R(q) a - (0, 0, g)`` (specific force minus 1 g up).

    Same as ``headmon.quat.rotate(q, acc) + (0, 0, -g)`` for unit ``q`` (tested), written out
    with fewer temporaries because it runs on every sample of a day.
    """
    q = np.asarray(q, dtype=float)
    acc = np.asarray(acc, dtype=float)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    ax, ay, az = acc[:, 0], acc[:, 1], acc[:, 2]
    tx = 2.0 * (y * az - z * ay)
    ty = 2.0 * (z * ax - x * az)
    tz = 2.0 * (x * ay - y * ax)
    out = np.empty((len(q), 3))
    out[:, 0] = ax + w * tx + (y * tz - z * ty)
    out[:, 1] = ay + w * ty + (z * tx - x * tz)
    out[:, 2] = az + w * tz + (x * ty - y * tx) - Q.GRAVITY
    return out
