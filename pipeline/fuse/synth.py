"""Synthetic IMU streams with exact orientation truth, for tests and the fuse benchmark.

Vectorised (no per-sample loop), so a day (8.64 M samples) is made in seconds. The truth
is a smooth head-like motion -- yaw sweeping through several full turns (wrap-around),
pitch and roll nods up to about +-40 deg -- and the measurements follow from it exactly:
``gyro[k] = log(q[k-1]^-1 q[k]) / dt`` (the rate held over the step that leads to sample
k, VQF's convention), ``accel = R^T (g_up + a_lin)``, ``mag = R^T m_world``; then white
noise and a constant gyro bias are added.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon import quat as Q

MAG_ENU_UT = np.array([0.0, 20.0, -44.0])  # a mid-latitude field: 20 uT north, 44 uT down


@dataclass
class SynthImu:
    t_ns: np.ndarray
    sample_index: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    q_true: np.ndarray
    rate_hz: float
    gyro_bias: np.ndarray


def synthetic_imu(duration_s=60.0, rate_hz=100.0, seed=0, still_s=3.0, gyro_noise=0.003, accel_noise=0.03,
                  mag_noise=0.3, gyro_bias=(0.004, -0.003, 0.002), yaw_turns_per_min=2.0, amp_deg=40.0,
                  lin_acc=0.5, t0_ns=1_700_000_000_000_000_000):
    """A synthetic head-motion stream; units rad/s, m/s^2, uT; FLU sensor, ENU world."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    ramp = np.clip((t - still_s) / 2.0, 0.0, 1.0)  # still, then motion fades in over 2 s
    tm = np.maximum(t - still_s, 0.0)
    a = np.deg2rad(amp_deg)
    roll = ramp * a * 0.6 * np.sin(2 * np.pi * 0.23 * tm) * np.sin(2 * np.pi * 0.031 * tm + 0.4)
    pitch = ramp * a * np.sin(2 * np.pi * 0.37 * tm + 1.0) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.017 * tm))
    yaw = 0.3 + ramp * (2 * np.pi * yaw_turns_per_min / 60.0 * tm + 0.8 * np.sin(2 * np.pi * 0.11 * tm))
    q = Q.from_rpy(np.stack([roll, pitch, yaw], axis=1))
    dq = Q.mul(Q.conj(q[:-1]), q[1:])
    w = np.empty((n, 3))
    w[1:] = Q.to_rotvec(dq) * rate_hz
    w[0] = 0.0
    lin = ramp[:, None] * lin_acc * np.stack([np.sin(2 * np.pi * 1.7 * t), np.cos(2 * np.pi * 1.3 * t),
                                               0.5 * np.sin(2 * np.pi * 2.1 * t)], axis=1)
    acc = Q.rotate_inverse(q, np.array([0.0, 0.0, Q.GRAVITY]) + lin)
    mag = Q.rotate_inverse(q, MAG_ENU_UT)
    b = np.asarray(gyro_bias, dtype=float)
    gyro = w + b + rng.normal(0, gyro_noise, (n, 3))
    acc = acc + rng.normal(0, accel_noise, (n, 3))
    mag = mag + rng.normal(0, mag_noise, (n, 3))
    t_ns = t0_ns + np.round(t * 1e9).astype(np.int64)
    return SynthImu(t_ns, np.arange(n, dtype=np.int64), gyro, acc, mag, q, float(rate_hz), b)
