"""The live head in the Foxglove app: a WebSocket server (foxglove-sdk) fed by a live session.

What the thesis showed in Panda3D (§5.1, Appendix C: a model, its ``DizzyFixActor``, turned
by the device's roll, pitch and yaw, so that patients and physicians see the head motion in
real time; a head model here is our choice), published as standard
Foxglove messages so that the app's 3D panel shows the head turning and its Plot panel the
signals:

=================  ===================================  ==========================================
topic              message (encoding)                   content
=================  ===================================  ==========================================
``/tf``            foxglove.FrameTransform (protobuf)   ``world`` -> ``head`` per sample: the
                                                        sensor-to-ENU orientation (world = ENU,
                                                        head = the sensor's FLU frame)
``/head``          foxglove.SceneUpdate (protobuf)      a head model in the ``head`` frame (face
                                                        forward = +x, left ear +y, top +z),
                                                        frame-locked; re-sent every second for
                                                        clients that join later
``/imu``           JSON                                 per sample: accel (m/s^2), gyro (rad/s),
                                                        mag (uT), sample_index
``/rpy``           JSON                                 per sample: roll, pitch, yaw (deg), the
                                                        thesis's angles (``headmon.quat.to_rpy``)
``/live/pose``     JSON                                 per update (each packet): the newest
                                                        sample's index, time, quaternion, angles,
                                                        and ``arrival_ns`` / ``publish_ns`` (host
                                                        clock) for latency measurements
``/live/status``   JSON                                 the terminal view's numbers
``/live/log``      foxglove.Log (protobuf)              link events (disconnected, reconnected,
                                                        device restarted) for the Log panel
=================  ===================================  ==========================================

Log times are the samples' own time stamps (host clock via TIME_SYNC); the server binds to
the loopback address only (``127.0.0.1``) unless told otherwise.
"""
from __future__ import annotations

import json
import time

import numpy as np

from headmon.errors import ConfigError

_VEC = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
IMU_SCHEMA = {"type": "object", "properties": {"sample_index": {"type": "integer"}, "accel": _VEC, "gyro": _VEC,
                                               "mag": _VEC}}
RPY_SCHEMA = {"type": "object", "properties": {"roll": {"type": "number"}, "pitch": {"type": "number"},
                                               "yaw": {"type": "number"}}}
POSE_SCHEMA = {"type": "object", "properties": {
    "sample_index": {"type": "integer"}, "t_ns": {"type": "integer"}, "arrival_ns": {"type": "integer"},
    "publish_ns": {"type": "integer"}, "source": {"type": "string"},
    "quat": {"type": "object", "properties": {k: {"type": "number"} for k in "wxyz"}}, "rpy_deg": RPY_SCHEMA}}
STATUS_SCHEMA = {"type": "object"}


def _ts(t_ns: int):
    from foxglove.messages import Timestamp
    t = int(t_ns)
    return Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000)


def head_scene(t_ns: int):
    """SceneUpdate with the head model (metres, in the ``head`` frame, frame-locked)."""
    from foxglove.messages import (ArrowPrimitive, Color, CubePrimitive, Pose, Quaternion, SceneEntity, SceneUpdate,
                                   SpherePrimitive, TextPrimitive, Vector3)

    def pose(x=0.0, y=0.0, z=0.0):
        return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))

    skin = Color(r=0.93, g=0.78, b=0.65, a=1.0)
    dark = Color(r=0.2, g=0.2, b=0.25, a=1.0)
    ent = SceneEntity(
        timestamp=_ts(t_ns), frame_id="head", id="head", frame_locked=True,
        spheres=[SpherePrimitive(pose=pose(), size=Vector3(x=0.20, y=0.16, z=0.23), color=skin),          # skull
                 SpherePrimitive(pose=pose(0.09, 0.035, 0.03), size=Vector3(x=0.025, y=0.025, z=0.02),
                                 color=dark),                                                             # eyes
                 SpherePrimitive(pose=pose(0.09, -0.035, 0.03), size=Vector3(x=0.025, y=0.025, z=0.02),
                                 color=dark)],
        cubes=[CubePrimitive(pose=pose(0.0, 0.085, 0.0), size=Vector3(x=0.04, y=0.015, z=0.06), color=skin),  # ears
               CubePrimitive(pose=pose(0.0, -0.085, 0.0), size=Vector3(x=0.04, y=0.015, z=0.06), color=skin)],
        arrows=[ArrowPrimitive(pose=pose(0.09, 0.0, 0.0), shaft_length=0.03, shaft_diameter=0.02,        # nose
                               head_length=0.03, head_diameter=0.035, color=Color(r=0.85, g=0.3, b=0.25, a=1.0))],
        texts=[TextPrimitive(pose=pose(0.0, 0.0, 0.17), billboard=True, font_size=14.0, scale_invariant=True,
                             color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text="headmon live")],
    )
    return SceneUpdate(entities=[ent])


class FoxglovePublisher:
    """Sink for :class:`headmon.live.session.LiveSession`: a Foxglove WebSocket server.

    ``port`` 0 picks a free port (see :attr:`port`). Each publisher has its own
    ``foxglove.Context``, so several sessions in one process do not share channels.
    """

    SCENE_EVERY_S = 1.0

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "headmon live"):
        import foxglove
        from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
        self.ctx = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.ctx)
        except Exception as e:   # address in use, permission
            raise ConfigError(f"Foxglove server: cannot listen on {host}:{port} ({e}); pick another "
                              f"--foxglove-port (0 = any free port) or pass --no-foxglove") from None
        self.host = host
        self.tf = FrameTransformChannel("/tf", context=self.ctx)
        self.scene = SceneUpdateChannel("/head", context=self.ctx)
        self.imu = foxglove.Channel("/imu", schema=IMU_SCHEMA, message_encoding="json", context=self.ctx)
        self.rpy = foxglove.Channel("/rpy", schema=RPY_SCHEMA, message_encoding="json", context=self.ctx)
        self.pose_ch = foxglove.Channel("/live/pose", schema=POSE_SCHEMA, message_encoding="json", context=self.ctx)
        self.status_ch = foxglove.Channel("/live/status", schema=STATUS_SCHEMA, message_encoding="json",
                                          context=self.ctx)
        from foxglove.channels import LogChannel
        self.log_ch = LogChannel("/live/log", context=self.ctx)
        self._scene_at = 0.0
        self.published = 0

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def pose(self, u):
        from foxglove.messages import FrameTransform, Quaternion, Vector3
        now = time.monotonic()
        t_last = int(u.t_ns[-1])
        if now - self._scene_at >= self.SCENE_EVERY_S:
            self.scene.log(head_scene(t_last), log_time=t_last)
            self._scene_at = now
        q = u.orientation
        zero = Vector3(x=0.0, y=0.0, z=0.0)
        # the newest sample first: it is what the latency is about
        last = len(q) - 1
        order = [last] + list(range(last))
        for k in order:
            t = int(u.t_ns[k])
            self.tf.log(FrameTransform(timestamp=_ts(t), parent_frame_id="world", child_frame_id="head",
                                       translation=zero, rotation=Quaternion(x=float(q[k, 1]), y=float(q[k, 2]),
                                                                             z=float(q[k, 3]), w=float(q[k, 0]))),
                        log_time=t)
            if k == last:
                r = np.rad2deg(u.rpy[k])
                self.pose_ch.log(json.dumps({
                    "sample_index": int(u.sample_index[k]), "t_ns": t, "arrival_ns": int(u.arrival_ns),
                    "publish_ns": time.time_ns(), "source": u.source,
                    "quat": {"w": float(q[k, 0]), "x": float(q[k, 1]), "y": float(q[k, 2]), "z": float(q[k, 3])},
                    "rpy_deg": {"roll": float(r[0]), "pitch": float(r[1]), "yaw": float(r[2])}}).encode(),
                    log_time=t)
        rpy = np.rad2deg(u.rpy)
        for k in range(len(q)):
            t = int(u.t_ns[k])
            self.rpy.log(json.dumps({"roll": float(rpy[k, 0]), "pitch": float(rpy[k, 1]),
                                     "yaw": float(rpy[k, 2])}).encode(), log_time=t)
            if u.gyro is not None:
                a, g, m = u.accel[k], u.gyro[k], u.mag[k]
                self.imu.log(json.dumps({"sample_index": int(u.sample_index[k]),
                                         "accel": {"x": float(a[0]), "y": float(a[1]), "z": float(a[2])},
                                         "gyro": {"x": float(g[0]), "y": float(g[1]), "z": float(g[2])},
                                         "mag": {"x": float(m[0]), "y": float(m[1]), "z": float(m[2])}}).encode(),
                             log_time=t)
        self.published += len(q)

    def status(self, d: dict):
        self.status_ch.log(json.dumps(d).encode())

    def event(self, kind, detail):
        from foxglove.messages import Log, LogLevel
        level = LogLevel.Warning if kind in ("disconnected", "device_restarted", "calibration_not_applied") \
            else LogLevel.Info
        text = f"{kind}: " + ", ".join(f"{k}={v}" for k, v in detail.items())
        self.log_ch.log(Log(timestamp=_ts(time.time_ns()), level=level, message=text, name="headmon live"))

    def close(self):
        try:
            self.server.stop()
        except Exception:
            pass
