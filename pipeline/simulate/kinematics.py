"""Motion and physics building blocks of the simulator: exact derivatives, no finite differences.

Every scenario describes the sensor's motion as functions of time whose first and second
derivatives are known in closed form (or come from one quintic spline, whose derivatives are
exact for the spline). From that motion the physics follows exactly:

- orientation ``q(t)`` is a *chain* of elementary rotations ``q = q_1 q_2 ... q_n``, each
  either constant or a rotation by an angle ``theta_i(t)`` about a fixed axis ``a_i``. The
  body-frame angular rate is then exact (:func:`chain`)::

      omega_0 = 0,   omega_i = R_i^T omega_{i-1} + a_i * dtheta_i/dt,   gyro = omega_n

  (``a_i`` is invariant under its own rotation, so the recursion needs no Jacobian);
- specific force in the sensor frame ``f = R^T (a_world - g_world)`` with
  ``g_world = (0, 0, -9.80665)`` (ENU), so a still sensor reads +9.81 m/s^2 on its up axis;
- magnetic field in the sensor frame ``m = R^T (B_earth + B_disturbance)``.

Sign conventions are those of :mod:`headmon.quat` (Hamilton, sensor-to-ENU, FLU body).
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.quat import GRAVITY

G_WORLD = np.array([0.0, 0.0, -GRAVITY])


# ---------------------------------------------------------------- smooth scalar profiles
def smoothstep(u):
    """Quintic smoothstep ``S(u) = 6u^5 - 15u^4 + 10u^3`` on [0, 1] (clipped outside).

    Returns ``(S, dS/du, d2S/du2)``; S, S' and S'' are continuous, so motion built from it has
    continuous acceleration (no infinite jerk at the start or end of a movement).
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    u2 = u * u
    s = u2 * u * (10 - 15 * u + 6 * u2)
    ds = 30 * u2 * (1 - u) ** 2
    d2s = 60 * u * (1 - u) * (1 - 2 * u)
    return s, ds, d2s


def smoothstep7(u):
    """Septic smoothstep ``S7(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7`` on [0, 1]: also the third
    derivative is continuous, so an angle made from S7'' (the skater's lean) has a continuous
    rate. Returns ``(S7, dS7/du, d2S7/du2)``."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    u2, v = u * u, 1 - u
    s = u2 * u2 * (35 - 84 * u + 70 * u2 - 20 * u2 * u)
    ds = 140 * u2 * u * v**3
    d2s = 420 * u2 * v * v * (1 - 2 * u)
    return s, ds, d2s


def smoothstep_integral(u):
    """``int_0^u S(x) dx`` for the quintic smoothstep (u clipped to [0, 1], linear beyond 1)."""
    u = np.asarray(u, dtype=float)
    uc = np.clip(u, 0.0, 1.0)
    val = uc**6 - 3 * uc**5 + 2.5 * uc**4
    return val + np.maximum(u - 1.0, 0.0)


def envelope(t, t0, t1, ramp):
    """A bout envelope: 0 before ``t0``, rises to 1 over ``ramp`` s, falls to 0 at ``t1``.

    Returns ``(e, de/dt, d2e/dt2)`` (quintic ramps, so value, slope and curvature continuous).
    """
    t = np.asarray(t, dtype=float)
    r = max(float(ramp), 1e-9)
    s1, d1, dd1 = smoothstep((t - t0) / r)
    s2, d2, dd2 = smoothstep((t1 - t) / r)
    e = s1 * s2
    de = d1 / r * s2 - s1 * d2 / r
    dde = dd1 / r**2 * s2 - 2 * d1 * d2 / r**2 + s1 * dd2 / r**2
    return e, de, dde


def harmonic(amp, damp, ddamp, phase, dphase, ddphase):
    """``x = A(t) cos(theta(t))`` and its first two time derivatives, given those of A and theta."""
    c, s = np.cos(phase), np.sin(phase)
    x = amp * c
    dx = damp * c - amp * dphase * s
    ddx = ddamp * c - 2 * damp * dphase * s - amp * ddphase * s - amp * dphase**2 * c
    return x, dx, ddx


# ------------------------------------------------------------------- fast rotations
def rotate_inverse(q, v):
    """``q^-1 v q`` for (N, 4) unit quaternions and (N, 3) vectors (same result as
    ``headmon.quat.rotate_inverse``, written out per component: ~4x faster on big arrays)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., 0]
    x, y, z = -q[..., 1], -q[..., 2], -q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx = 2 * (y * vz - z * vy)
    ty = 2 * (z * vx - x * vz)
    tz = 2 * (x * vy - y * vx)
    out = np.empty(np.broadcast_shapes(q.shape[:-1], v.shape[:-1]) + (3,))
    out[..., 0] = vx + w * tx + (y * tz - z * ty)
    out[..., 1] = vy + w * ty + (z * tx - x * tz)
    out[..., 2] = vz + w * tz + (x * ty - y * tx)
    return out


def qmul(p, q):
    """Hamilton product of (N, 4) (or broadcastable) quaternions, written out (fast path)."""
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(np.broadcast_shapes(p.shape, q.shape))
    out[..., 0] = pw * qw - px * qx - py * qy - pz * qz
    out[..., 1] = pw * qx + px * qw + py * qz - pz * qy
    out[..., 2] = pw * qy - px * qz + py * qw + pz * qx
    out[..., 3] = pw * qz + px * qy - py * qx + pz * qw
    return out


def axis_angle(axis, theta):
    """(N, 4) quaternions of rotations by ``theta`` (N,) about unit ``axis`` (3,) or (N, 3)."""
    half = 0.5 * np.asarray(theta, dtype=float)
    out = np.empty(half.shape + (4,))
    out[..., 0] = np.cos(half)
    out[..., 1:] = np.sin(half)[..., None] * axis
    return out


def runs(k):
    """``(value, start, stop)`` of the runs of equal values in a (sorted) integer array."""
    if k.size == 0:
        return []
    cut = np.flatnonzero(np.diff(k)) + 1
    starts = np.concatenate([[0], cut])
    stops = np.concatenate([cut, [k.size]])
    return [(int(k[a]), int(a), int(b)) for a, b in zip(starts, stops)]


class Categorical:
    """A per-sample string column as integer ``codes`` into a fixed list of ``categories``
    (the same list in every chunk of a session)."""

    def __init__(self, codes, categories):
        self.codes = np.asarray(codes, dtype=np.int32)
        self.categories = list(categories)

    def __len__(self):
        return self.codes.size

    def to_numpy(self):
        cats = np.array(self.categories if self.categories else [""])
        return cats[self.codes]


# ------------------------------------------------------------------- rotation chains
def chain(elements, n):
    """Quaternions (n, 4) and exact body-frame angular rates (n, 3) of a rotation chain.

    ``elements`` is a list, applied left to right (``q = e_1 * e_2 * ...``), of
    ``("const", q)`` with q (4,) or (n, 4), or ``("rot", axis, theta, dtheta)`` with axis
    (3,) or (n, 3) (unit), theta and dtheta (n,) in rad and rad/s.
    """
    q = None
    w = np.zeros((n, 3))
    for el in elements:
        if el[0] == "const":
            qi = np.broadcast_to(np.asarray(el[1], dtype=float), (n, 4))
            w = rotate_inverse(qi, w)
        else:
            _, axis, theta, dtheta = el
            theta = np.broadcast_to(np.asarray(theta, dtype=float), (n,))
            dtheta = np.broadcast_to(np.asarray(dtheta, dtype=float), (n,))
            if not (theta.any() or dtheta.any()):
                continue  # identity for every sample of this chunk
            axis = np.asarray(axis, dtype=float)
            qi = axis_angle(axis, theta)
            w = rotate_inverse(qi, w) + axis * dtheta[:, None]
        q = qi.copy() if q is None else qmul(q, qi)
    if q is None:
        q = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
    return q, w


def euler_zyx(psi, dpsi, theta, dtheta, phi, dphi):
    """``chain([Rz(psi), Ry(theta), Rx(phi)])`` in closed form (same result, ~5x faster):
    quaternions (N, 4) and body rates ``(dphi - dpsi sin(theta), dtheta cos(phi) +
    dpsi cos(theta) sin(phi), dpsi cos(theta) cos(phi) - dtheta sin(phi))``."""
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    n = np.shape(psi)[0]
    q = np.empty((n, 4))
    q[:, 0] = cr * cp * cy + sr * sp * sy
    q[:, 1] = sr * cp * cy - cr * sp * sy
    q[:, 2] = cr * sp * cy + sr * cp * sy
    q[:, 3] = cr * cp * sy - sr * sp * cy
    ct, st = np.cos(theta), np.sin(theta)
    cf, sf = np.cos(phi), np.sin(phi)
    w = np.empty((n, 3))
    w[:, 0] = dphi - dpsi * st
    w[:, 1] = dtheta * cf + dpsi * ct * sf
    w[:, 2] = dpsi * ct * cf - dtheta * sf
    return q, w


def rot_z(angle):
    """Quaternion of a rotation about z (ENU up / body up) by ``angle`` rad."""
    return Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), angle)


# ------------------------------------------------------------------------- physics
def specific_force(q, accel_world):
    """Sensor-frame specific force (N, 3) m/s^2: ``R^T (a_world - g_world)``."""
    return rotate_inverse(q, np.asarray(accel_world, dtype=float) - G_WORLD)


def magnetic_field(q, field_world):
    """Sensor-frame magnetic field (N, 3) uT: ``R^T B_world``."""
    return rotate_inverse(q, field_world)


def earth_field_enu(total_ut, inclination_deg, declination_deg):
    """ENU geomagnetic field vector (uT) from total intensity, inclination (down positive)
    and declination (east of north positive)."""
    inc = np.radians(inclination_deg)
    dec = np.radians(declination_deg)
    h = total_ut * np.cos(inc)
    return np.array([h * np.sin(dec), h * np.cos(dec), -total_ut * np.sin(inc)])


class Motion(dict):
    """Per-sample truth of a chunk: ``pos, vel, acc`` (N, 3) ENU, ``quat`` (N, 4) sensor-to-ENU,
    ``gyro`` (N, 3) rad/s sensor frame, optional ``field`` (N, 3) uT world-frame disturbance
    added to the earth field, and scenario columns under ``extra`` (dict of (N,) arrays)."""


# ------------------------------------------------------------------ pose sequences
class PoseSequence:
    """A chain of timed segments: holds, rotations about a body or a world axis (with a
    smoothstep angle profile or a sinusoidal oscillation) and position moves.

    Used for calibration (six poses, turntable, magnetometer turns, multi-pose), dizzyfix and
    the still parts of other scenarios. Each segment starts where the previous one ended, so
    orientation and position are continuous and their derivatives are exact.
    """

    def __init__(self, q0, p0=(0.0, 0.0, 0.0)):
        self.segments = []
        self.q = Q.normalize(np.asarray(q0, dtype=float))
        self.p = np.asarray(p0, dtype=float)
        self.t = 0.0

    # -- builders
    def _add(self, name, dur, frame="body", axis=(0.0, 0.0, 1.0), kind="hold", angle=0.0,
             amp_rate=0.0, freq=0.0, ramp=0.0, p1=None, center=None, extra=None):
        axis = np.asarray(axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        seg = dict(name=name, t0=self.t, dur=float(dur), frame=frame, axis=axis, kind=kind,
                   angle=float(angle), amp_rate=float(amp_rate), freq=float(freq), ramp=float(ramp),
                   q0=self.q.copy(), p0=self.p.copy(), p1=None if p1 is None else np.asarray(p1, float),
                   center=None if center is None else np.asarray(center, float), extra=extra or {})
        self.segments.append(seg)
        self.t += float(dur)
        if kind == "ramp":
            dq = Q.from_axis_angle(axis, angle)
            self.q = Q.normalize(Q.mul(dq, self.q) if frame == "world" else Q.mul(self.q, dq))
            if center is not None:
                self.p = seg["center"] + Q.rotate(dq, self.p - seg["center"])
        if p1 is not None:
            self.p = np.asarray(p1, float)
        return seg

    def hold(self, name, dur, **extra):
        return self._add(name, dur, extra=extra)

    def rotate(self, name, dur, axis, angle, frame="body", p1=None, center=None, **extra):
        """Turn by ``angle`` rad about a fixed ``axis`` of the body (or world) frame."""
        return self._add(name, dur, frame=frame, axis=axis, kind="ramp", angle=angle, p1=p1,
                         center=center, extra=extra)

    def to_pose(self, name, dur, q_target, p1=None, **extra):
        """Turn along the shortest path to ``q_target`` (a body-axis rotation)."""
        rel = Q.mul(Q.conj(self.q), Q.normalize(q_target))
        rv = Q.to_rotvec(rel)
        ang = float(np.linalg.norm(rv))
        axis = rv / ang if ang > 1e-12 else np.array([0.0, 0.0, 1.0])
        seg = self.rotate(name, dur, axis, ang, p1=p1, **extra)
        self.q = Q.canonical(Q.normalize(q_target))
        return seg

    def oscillate(self, name, dur, axis, amp_rate, freq, ramp=1.0, frame="world", center=None, **extra):
        """Sinusoidal rate ``amp_rate * sin(2 pi f t)`` (rad/s) about a fixed axis, with
        quintic amplitude ramps at both ends; the start and end orientations are equal."""
        return self._add(name, dur, frame=frame, axis=axis, kind="osc", amp_rate=amp_rate, freq=freq,
                         ramp=ramp, center=center, extra=extra)

    @property
    def duration(self):
        return self.t

    # -- evaluation
    def _angle(self, seg, tau):
        """theta, dtheta, ddtheta of a segment at local times tau."""
        n = tau.shape[0]
        if seg["kind"] == "ramp":
            s, ds, dds = smoothstep(tau / seg["dur"])
            a = seg["angle"]
            return a * s, a * ds / seg["dur"], a * dds / seg["dur"] ** 2
        if seg["kind"] == "osc":
            w = 2 * np.pi * seg["freq"]
            e, de, dde = envelope(tau, 0.0, seg["dur"], seg["ramp"])
            A = seg["amp_rate"]
            # theta = e(t) * (A/w) * (1 - cos(w t)): rate ~ A sin(w t) inside the ramps, and
            # theta returns to exactly 0 at the end (e = 0) so orientation is continuous.
            base = (A / w) * (1 - np.cos(w * tau))
            dbase = A * np.sin(w * tau)
            ddbase = A * w * np.cos(w * tau)
            return e * base, de * base + e * dbase, dde * base + 2 * de * dbase + e * ddbase
        z = np.zeros(n)
        return z, z, z

    def evaluate(self, t):
        """Motion (dict) at times ``t`` (s since the start); times past the end hold the last pose."""
        t = np.asarray(t, dtype=float)
        n = t.shape[0]
        starts = np.array([s["t0"] for s in self.segments])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.segments) - 1)
        q0 = np.empty((n, 4))
        ax = np.empty((n, 3))
        th = np.zeros(n)
        dth = np.zeros(n)
        ddth = np.zeros(n)
        world = np.zeros(n, bool)
        pos = np.empty((n, 3))
        vel = np.zeros((n, 3))
        acc = np.zeros((n, 3))
        codes = np.zeros(n, np.int32)
        ref = np.zeros(n)
        for i, a0, b0 in runs(k):
            seg = self.segments[i]
            m = slice(a0, b0)
            cnt = b0 - a0
            tau = np.clip(t[m] - seg["t0"], 0.0, seg["dur"])
            a, da, dda = self._angle(seg, tau)
            th[m], dth[m], ddth[m] = a, da, dda
            q0[m] = seg["q0"]
            ax[m] = seg["axis"]
            world[m] = seg["frame"] == "world"
            codes[m] = i
            if seg["extra"].get("reference"):
                ref[m] = da
            if seg["center"] is not None:
                # rigid rotation about a world axis through `center` (turntable lever arm)
                r0 = seg["p0"] - seg["center"]
                rq = axis_angle(seg["axis"], a)
                r = Q.rotate(rq, np.broadcast_to(r0, (cnt, 3)))
                u = seg["axis"]
                pos[m] = seg["center"] + r
                vel[m] = da[:, None] * np.cross(u, r)
                acc[m] = dda[:, None] * np.cross(u, r) + (da**2)[:, None] * np.cross(u, np.cross(u, r))
            elif seg["p1"] is not None:
                s, ds, dds = smoothstep(tau / seg["dur"])
                d = seg["p1"] - seg["p0"]
                pos[m] = seg["p0"] + s[:, None] * d
                vel[m] = (ds / seg["dur"])[:, None] * d
                acc[m] = (dds / seg["dur"] ** 2)[:, None] * d
            else:
                pos[m] = seg["p0"]
        zero = np.zeros(n)
        wax = np.where(world[:, None], ax, [0.0, 0.0, 1.0])
        bax = np.where(world[:, None], [0.0, 0.0, 1.0], ax)
        q, gyro = chain([
            ("rot", wax, np.where(world, th, zero), np.where(world, dth, zero)),
            ("const", q0),
            ("rot", bax, np.where(world, zero, th), np.where(world, zero, dth)),
        ], n)
        return Motion(pos=pos, vel=vel, acc=acc, quat=q, gyro=gyro,
                      extra={"segment": Categorical(codes, [sg["name"] for sg in self.segments]),
                             "reference_rate": ref})
