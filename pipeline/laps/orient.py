"""Skating-aware orientation: remove the track's centripetal acceleration, fuse again.

A general orientation filter (VQF, the complementary and Kalman filters of thesis §2.3.3
and §4.5.2) takes the accelerometer's low-frequency direction for "up". In a short-track
curve the skater's head accelerates towards the curve centre at ``v^2 / r`` — 0.5 to 1 g at
7-9 m/s on an 8.5 m radius — for several seconds, so the filter tilts "up" towards the
outside of the curve: the inclination error of VQF on simulated skating is about 14 deg,
and the roll and pitch of thesis §5.3.2 (its Figure 5.8) and the forward acceleration used
for the speed (§5.3.3) inherit it.

This stage knows what the general filter does not: where on the track the skater is and
how fast (:mod:`headmon.laps.speed`), hence the skater's acceleration in the world frame::

    a_track = dv/dt T + a_c N        (tangential + centripetal)

with ``T`` the direction of travel and ``N`` its left normal (ENU, horizontal). Two models
of the centripetal part (``LapsParams.centripetal``):

- ``"yaw"`` (default): ``a_c = v omega`` with ``omega`` the world yaw rate of the head
  low-passed below the stroke rate (on average the head turns with the direction of travel),
  and ``T`` along the low-passed head heading. Needs the speed only, not the position, and
  follows the skater's actual line (wider or tighter than the measured line);
- ``"track"``: ``a_c = kappa(s) v^2`` with the track curvature at the estimated position
  (:class:`headmon.laps.track.Track`), and ``T`` the track's tangent angle plus the rink's
  orientation in ENU, estimated as the circular mean of (head heading - track tangent)
  low-passed over about a lap (``rink_window_s``), so the head's own yaw sway averages out
  and a drifting 6-axis heading is followed.

The specific force the accelerometer should read without that acceleration is

    f' = f - R^T a_track

and the orientation filter runs again on ``f'`` (same method and tuning).

Expressing ``a_track`` in the sensor frame needs a rotation ``R``. The previous pass's
orientation carries the very tilt error being corrected (``(R_true^T - R_prev^T) a_track``
is of the order ``|a_track| x tilt error``). Instead ``R`` is solved
per sample (:func:`solve_tilt`) from the first pass's **heading** ``psi`` alone plus the one
vector pair the physics gives: the measured specific force ``f`` must point along
``a_track - g_world`` once rotated to ENU. With ``R = Rz(psi) Ry(theta) Rx(phi)``
(the z-y'-x'' angles of ``headmon.quat``) that is two equations for roll and pitch::

    w = Rz(psi)^T (a_track - g_world) / |.|,   u = f / |f|
    (Rx(phi) u)_y = w_y        ->  phi = gamma -+ arccos(w_y / rho),  rho, gamma = polar(u_y, u_z)
    Ry(theta) Rx(phi) u = w    ->  theta = atan2(v_z, v_x) - atan2(w_z, w_x),  v = Rx(phi) u

(the root nearest the first pass's roll is taken). Without ``a_track`` this is the
accelerometer tilt of ``headmon.fuse.align.roll_pitch_from_accel`` (eq. 12 and
the exact Euler form of eq. 11, not eq. 11 as printed). The per-sample solution carries the stroke and
sway accelerations the model does not know; the orientation filter fed with ``f'``
smooths them exactly as it smooths any accelerometer. So ``f' = f - R_solved^T a_track``
has no contraction problem: one skating-aware pass removes the centripetal error.
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q


def rink_heading(t_s, yaw, tangent, rate_hz, window_s=30.0):
    """Per-sample rotation (rad) of the track frame in ENU: low-passed circular mean of
    ``yaw - tangent`` (both rad) over about ``window_s``."""
    from headmon.laps.halflaps import lowpass

    d = np.asarray(yaw) - np.asarray(tangent)
    c = lowpass(np.cos(d), rate_hz, 1.0 / window_s)
    s = lowpass(np.sin(d), rate_hz, 1.0 / window_s)
    return np.arctan2(s, c)


def track_acceleration(theta_world, centripetal, dv_dt):
    """ENU acceleration (N, 3) of a skater moving in direction ``theta_world`` (rad, ENU,
    counter-clockwise from east) with tangential acceleration ``dv_dt`` (m/s^2) and signed
    ``centripetal`` acceleration (m/s^2, positive = towards the left: ``kappa v^2`` with the
    signed curvature, or ``v omega`` with the yaw rate of the direction of travel)."""
    c, s = np.cos(theta_world), np.sin(theta_world)
    T = np.stack([c, s, np.zeros_like(c)], axis=-1)
    N = np.stack([-s, c, np.zeros_like(c)], axis=-1)
    return np.asarray(dv_dt)[:, None] * T + np.asarray(centripetal)[:, None] * N


def corrected_specific_force(q, accel, a_track_world):
    """``f - R(q)^T a_track``: the accelerometer (sensor frame) minus the track acceleration."""
    return np.asarray(accel, dtype=float) - Q.rotate_inverse(q, a_track_world)


def solve_tilt(yaw, accel, a_track_world):
    """Per-sample sensor-to-ENU quaternions with heading ``yaw`` (rad) whose tilt makes the
    measured specific force ``accel`` (N, 3, sensor frame) point along ``a_track_world - g``
    (see the module docs). Returns (N, 4)."""
    yaw = np.asarray(yaw, dtype=float)
    w_world = np.asarray(a_track_world, dtype=float) + np.array([0.0, 0.0, Q.GRAVITY])
    c, s = np.cos(yaw), np.sin(yaw)
    # heading frame: Rz(yaw)^T w
    wx = c * w_world[:, 0] + s * w_world[:, 1]
    wy = -s * w_world[:, 0] + c * w_world[:, 1]
    wz = w_world[:, 2]
    wn = np.sqrt(wx * wx + wy * wy + wz * wz)
    wx, wy, wz = wx / wn, wy / wn, wz / wn
    u = np.asarray(accel, dtype=float)
    un = np.linalg.norm(u, axis=1)
    un = np.where(un > 1e-9, un, 1.0)
    ux, uy, uz = u[:, 0] / un, u[:, 1] / un, u[:, 2] / un
    rho = np.hypot(uy, uz)
    gamma = np.arctan2(uz, uy)
    # uy cos(phi) - uz sin(phi) = rho cos(phi + gamma) = wy
    ac = np.arccos(np.clip(wy / np.where(rho > 1e-9, rho, 1.0), -1.0, 1.0))
    cands = np.stack([ac - gamma, -ac - gamma], axis=1)
    # prefer the root with the sensor's up axis up (|roll| < 90 deg when z is up-ish)
    cands = np.mod(cands + np.pi, 2 * np.pi) - np.pi
    pick = np.argmin(np.abs(cands), axis=1)
    phi = cands[np.arange(len(phi_ := cands)), pick]
    del phi_
    cp, sp = np.cos(phi), np.sin(phi)
    vx = ux
    vz = uy * sp + uz * cp
    theta = np.arctan2(vz, vx) - np.arctan2(wz, wx)
    theta = np.mod(theta + np.pi, 2 * np.pi) - np.pi
    return Q.from_rpy(np.stack([phi, theta, yaw], axis=1))
