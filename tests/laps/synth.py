"""A small synthetic skating session for unit tests that must not depend on the simulator.

The skater follows the :class:`headmon.laps.track.Track` skating line at a speed profile
(standing start, cruise, cool-down); the head points along the direction of travel, leans
into the curves and sways sideways once per stride. Specific force and gyro come from
finite differences (good enough for the detector and filter unit tests; the accuracy tests
use ``headmon.simulate``).
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.laps.track import Track

G = np.array([0.0, 0.0, -Q.GRAVITY])


def skate_arrays(track=Track(), half_laps=8, v_cruise=8.0, rate=100.0, seed=0, noise=0.0, still_s=5.0,
                 rink_yaw=0.3, sway=0.8, stride_hz=0.7):
    rng = np.random.default_rng(seed)
    L2 = track.half_lap_m
    # distance profile: still, accelerate over 4 s to cruise, cruise with per-half-lap variation, decelerate
    n_still = int(still_s * rate)
    dt = 1 / rate
    vs = v_cruise * (1 + 0.06 * rng.standard_normal(half_laps + 2))
    t_list, v_list = [], []
    # standing start at the start line (start_offset), accelerate
    v = 0.0
    d = 0.0
    total = (track.half_lap_m - track.start_offset_m % track.half_lap_m) + half_laps * L2 + 10
    vv = []
    while d < total:
        tt = len(vv) * dt
        k = int(max(0, d - (L2 - track.start_offset_m % L2)) // L2) + 1
        target = vs[min(k, len(vs) - 1)]
        v = min(target, v + 3.0 * dt) if v < target else max(target, v - 0.5 * dt)
        if d > total - 15:
            v = max(1.0, v - 1.5 * dt)
        vv.append(v)
        d += v * dt
    vv = np.array(vv)
    v_all = np.concatenate([np.zeros(n_still), vv, np.zeros(n_still)])
    from scipy.ndimage import gaussian_filter1d
    v_all = gaussian_filter1d(v_all, 0.3 * rate)
    n = len(v_all)
    t = np.arange(n) * dt
    dist = np.concatenate([[0], np.cumsum(0.5 * (v_all[1:] + v_all[:-1]) * dt)])
    s = np.mod(track.start_offset_m + dist, track.length_m)
    xy = track.xy(s)
    c, sn = np.cos(rink_yaw), np.sin(rink_yaw)
    pos = np.column_stack([c * xy[:, 0] - sn * xy[:, 1], sn * xy[:, 0] + c * xy[:, 1], np.zeros(n)])
    # lateral sway of the head at the stride rate
    theta = track.tangent_angle(s) + rink_yaw
    th_u = np.unwrap(theta)
    from scipy.ndimage import gaussian_filter1d as gf
    th_s = gf(th_u, 0.2 * rate)
    left = np.column_stack([-np.sin(th_s), np.cos(th_s), np.zeros(n)])
    moving = np.clip(v_all / 3, 0, 1)
    sw = sway * moving * np.sin(2 * np.pi * stride_hz * t) / (2 * np.pi * stride_hz) ** 2
    pos = pos + left * sw[:, None]
    pos = gf(pos, 0.05 * rate, axis=0)
    vel = np.gradient(pos, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    kappa = gf(track.curvature(s), 0.3 * rate)
    lean = np.arctan2(kappa * v_all ** 2, Q.GRAVITY) * 0.8
    roll = -lean * track.direction  # lean into the curve (left = negative roll about x forward)
    pitch = np.radians(25) * moving
    rpy = np.column_stack([roll, pitch, th_s + 0.1 * np.sin(2 * np.pi * stride_hz * t) * moving])
    q = Q.from_rpy(rpy)
    f = Q.rotate_inverse(q, acc - G)
    dq = Q.mul(Q.conj(q[:-1]), q[1:])
    w = Q.to_rotvec(dq) / dt
    gyro = np.vstack([w, w[-1:]])
    accel = f + noise * rng.standard_normal((n, 3))
    gyro = gyro + noise * 0.05 * rng.standard_normal((n, 3))
    t_ns = 1_600_000_000_000_000_000 + np.round(t * 1e9).astype(np.int64)
    # true half-lap boundaries: curve exits
    k_exit = np.flatnonzero(np.diff(np.floor((dist + track.start_offset_m) / L2)) > 0) + 1
    return dict(t_ns=t_ns, gyro=gyro, accel=accel, quat=q, speed=v_all, dist=dist, s=s, boundaries=t[k_exit])
