"""Gravity removal without a fused orientation, and the ear-worn walking data (eargait).

For recordings from other devices (for instance the hearing-aid IMU of the eargait data
set), whose frame is not FLU and that have no ``/orientation``, this module gives:

- :func:`mount_rotation`: a constant rotation from the device frame onto FLU, estimated
  from the data: +z is the mean direction of the specific force (up), +x the horizontal
  direction along which the step-band acceleration varies most (anterior-posterior during
  walking). The sign of x (forward or backward) is not resolved; no classification feature
  depends on it (they use world vertical and horizontal magnitudes).
- :func:`tilt_orientation`: a simple tilt estimate, the thesis's "adjusted according to the
  tilt angles" (§5.2.1): gravity's direction is the zero-phase low-pass of the
  accelerometer, and the orientation is the smallest rotation taking it to +z (heading
  left at zero, so only the world vertical and the horizontal plane are meaningful).
- :func:`gravity_free`: accel (device frame) -> gravity-free ENU acceleration, FLU gyro
  and the orientation.
- :func:`load_eargait`: one recording of ``eargait/mat_files/{slow,normal,fast}/data_{left,right}.mat``
  in SI units with its walking bouts.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import signal

from headmon import quat as Q
from headmon.errors import DegenerateInput, InputError

Z = np.array([0.0, 0.0, 1.0])


def quat_from_two_vectors(u, v=Z):
    """Smallest rotation (w,x,y,z) taking unit vectors ``u`` (..., 3) onto ``v``."""
    u = np.asarray(u, float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    v = np.broadcast_to(np.asarray(v, float), u.shape)
    w = 1.0 + np.sum(u * v, axis=-1, keepdims=True)
    xyz = np.cross(u, v)
    q = np.concatenate([w, xyz], axis=-1)
    # antiparallel: rotate by pi about any axis perpendicular to u
    bad = w[..., 0] < 1e-9
    if np.any(bad):
        q[bad] = np.array([0.0, 1.0, 0.0, 0.0])
    return Q.normalize(q)


def mount_rotation(accel, fs, band_hz=(0.5, 3.0)):
    """Constant rotation (4,) device frame -> FLU (see the module docstring)."""
    a = np.asarray(accel, float)
    up = a.mean(axis=0)
    if np.linalg.norm(up) < 1e-6:
        raise DegenerateInput("cannot find 'up': the mean acceleration is zero (gravity-free input?)")
    q0 = quat_from_two_vectors(up)
    lev = Q.rotate(q0, a)
    sos = signal.butter(2, band_hz, btype="band", fs=fs, output="sos")
    h = signal.sosfiltfilt(sos, lev[:, :2], axis=0)
    C = h.T @ h
    evals, evecs = np.linalg.eigh(C)
    ax = evecs[:, np.argmax(evals)]
    theta = np.arctan2(ax[1], ax[0])
    qz = Q.from_axis_angle(Z, -theta)
    return Q.normalize(Q.mul(qz, q0))


def tilt_orientation(accel_flu, fs, cutoff_hz=0.3):
    """Per-sample orientation (N, 4) body -> world from a low-passed gravity direction."""
    a = np.asarray(accel_flu, float)
    sos = signal.butter(2, cutoff_hz, btype="low", fs=fs, output="sos")
    g = signal.sosfiltfilt(sos, a, axis=0)
    return quat_from_two_vectors(g)


def gravity_free(accel, gyro, fs, mount=None, cutoff_hz=0.3):
    """Device-frame accel (m/s^2) and gyro (rad/s) -> ``(accel_world, gyro_flu, quat, mount)``.

    accel_world: (N, 3) ENU minus gravity, m/s^2; gyro_flu: (N, 3) rad/s body FLU;
    quat: (N, 4) FLU -> ENU (zero heading); mount: the device -> FLU rotation used.
    """
    if mount is None:
        mount = mount_rotation(accel, fs)
    a = Q.rotate(mount, np.asarray(accel, float))
    g = Q.rotate(mount, np.asarray(gyro, float))
    q = tilt_orientation(a, fs, cutoff_hz)
    aw = Q.rotate(q, a) - np.array([0.0, 0.0, Q.GRAVITY])
    return aw, g, q, mount


def load_eargait(root, speed="normal", side="left"):
    """One eargait recording: dict ``t_ns`` (int64, from 0), ``accel`` (N,3) m/s^2 and ``gyro``
    (N,3) rad/s in the hearing-aid frame, ``fs`` (Hz) and ``bouts`` [(start, stop) samples]."""
    import csv

    import scipy.io as sio

    root = Path(root)
    mat = root / "mat_files" / speed / f"data_{side}.mat"
    if not mat.exists():
        raise InputError(f"{mat}: no such file (expected eargait/mat_files/{{slow,normal,fast}}/data_{{left,right}}.mat)")
    m = sio.loadmat(mat, squeeze_me=True, struct_as_record=False)
    d = m["deviceData"]
    recs = d.data
    fs = float(d.metaInfo.fs)
    A = np.array([[e.x, e.y, e.z] for e in recs], float) * Q.GRAVITY  # g -> m/s^2
    G = np.radians(np.array([[e.hiGyrX, e.hiGyrY, e.hiGyrZ] for e in recs], float))  # deg/s -> rad/s
    t = np.array([e.t for e in recs], float)
    bouts = []
    with open(root / "mat_files" / "walking_bout_indices.csv", newline="") as f:
        for r in csv.DictReader(f):
            if r["speed"] == speed:
                bouts.append((int(r["start"]), int(r["stop"])))
    return {"t_ns": np.round(t * 1e9).astype(np.int64), "accel": A, "gyro": G, "fs": fs, "bouts": bouts,
            "path": str(mat)}
