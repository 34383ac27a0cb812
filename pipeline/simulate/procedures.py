"""Scenarios made of still poses and deliberate rotations: static, calibration, dizzyfix.

static (thesis §4.1.4, Table 4.2)
    The device lies still on a table (level within ~1 deg, random heading) for ``duration``
    seconds (default 500 s = the thesis's 50 000 samples at 100 Hz). Truth is exactly still;
    everything the readings show is the sensor model (noise, quantisation, bias drift).

calibration (thesis §4.1.1-4.1.3, plus a session without equipment)
    ``part`` selects one recording; the thesis made them separately, and that is what a
    calibration engineer expects, so ``headmon simulate calibration -o DIR`` writes one
    session folder per part (DIR/six-pose, DIR/turntable, DIR/mag, DIR/multi-pose). All
    parts with the same seed are the *same device* (same error parameters). The library's
    default, ``part="combined"``, gives one session with every part back to back (segment
    names prefixed by the part, e.g. ``turntable/x-10Hz``).

    - six-pose: x up, x down, y up, y down, z up, z down (§4.1.1), 30 s each (the thesis's
      3000 samples), 4 s turns between, each pose level within sd 0.2 deg (spirit level).
    - turntable: for each sensor axis, the device clamped with that axis on the (vertical)
      table axis (clamp error sd 0.3 deg, 2 cm from the axis), oscillated at 1, 2 and 10 Hz
      with rate amplitudes 38, 35 and 90 deg/s (§4.1.2; the table's limit is 100 deg/s, 10 Hz),
      15/15/10 s each with 1 s amplitude ramps and 4 s still between. The optical reference
      gyroscope's rate about the table axis is the truth column ``reference_rate`` (rad/s);
      ``reference_axis`` names the sensor axis on the table axis (also in ``reference.csv``).
    - mag: device level, z up, turned by hand on a table about the vertical: start 130 deg
      (compass heading, i.e. ENU yaw -40 deg), 300 deg clockwise, 600 deg counter-clockwise,
      300 deg clockwise back to the start (§4.1.3), at about 40-45 deg/s, 4 s still between.
    - multi-pose: ``poses`` (default 16, at least 9) still poses spread over the sphere
      (spherical Fibonacci directions of the up axis, random heading, jitter), 6 s each, with
      3 s hand-held turns between (the head position moves too) — calibration without equipment.

dizzyfix (thesis §5.1)
    The Epley repositioning manoeuvre for the right (or left) posterior canal, as described in
    the AAO-HNS clinical practice guideline for BPPV (Bhattacharyya et al. 2017): sit upright;
    turn the head 45 deg toward the affected ear; lie back quickly with the head 20 deg below
    horizontal (rotation about the hips, so the head travels); hold 30 s; turn the head 90 deg
    to the other side; hold 30 s; roll onto that side turning the head a further 90 deg (nose
    45 deg down); hold 30 s; sit up with the chin tucked 25 deg; hold. The device sits on the
    head a few degrees off its axes (sd 3 deg).
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.errors import ConfigError
from headmon.simulate import CALIBRATION_PARTS as CAL_PARTS   # the one list, also the command's --part
from headmon.simulate.base import DEG, PoseScenario, PoseSequence, pose_up, small_rotation
from headmon.simulate.kinematics import Categorical

AXES = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}
TABLE_Z = 0.75  # m, table height


def _rng(seed, name):
    import zlib
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode()), 1]))


# ------------------------------------------------------------------------- static
class Static(PoseScenario):
    name = "static"

    def __init__(self, seed=0, duration=None, rate_hz=100.0):
        rng = _rng(seed, "static")
        q0 = pose_up([0, 0, 1], rng.uniform(-np.pi, np.pi), tilt=rng.normal(0, 1.0 * DEG, 2))
        seq = PoseSequence(q0, p0=(0.0, 0.0, TABLE_Z))
        d = 500.0 if duration is None else float(duration)
        seq.hold("still", d)
        super().__init__(seq, duration=d, rate_hz=rate_hz)
        self.stream_name = "static"
        self.meta = {"static": {"quat": q0.tolist(), "duration_s": d,
                                "doc": "device still on a table; truth exactly still"}}


# -------------------------------------------------------------------- calibration
def _goto(seq, name, dur, q, p1=None):
    """Turn (and move) to a pose; the very first pose of a session is simply where it starts."""
    if not seq.segments:
        seq.q = Q.normalize(np.asarray(q, float))
        if p1 is not None:
            seq.p = np.asarray(p1, float)
        return None
    return seq.to_pose(name, dur, q, p1=p1)


def _six_pose(seq, rng, prefix=""):
    order = [("x_up", [1, 0, 0]), ("x_down", [-1, 0, 0]), ("y_up", [0, 1, 0]), ("y_down", [0, -1, 0]),
             ("z_up", [0, 0, 1]), ("z_down", [0, 0, -1])]
    poses = []
    for _i, (name, up) in enumerate(order):
        q = pose_up(up, rng.uniform(-np.pi, np.pi), tilt=rng.normal(0, 0.2 * DEG, 2))
        _goto(seq, f"{prefix}turn-to-{name}", 4.0, q)
        seq.hold(f"{prefix}{name}", 30.0, axis_up=name[0], sign=1 if name.endswith("up") else -1)
        poses.append({"name": name, "quat": q.tolist(), "axis_up_sensor": up})
    return poses


def _turntable(seq, rng, prefix=""):
    tests = []
    for ax_name in ("x", "y", "z"):
        q = pose_up(AXES[ax_name], rng.uniform(-np.pi, np.pi))
        q = Q.mul(small_rotation(rng, 0.3), q)  # clamp error: the axis is not exactly on the table axis
        p = np.array([0.0, 0.0, TABLE_Z])
        _goto(seq, f"{prefix}mount-{ax_name}", 5.0, q, p1=p)
        seq.hold(f"{prefix}{ax_name}-still", 4.0)
        arm = rng.uniform(-np.pi, np.pi)
        center = p - 0.02 * np.array([np.cos(arm), np.sin(arm), 0.0])
        for f, amp, dur in ((1.0, 38.0, 15.0), (2.0, 35.0, 15.0), (10.0, 90.0, 10.0)):
            name = f"{prefix}{ax_name}-{f:g}Hz"
            seq.oscillate(name, dur, [0, 0, 1], amp * DEG, f, ramp=1.0, frame="world", center=center,
                          reference=True, reference_axis=ax_name, freq_hz=f, amplitude_dps=amp)
            seq.hold(f"{prefix}{ax_name}-{f:g}Hz-still", 4.0)
            tests.append({"segment": name, "sensor_axis": ax_name, "freq_hz": f, "amplitude_dps": amp,
                          "duration_s": dur, "quat_mounted": q.tolist(), "lever_arm_m": 0.02})
    return tests


def _mag(seq, rng, prefix=""):
    yaw0 = (90.0 - 130.0) * DEG  # compass 130 deg (clockwise from north) -> ENU yaw
    q = pose_up([0, 0, 1], yaw0, tilt=rng.normal(0, 0.3 * DEG, 2))
    _goto(seq, f"{prefix}place", 4.0, q, p1=(0.0, 0.0, TABLE_Z))
    seq.hold(f"{prefix}start-130deg", 5.0)
    turns = [("cw-300", -300.0, 7.0), ("ccw-600", 600.0, 14.0), ("cw-300-back", -300.0, 7.5)]
    for name, ang, dur in turns:
        seq.rotate(f"{prefix}{name}", dur, [0, 0, 1], ang * DEG, frame="world", turn_deg=ang)
        seq.hold(f"{prefix}{name}-still", 4.0)
    return {"start_heading_deg_compass": 130.0, "start_yaw_enu_deg": -40.0,
            "turns_deg_ccw_positive": [t[1] for t in turns]}


def _fibonacci(n):
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    r = np.sqrt(1 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


from headmon.simulate.limits import MIN_POSES  # noqa: E402  (calibrate fit --method multi-pose accepts 9)


def _multi_pose(seq, rng, poses=16, prefix=""):
    if poses < MIN_POSES:
        raise ConfigError(f"--poses (poses): multi-pose calibration needs at least {MIN_POSES} still poses, got {poses}")
    ups = _fibonacci(poses)
    ups = ups[rng.permutation(poses)]
    out = []
    p = np.array([0.0, 0.0, 1.0])
    for k, up in enumerate(ups):
        up = up + rng.normal(0, 0.1, 3)
        q = pose_up(up, rng.uniform(-np.pi, np.pi))
        p = np.array([0.0, 0.0, 1.0]) + rng.normal(0, 0.05, 3)
        _goto(seq, f"{prefix}turn-{k:02d}", 3.0, q, p1=p)
        seq.hold(f"{prefix}pose-{k:02d}", 6.0)
        out.append({"name": f"pose-{k:02d}", "quat": q.tolist(), "position": p.tolist()})
    return out


class Calibration(PoseScenario):
    name = "calibration"
    columns = ("segment", "reference_rate", "reference_axis")

    def __init__(self, seed=0, part="combined", poses=16, rate_hz=100.0, duration=None):
        if duration is not None:
            raise ConfigError("calibration sessions have a fixed length; --duration does not apply "
                              "(choose a part with --part)")
        parts = CAL_PARTS if part == "combined" else (part,)
        for p in parts:
            if p not in CAL_PARTS:
                raise ConfigError(f"unknown calibration part {p!r}; choose one of {', '.join(CAL_PARTS)} or combined")
        seq = PoseSequence(np.array([1.0, 0, 0, 0]), p0=(0.0, 0.0, TABLE_Z))
        meta = {"calibration_parts": list(parts), "part": part}
        for p in parts:
            rng = _rng(seed, f"calibration/{p}")
            prefix = f"{p}/" if part == "combined" else ""
            if p == "six-pose":
                meta["six_pose"] = _six_pose(seq, rng, prefix)
            elif p == "turntable":
                meta["turntable"] = _turntable(seq, rng, prefix)
            elif p == "mag":
                meta["mag_rotation"] = _mag(seq, rng, prefix)
            else:
                meta["multi_pose"] = _multi_pose(seq, rng, poses, prefix)
        seq.hold("end", 3.0)
        super().__init__(seq, rate_hz=rate_hz)
        self.part = part
        self.stream_name = f"calibration/{part}"
        self._axis_code = np.array(["xyz".find(s["extra"].get("reference_axis", "-")) + 1 for s in seq.segments],
                                   dtype=np.int32)
        meta["segments"] = self.segments_meta()
        meta["reference"] = {"column": "reference_rate_rad_s", "axis_column": "reference_axis",
                             "doc": "turntable reference rate about the table axis (rad/s); the sensor axis "
                                    "named in reference_axis is (nearly) on that axis"}
        self.meta = meta

    def evaluate(self, t):
        mo = super().evaluate(t)
        seg = mo["extra"]["segment"]
        mo["extra"]["reference_axis"] = Categorical(self._axis_code[seg.codes], ["", "x", "y", "z"])
        return mo


# ------------------------------------------------------------------------ dizzyfix
class Dizzyfix(PoseScenario):
    name = "dizzyfix"

    def __init__(self, seed=0, side="right", repeats=1, duration=None, rate_hz=100.0):
        if side not in ("right", "left"):
            raise ConfigError(f"--side (side) must be right or left, got {side!r}")
        if isinstance(repeats, bool) or int(repeats) != repeats or repeats < 1:
            raise ConfigError(f"--repeats (repeats) must be a whole number >= 1, got {repeats!r}")
        rng = _rng(seed, "dizzyfix")
        s = -1.0 if side == "right" else 1.0   # yaw toward the affected ear (right = negative ENU yaw)
        z, y = np.array([0, 0, 1.0]), np.array([0, 1.0, 0])
        seat = np.array([0.0, 0.0, 1.25])      # head centre when sitting on the couch
        hip = np.array([0.0, 0.0, 0.60])
        seq = PoseSequence(np.array([1.0, 0, 0, 0]), p0=seat)
        for r in range(int(repeats)):
            pre = f"{r + 1}/" if repeats > 1 else ""
            seq.hold(f"{pre}sit", 10.0 + rng.uniform(0, 2))
            seq.rotate(f"{pre}turn-45", 1.5, z, s * 45 * DEG, frame="world")
            seq.hold(f"{pre}turned", 5.0)
            # lie back about the hips (world y: the patient faces east, +x), head 20 deg below horizontal
            seq.rotate(f"{pre}lie-back", 2.0, y, -110 * DEG, frame="world", center=hip)
            seq.hold(f"{pre}hanging", 30.0)
            long_axis = Q.rotate(Q.from_axis_angle(y, -110 * DEG), z)  # the body's head-ward axis, now
            seq.rotate(f"{pre}turn-90", 2.0, long_axis, -s * 90 * DEG, frame="world")
            seq.hold(f"{pre}turned-other", 30.0)
            seq.rotate(f"{pre}roll-side", 3.0, long_axis, -s * 90 * DEG, frame="world")
            seq.hold(f"{pre}side", 30.0)
            q_sit = Q.from_rpy(np.array([0.0, 25 * DEG, -s * 90 * DEG]))
            seq.to_pose(f"{pre}sit-up", 3.0, q_sit, p1=seat + np.array([0, -s * 0.3, 0]))
            seq.hold(f"{pre}sit-chin-down", 30.0)
            seq.to_pose(f"{pre}head-up", 2.0, Q.from_rpy(np.array([0.0, 0.0, 0.0])), p1=seat)
        seq.hold("rest", 10.0)
        mount = small_rotation(rng, 3.0)
        d = seq.duration if duration is None else float(duration)
        if d > seq.duration:
            seq.hold("rest-more", d - seq.duration)
        super().__init__(seq, mount=mount, duration=d, rate_hz=rate_hz)
        self.stream_name = "dizzyfix"
        self.meta = {"dizzyfix": {"manoeuvre": "Epley", "side": side, "repeats": int(repeats),
                                  "mount_quat_sensor_to_head": mount.tolist(),
                                  "segments": self.segments_meta()}}
