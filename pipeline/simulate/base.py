"""What every scenario provides to the engine, and the pieces they share.

A scenario is an object with ``name``, ``stream_name`` (seeds its random streams),
``rate_hz``, ``n_samples``, ``earth_field`` (ENU uT), ``meta`` (JSON-able, merged into
``truth_meta``) and ``evaluate(t_s) -> Motion`` for any (N,) array of times in seconds since
the session start (the engine calls it chunk by chunk, at the true, jittered sample instants).

Earth field: Montreal (45.50 N, 73.57 W, 50 m), where the thesis was written (McGill
University, May 2012), from the World Magnetic Model WMM2010 at epoch 2011.5 (the middle of
the work's 2011-2012): total intensity 54.46 uT, inclination 70.59 deg (down), declination
14.90 deg west (-14.90): ENU (-4.65, 17.49, -51.36) uT. (Computed from the WMM2010
coefficients as published by NOAA/BGS; the IGRF's definitive DGRF 2010-2015 coefficients give
the same to 0.02 deg and 0.01 uT.)
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.errors import ConfigError
from headmon.simulate.kinematics import Motion, PoseSequence, chain, earth_field_enu, rotate_inverse

EARTH_FIELD_UT = earth_field_enu(54.46, 70.59, -14.90)
DEG = np.pi / 180.0


def pose_up(axis_up, heading, tilt=(0.0, 0.0)):
    """Sensor-to-ENU quaternion with sensor axis ``axis_up`` (3,) pointing up, rotated by
    ``heading`` rad about the vertical, then tilted by small (about world x, world y) angles."""
    a = np.asarray(axis_up, float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = np.cross(a, z)
    s = np.linalg.norm(c)
    if s < 1e-12:
        q = np.array([1.0, 0, 0, 0]) if a @ z > 0 else Q.from_axis_angle(np.array([1.0, 0, 0]), np.pi)
    else:
        q = Q.from_axis_angle(c / s, np.arctan2(s, a @ z))
    q = Q.mul(Q.from_axis_angle(z, heading), q)
    q = Q.mul(Q.from_axis_angle(np.array([1.0, 0, 0]), tilt[0]), q)
    q = Q.mul(Q.from_axis_angle(np.array([0.0, 1, 0]), tilt[1]), q)
    return Q.normalize(q)


def small_rotation(rng, sd_deg):
    """A random rotation with each rotation-vector component ~ N(0, sd_deg)."""
    return Q.from_rotvec(rng.normal(0, sd_deg * DEG, 3))


class Scenario:
    name = "base"
    rate_hz = 100.0
    earth_field = EARTH_FIELD_UT

    def __init__(self):
        self.meta = {}
        self.n_samples = 0
        self.stream_name = self.name

    def evaluate(self, t):  # pragma: no cover - interface
        raise NotImplementedError


class PoseScenario(Scenario):
    """A scenario driven by one :class:`PoseSequence` of the *head* (or of the device itself
    when ``mount`` is the identity): the sensor is ``q_sensor = q_head * mount``."""

    columns: tuple[str, ...] = ("segment",)

    def __init__(self, seq: PoseSequence, mount=(1.0, 0.0, 0.0, 0.0), duration=None, rate_hz=100.0):
        super().__init__()
        self.seq = seq
        self.rate_hz = float(rate_hz)
        self.mount = Q.normalize(np.asarray(mount, float))
        d = seq.duration if duration is None else float(duration)
        if d <= 0:
            raise ConfigError(f"--duration must be positive, got {d} s")
        self.n_samples = int(round(d * self.rate_hz))
        self.duration_s = d

    def evaluate(self, t):
        mo = self.seq.evaluate(t)
        q = Q.mul(mo["quat"], self.mount)
        mo["gyro"] = rotate_inverse(np.broadcast_to(self.mount, mo["quat"].shape), mo["gyro"])
        mo["quat"] = q
        mo["extra"] = {k: v for k, v in mo["extra"].items() if k in self.columns}
        return mo

    def segments_meta(self, start_time_ns=0):
        """Segments with their true start/end (s since start) and start/end pose of the head."""
        out = []
        for s in self.seq.segments:
            q_end = self.seq.evaluate(np.array([s["t0"] + s["dur"]]))["quat"][0]
            out.append({"name": s["name"], "kind": s["kind"], "t_start_s": s["t0"], "t_end_s": s["t0"] + s["dur"],
                        "quat_start": Q.mul(s["q0"], self.mount).tolist(),
                        "quat_end": Q.mul(q_end, self.mount).tolist(),
                        **{k: v for k, v in s["extra"].items() if k != "reference"}})
        return out


__all__ = ["Scenario", "PoseScenario", "Motion", "PoseSequence", "chain", "pose_up", "small_rotation",
           "EARTH_FIELD_UT", "DEG"]
