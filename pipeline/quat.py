"""Quaternions and frames, vectorised over (N, 4) arrays.

Conventions used everywhere in headmon (documented once, here):

- Quaternions are Hamilton, scalar first ``(w, x, y, z)``, unit norm, and describe the
  rotation **sensor-to-world**: ``v_world = q * v_sensor * q^-1``.
- Body (sensor/head) frame is FLU (ROS REP 103): x forward, y left, z up.
- World frame is ENU: x east, y north, z up. Gravity in ENU is ``(0, 0, -9.80665)``; an
  accelerometer at rest measures the specific force ``(0, 0, +9.80665)`` in ENU.
- The thesis's roll/pitch/yaw (its Figure 1.3) are the intrinsic z-y'-x'' (yaw, pitch,
  roll) Euler angles of that quaternion: roll about the forward x axis (ear to shoulder),
  pitch about the left y axis (positive = nose down, by the right-hand rule about +y),
  yaw about the up z axis (heading, counter-clockwise from east, wrapped to (-pi, pi]).
  These are derived views for reports; computation always uses the quaternion.

All functions accept a single quaternion ``(4,)`` or a stack ``(N, 4)`` and broadcast.
"""
from __future__ import annotations

import numpy as np

GRAVITY = 9.80665  # m/s^2, standard gravity (also the unit "g" everywhere in headmon)


def normalize(q):
    """Return ``q`` scaled to unit norm along the last axis."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def conj(q):
    """Conjugate (inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def mul(p, q):
    """Hamilton product ``p * q`` (apply ``q`` first, then ``p``)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def rotate(q, v):
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4): ``q v q^-1``.

    With sensor-to-world ``q`` this maps sensor-frame vectors to the world frame.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rotate_inverse(q, v):
    """Rotate world-frame vectors into the sensor frame: ``q^-1 v q``."""
    return rotate(conj(q), v)


def to_matrix(q):
    """Rotation matrices (..., 3, 3) of unit quaternions; ``R @ v_sensor = v_world``."""
    q = normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def from_matrix(R):
    """Unit quaternions (w >= 0) from rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    m = R.reshape(-1, 3, 3)
    out = np.empty((m.shape[0], 4))
    tr = np.trace(m, axis1=1, axis2=2)
    # Shepperd's method: pick the numerically largest component to divide by.
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    for i in range(4):
        s = k == i
        if not np.any(s):
            continue
        a = m[s]
        if i == 0:
            r = np.sqrt(1.0 + tr[s]) * 2
            out[s] = np.stack([0.25 * r, (a[:, 2, 1] - a[:, 1, 2]) / r,
                               (a[:, 0, 2] - a[:, 2, 0]) / r, (a[:, 1, 0] - a[:, 0, 1]) / r], 1)
        elif i == 1:
            r = np.sqrt(1.0 + a[:, 0, 0] - a[:, 1, 1] - a[:, 2, 2]) * 2
            out[s] = np.stack([(a[:, 2, 1] - a[:, 1, 2]) / r, 0.25 * r,
                               (a[:, 0, 1] + a[:, 1, 0]) / r, (a[:, 0, 2] + a[:, 2, 0]) / r], 1)
        elif i == 2:
            r = np.sqrt(1.0 + a[:, 1, 1] - a[:, 0, 0] - a[:, 2, 2]) * 2
            out[s] = np.stack([(a[:, 0, 2] - a[:, 2, 0]) / r, (a[:, 0, 1] + a[:, 1, 0]) / r,
                               0.25 * r, (a[:, 1, 2] + a[:, 2, 1]) / r], 1)
        else:
            r = np.sqrt(1.0 + a[:, 2, 2] - a[:, 0, 0] - a[:, 1, 1]) * 2
            out[s] = np.stack([(a[:, 1, 0] - a[:, 0, 1]) / r, (a[:, 0, 2] + a[:, 2, 0]) / r,
                               (a[:, 1, 2] + a[:, 2, 1]) / r, 0.25 * r], 1)
    out = canonical(out)
    return out.reshape(R.shape[:-2] + (4,))


def canonical(q):
    """Flip sign so that ``w >= 0`` (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=float)
    return np.where(q[..., :1] < 0, -q, q)


def from_axis_angle(axis, angle):
    """Quaternion rotating by ``angle`` (rad) about unit ``axis`` (..., 3)."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)[..., None]
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def from_rotvec(r):
    """Quaternion from rotation vectors (..., 3) in rad (exponential map)."""
    r = np.asarray(r, dtype=float)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    half = theta / 2
    # sin(x)/x with a series near 0 so tiny rotations stay exact.
    small = theta < 1e-8
    k = np.where(small, 0.5 - theta**2 / 48, np.sin(half) / np.where(small, 1, theta))
    return np.concatenate([np.cos(half), k * r], axis=-1)


def to_rotvec(q):
    """Rotation vectors (..., 3) in rad of unit quaternions (log map, angle in [0, pi])."""
    q = canonical(normalize(q))
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2 * np.arctan2(s, q[..., :1])
    k = np.where(s < 1e-12, 2.0, angle / np.where(s < 1e-12, 1, s))
    return k * v


def integrate_gyro(q0, gyro, dt):
    """Integrate body-frame angular rate (N, 3) rad/s from ``q0``; returns (N+1, 4).

    ``q[k+1] = q[k] * exp(gyro[k] * dt)`` (rate held constant over each step). ``dt`` is a
    scalar or an (N,) array in seconds.
    """
    gyro = np.asarray(gyro, dtype=float)
    dt = np.broadcast_to(np.asarray(dt, dtype=float), gyro.shape[:1])
    steps = from_rotvec(gyro * dt[:, None])
    out = np.empty((gyro.shape[0] + 1, 4))
    out[0] = normalize(q0)
    q = out[0]
    for k in range(gyro.shape[0]):  # sequential by nature; fine for truth/test use
        q = mul(q, steps[k])
        out[k + 1] = q
    return normalize(out)


def to_rpy(q):
    """The thesis's (roll, pitch, yaw) in rad, (..., 3), of sensor-to-ENU quaternions.

    Intrinsic z-y'-x'' angles: ``q = Rz(yaw) * Ry(pitch) * Rx(roll)``.
    """
    q = normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def from_rpy(rpy):
    """Sensor-to-ENU quaternions from (roll, pitch, yaw) in rad, (..., 3)."""
    rpy = np.asarray(rpy, dtype=float)
    r, p, y = np.moveaxis(rpy / 2, -1, 0)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def angle_between(p, q):
    """Rotation angle (rad, in [0, pi]) of ``p^-1 q``: the total orientation error."""
    d = np.abs(np.sum(normalize(p) * normalize(q), axis=-1))
    return 2 * np.arccos(np.clip(d, 0.0, 1.0))


def heading_inclination_error(q_est, q_true):
    """Split the error between two sensor-to-ENU quaternions as the BROAD benchmark does.

    The error quaternion ``e = q_true^-1 * q_est``... expressed in the world frame,
    ``e_w = q_est * q_true^-1``, is split into a rotation about world z (heading) and the
    rest (inclination). Returns ``(total, heading, inclination)`` in rad, each (N,).
    """
    e = mul(q_est, conj(q_true))
    e = canonical(normalize(e))
    total = 2 * np.arccos(np.clip(np.abs(e[..., 0]), 0, 1))
    heading = 2 * np.arctan2(np.abs(e[..., 3]), np.abs(e[..., 0]))
    heading = np.where(heading > np.pi, 2 * np.pi - heading, heading)
    inclination = 2 * np.arccos(np.clip(np.sqrt(e[..., 0] ** 2 + e[..., 3] ** 2), 0, 1))
    return total, heading, inclination
