"""The ``activities`` scenario: bouts of the thesis's daily activities (§5.2) for several subjects.

Walking, running, sprinting, biking, driving and jumping, with still periods ("still") between
bouts, in which the subject turns to a new heading and changes posture (standing, sitting on a
bike or in a car). Subjects take turns wearing the one device (each with their own mounting
offset; the hand-over is a smooth movement, so orientation and rates stay continuous).

Head motion per bout, in the bout's heading frame, all in closed form (see kinematics):

- vertical: a periodic *acceleration* shape per step (Fourier series, 12 harmonics, none above
  30 Hz, i.e. below the 50 Hz Nyquist limit of the 100 Hz sensors), scaled so
  its peak equals the subject's peak; position is its double integral, so gravity-compensated
  vertical acceleration is exactly that shape (times a slow +-8 % step-to-step amplitude
  modulation and a +-4 % cadence modulation, which give the features their spread).
  Peaks are *upward* (ENU) maxima; the thesis's Figure 5.2 calls them "local minima" (it
  does not say why; our reading is that its vertical axis pointed down).

  * walk: one dominant peak per step (heel strike into double support), a small secondary
    bump (< 35 %) in single support. Peak: thesis Table 5.1, 369 mg, sd 102 mg (subject
    means sd 60 mg, step-to-step the rest). Step rate 1.7-2.1 Hz (0.48-0.59 s), speed
    1.1-1.5 m/s. The real ear-worn walking recording in tests/data/eargait shows upward
    peaks of 450 +- 180 mg at 0.50-0.55 s, so this is realistic. Note: Table 5.1's walking
    "period" (264 ms) is about half a step; read it as peak-to-trough time, not step time.
  * run: the double extremum of Figure 5.2 — heel-strike impact peak and, 70-90 ms later, the
    larger push-off (active) peak — then the flight phase (-0.55 to -0.65 g: a periodic
    vertical motion has zero mean acceleration, so with a 1 g peak and a 45 % stance the
    flight cannot be deeper; the head is also cushioned by the neck).
    Peak: Table 5.1, 1043 mg, sd 111 mg; step period 356 ms sd 32 ms (2.6-3.1 Hz), 2.8-3.8 m/s.
  * sprint: as run, 3.5-4.2 steps/s, 5.5-7.5 m/s, peak 1.6-2.0 g, head pitched 15 deg down.
  * jump: two-footed hops in place, 1.8-2.4 Hz, landing peak 2.5-3 g, flight about -1.4 g
    relative to the mean (i.e. close to free fall once the 1 g mean is accounted for).
  * bike: pedalling 70-90 rpm (head bounce at twice the cadence, 40 mg) plus road vibration
    (6 tones 6-25 Hz, 45 mg RMS), 4.5-7 m/s, head pitched 20 deg down, sitting height.
  * drive: seated, 10-20 m/s with slow speed changes (+-0.5 m/s^2), road vibration (2-15 Hz,
    25 mg RMS), glances (head yaw +-30 deg, every ~12 s); the car body adds a static
    magnetic disturbance of 10-25 uT (ramped in as the subject gets in).
- lateral sway at the stride rate (half the step rate), forward surge at the step rate,
  head pitch/roll/yaw oscillations of a few degrees (walking literature: Pozzo et al. 1990,
  head pitch +-2-4 deg, yaw +-3-6 deg).
- each subject walks with their own step waveform: the heel-strike width, the single-support
  bump and the mid-stance trough of the walk shape are drawn per subject (WALK_SHAPE,
  WALK_SHAPE_SPREAD: x0.65-1.35 of the generic walker's), peak height still the subject's
  Table 5.1 peak. Without this every simulated walker had the same waveform, scaled, and
  ratios such as jerk / vertical energy were identical for all of them (a model trained on
  them learnt that as a law; real walkers differ).

Turns (walking and running bouts; TURNS, TURN_PAD_S)
----------------------------------------------------
People walking in a corridor or around a course turn: at a corridor's end by 180 deg, at
corners by about 90 deg. Daily-life walking is full of turns (Glaister et al. 2007, Gait &
Posture 25:289, counted 35-45 % of steps in everyday tasks as turning steps). Here a walking
bout turns after every straight stretch of 6-20 s (corridors of 8-30 m at 1.1-1.5 m/s;
running: 10-25 s), by 180 deg (half the turns: a corridor's end) or 90-180 deg, left or
right at random. Assumptions and sources:

- turning rate: a 180 deg turn while walking takes about 2-3 s (mean rate 55-90 deg/s; the
  real ear-worn walks of tests/data/eargait turn at 60-85 deg/s, which is where these
  ranges were checked); running turns 70-120 deg/s. The rate profile is flat-topped
  (heading H(u) = the normalised integral of W(u) = (1 - (2u - 1)^4)^3), so the rate is
  near constant through the turn and its value, slope and curvature are continuous.
- the head leads the body: head yaw follows the same profile 0.15-0.35 s earlier (running:
  0.1-0.25 s). Gaze and head anticipate a change of walking direction by a step or so
  (Grasso et al. 1996, NeuroReport 7:1170; Hollands, Patla & Vickers 2002, Exp Brain Res
  143:221; Imai et al. 2001, Exp Brain Res 136:1; they report head-before-trunk leads of a
  fraction of a second; 0.1-0.35 s here is an assumption in that range).
- slower, shorter, less regular steps (Hase & Stein 1999, J Neurophysiol 81:2914, and
  Glaister et al.: turning steps are shorter and slower): over the turn and TURN_PAD_S =
  0.4 s either side, with the bump W(u), step length drops to r = 30-80 % of the straight
  step for a 180 deg turn (+20 points at 90 deg; running 45-70 %), cadence by 8-20 %
  (running 3-10 %). Forward speed = step length x cadence, so it drops by 1 - r (1 - k).
  Vertical acceleration: the inverted pendulum's vertical excursion grows with step
  length^2 and its acceleration with excursion x cadence^2, so the pendular part of the
  step shape (harmonics 1-2) scales by (r (1 - k))^2; the heel-strike transients
  (harmonics 3 and up) only by r (assumption: the foot still lands on every step). The
  rhythm gets irregular: two phase-jitter tones (0.4-1.2 Hz, 0.1-0.3 rad; running 0.05-0.15)
  and two step-to-step amplitude tones (0.7-2 Hz, 15-35 % of the remaining amplitude),
  both faded in and out with W(u).
- the path: the walking direction turns with H(u), so the head accelerates centripetally
  (v dpsi/dt, ~0.5-1.5 m/s^2 at the reduced speed); sway and surge turn with the walking
  direction. Position is the integral of speed x direction: closed form between turns, and
  over a turn a 24-point Gauss-Legendre quadrature of an analytic integrand (exact to
  rounding), so velocity and acceleration stay the exact derivatives of position.

Turns are listed per bout in ``truth_meta["bouts"][i]["turns"]`` (start, duration, angle,
head lead, speed/amplitude/cadence drops). The subjects' waveforms and the turns come from
their own random stream (``activities/gait``), so everything else in a session is drawn as
before; a bout ends at the heading it turned to, and the next still period starts there.

While still, the head sways a little (three tones at 0.15-0.6 Hz, ~3 mm and ~0.3 deg each:
quiet-standing postural sway), so "still" is not numerically frozen.

Labels per bout are in ``truth["label"]`` and ``truth_meta["bouts"]``; subjects in
``truth["subject"]`` and ``truth_meta["subjects"]``.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from headmon import quat as Q
from headmon.errors import ConfigError
from headmon.simulate import limits as _limits
from headmon.quat import GRAVITY
from headmon.simulate.base import DEG, Scenario, small_rotation
from headmon.simulate.kinematics import (Categorical, Motion, axis_angle, euler_zyx, qmul,
                                        rotate_inverse, runs, envelope, harmonic, smoothstep,
                                        smoothstep_integral)

ACTIVITIES = ("walk", "run", "sprint", "bike", "drive", "jump")
#: quiet bouts, only when asked for (``--activities sit,sleep,off``; the default session is unchanged):
#: sitting and sleeping with the device on (sway, breathing, pulse) and the device off the head
QUIET = ("sit", "sleep", "off")
#: the truth label of a bout (``off``: the device is not worn, the label headmon classify gives it)
TRUTH_LABEL = {"off": "non-wear"}
LABELS = ["still", *ACTIVITIES, "sit", "sleep", "non-wear"]
NHARM = 12
RAMP_S = 1.5
STILL_S = 14.0
MIN_BOUT_S = _limits.MIN_BOUT_S  # shortest bout: ramp in, 2 s of the activity, ramp out (2 * RAMP_S + 2)
SWAY_M = 0.003           # postural sway while still: ~3 mm per tone horizontally (1 mm vertically)
SWAY_RAD = 0.3 * np.pi / 180  # and ~0.3 deg per tone of head rotation
# turns within walking and running bouts (see the module docstring): per activity the
# straight stretch between turns (s), mean turning rate (deg/s), and at mid-turn the fraction
# to which step length shrinks (a fraction of the straight-line step), by which cadence drops,
# the step-phase jitter (rad) and the head's lead over the body (s)
TURNS = {
    "walk": {"straight_s": (6.0, 20.0), "rate_dps": (55.0, 90.0), "step_length": (0.3, 0.8),
             "cadence": (0.08, 0.2), "jitter_rad": (0.1, 0.3), "lead_s": (0.15, 0.35)},
    "run": {"straight_s": (10.0, 25.0), "rate_dps": (70.0, 120.0), "step_length": (0.45, 0.7),
            "cadence": (0.03, 0.1), "jitter_rad": (0.05, 0.15), "lead_s": (0.1, 0.25)},
}
TURN_MARGIN_S = 0.5   # a turn (and the head's lead) keeps this far from the bout's speed ramps
TURN_PAD_S = 0.4      # steps slow down and shorten this long before the turn (and recover after)
_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
# turn profiles on u in [0, 1]: the bump W(u) = (1 - (2u - 1)^4)^3 (flat-topped, 1 at mid-turn;
# value, slope and curvature 0 at both ends) shapes the slow-down, and the turning *rate*
# (heading H(u) = int W / int_0^1 W: a near-constant rate through the turn, smooth at its ends)
_W = (1 - np.polynomial.Polynomial([-1, 2]) ** 4) ** 3
_W1, _W2, _WI = _W.deriv(), _W.deriv(2), _W.integ()
_H = _WI / _WI(1.0)
_H1, _H2 = _H.deriv(), _H.deriv(2)


def _pv(P, u):
    """Polynomial ``P`` at ``u`` (clipped to [0, 1]), evaluated only inside (0, 1): a bout's
    samples are mostly outside its turns, where the value is P(0) or P(1)."""
    out = np.where(u >= 1.0, P(1.0), P(0.0))
    inside = (u > 0.0) & (u < 1.0)
    if inside.any():
        out[inside] = P(u[inside])
    return out
DEFAULT_BOUT_S = {"walk": 60.0, "run": 45.0, "sprint": 14.0, "bike": 60.0, "drive": 90.0, "jump": 15.0,
                  "sit": 1800.0, "sleep": 1800.0, "off": 1800.0}
# quiet bouts (QUIET): tones (Hz range, amplitude of head rotation in rad per roll/pitch/yaw axis,
# displacement in m per x/y/z) that move the head while the device is on. Assumptions, in the range
# of what head-worn IMUs record (Hernandez, Li, Rehg & Picard 2014, "BioGlass: physiological
# parameter estimation using a head-mounted wearable device", MobiHealth: breathing and pulse
# are visible in the gyroscope of a still wearer, sitting, standing and lying):
# - sit (reading, watching): postural sway, three tones 0.1-0.5 Hz of ~0.15 deg and ~1.5 mm;
#   breathing 0.2-0.33 Hz (12-20 /min), ~0.1 deg of pitch and 1 mm vertical; pulse 1.0-1.3 Hz,
#   ~0.015 deg (ballistocardiographic head motion); a slow posture drift of ~1 deg over minutes
# - sleep (lying on the back, head on a pillow, face up and a little to the side): no sway;
#   breathing 0.2-0.3 Hz, ~0.06 deg; pulse ~0.01 deg
# - off: the device lies on a table: no motion at all, only the sensor's noise and drift
QUIET_TONES = {
    "sit": [((0.1, 0.5), 0.15, 0.0015)] * 3 + [((0.2, 0.33), 0.10, 0.001), ((1.0, 1.3), 0.015, 0.0)],
    "sleep": [((0.2, 0.3), 0.06, 0.0005), ((1.0, 1.3), 0.01, 0.0)],
    "off": [],
}
QUIET_DRIFT_RAD = {"sit": 1.0 * np.pi / 180, "sleep": 0.0, "off": 0.0}

# posture: head height (m) above the floor and baseline pitch (rad, nose down) per activity
POSTURE = {"still": (1.62, 0.05), "walk": (1.62, 0.08), "run": (1.60, 0.12), "sprint": (1.55, 0.26),
           "jump": (1.62, 0.06), "bike": (1.40, 0.35), "drive": (1.15, 0.02),
           # sleep: face up on a pillow (-75 deg: nose up); off: the device on a table, on its back
           "sit": (1.20, 0.12), "sleep": (0.55, -1.31), "off": (0.75, -1.45)}


def _bump(phi, c, w):
    d = (phi - c + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / w) ** 2)


# a walker's own vertical-acceleration waveform: (heel-strike width, single-support bump height,
# position and width, mid-stance trough depth, position and width); the defaults are the
# generic walker, each subject's are drawn around them (WALK_SHAPE_SPREAD: multipliers)
WALK_SHAPE = (0.07, 0.32, 0.52, 0.09, 0.55, 0.30, 0.12)
WALK_SHAPE_SPREAD = ((0.75, 1.35), (0.65, 1.05), (0.92, 1.08), (0.8, 1.25), (0.8, 1.2), (0.88, 1.12), (0.8, 1.25))


def _shape(kind, walk=WALK_SHAPE):
    """Fourier coefficients (k=1..NHARM, complex) of a zero-mean per-step acceleration shape
    with maximum 1 (unit: the peak)."""
    phi = np.arange(512) / 512
    if kind == "walk":
        w1, h2, c2, w2, h3, c3, w3 = walk
        a = _bump(phi, 0.05, w1) + h2 * _bump(phi, c2, w2) - h3 * _bump(phi, c3, w3)
    elif kind in ("run", "sprint"):
        # impact (heel strike) then the larger active (push-off) peak ~0.23 step later, then flight
        stance = 0.45 if kind == "run" else 0.38
        a = 0.72 * _bump(phi, 0.04, 0.022) + 1.0 * _bump(phi, 0.26 * stance / 0.45, 0.055)
        flight = 1 / (1 + np.exp(-(phi - stance) / 0.02)) * (1 / (1 + np.exp((phi - 0.97) / 0.015)))
        a = a - 0.95 * flight
    elif kind == "jump":
        a = 1.0 * _bump(phi, 0.10, 0.05) + 0.5 * _bump(phi, 0.22, 0.05)
        flight = 1 / (1 + np.exp(-(phi - 0.42) / 0.02)) * (1 / (1 + np.exp((phi - 0.97) / 0.015)))
        a = a - 0.9 * flight
    else:
        raise ValueError(kind)
    c = np.fft.rfft(a) / len(a)
    c = c[1:NHARM + 1] * 2                  # a(phi) ~ sum Re(c_k exp(2 pi i k phi))
    recon = np.real(np.exp(2j * np.pi * np.outer(phi, np.arange(1, NHARM + 1))) @ c)
    return c / recon.max()


SHAPES = {k: _shape(k) for k in ("walk", "run", "sprint", "jump")}
MAX_HARMONIC_HZ = 30.0  # below the 50 Hz Nyquist limit (the sensors' anti-alias bandwidth)


def _band_limited(c, step_hz):
    """The shape's harmonics up to MAX_HARMONIC_HZ, rescaled so its maximum is 1 again."""
    k = max(1, min(len(c), int(MAX_HARMONIC_HZ // step_hz)))
    c = c[:k]
    phi = np.arange(512) / 512
    recon = np.real(np.exp(2j * np.pi * np.outer(phi, np.arange(1, k + 1))) @ c)
    return c / recon.max()


def parse_wear_offset(value):
    """``--wear-offset PITCH,YAW`` (deg; text or a pair) as a float pair, or None."""
    if value is None:
        return None
    try:
        parts = [float(v) for v in (value.split(",") if isinstance(value, str) else value)]
    except (TypeError, ValueError):
        parts = []
    if len(parts) != 2 or not all(np.isfinite(parts)) or not all(abs(v) <= 90 for v in parts):
        raise ConfigError(f"--wear-offset (wear_offset) must be PITCH,YAW in degrees, each within +-90 "
                          f"(got {value!r})")
    return float(parts[0]), float(parts[1])


def wear_offset_quat(pitch_deg, yaw_deg):
    """The sensor -> head rotation of a sensor worn ``pitch_deg`` nose down and ``yaw_deg`` to the
    left of the head's axes: its attitude in the head frame, z-y'-x'' angles (0, pitch, yaw)."""
    return Q.from_rpy(np.radians([[0.0, pitch_deg, yaw_deg]]))[0]


def head_truth(truth, truth_meta, upright=False):
    """The truth in head axes: ``quat`` (head-to-ENU), ``gyro`` (rad/s, head frame) and
    ``sensor_to_head`` (the mean rotation, (4,)) from a session's sensor truth and each subject's
    mount (``truth_meta["subjects"]``); the samples of a hand-over between subjects take the
    mount of the subject who then wears the device.

    ``upright``: the head frame as the head is *held* while still, the one ``fuse --head-frame
    auto`` estimates (z = up while upright and still): the simulated head's most common pitch and
    roll while still (label still, true rate under 3 deg/s; the mode of the up directions, as
    auto takes it; POSTURE holds the head a few degrees nose down) are taken out of the
    anatomical frame, ``q_upright = q_head (x) conj(R(roll0, pitch0, 0))``. ``posture_rpy_deg``
    says by how much."""
    subj = np.asarray(truth["subject"]).astype(str)
    q = np.asarray(truth["quat"], float)
    g = np.asarray(truth["gyro"], float)
    qh, gh = np.empty_like(q), np.empty_like(g)
    names = [s["name"] for s in truth_meta["subjects"]]
    for s in truth_meta["subjects"]:
        m = subj == s["name"]
        mq = np.asarray(s["mount_quat_sensor_to_head"], float)
        qh[m] = Q.mul(q[m], np.broadcast_to(Q.conj(mq), (int(m.sum()), 4)))
        gh[m] = g[m] @ Q.to_matrix(mq).T
    rest = ~np.isin(subj, names)
    qh[rest], gh[rest] = q[rest], g[rest]
    mount = Q.normalize(np.mean([np.asarray(s["mount_quat_sensor_to_head"], float)
                                 for s in truth_meta["subjects"]], axis=0))
    out = {"quat": qh, "gyro": gh, "sensor_to_head": mount, "posture_rpy_deg": np.zeros(3)}
    if upright:
        lab = np.asarray(truth["label"]).astype(str)
        still = (lab == "still") & (np.linalg.norm(gh, axis=1) < np.radians(3.0))
        # the most common still posture (as auto finds it: the peak of the up directions' histogram)
        from headmon.fuse.headframe import mode_direction
        up = Q.rotate_inverse(qh[still], np.array([0.0, 0.0, 1.0]))   # the world's up in head axes
        u, _ = mode_direction(up)
        roll0, pitch0 = float(np.arctan2(u[1], u[2])), float(np.arcsin(np.clip(-u[0], -1, 1)))
        p0 = Q.from_rpy(np.array([[roll0, pitch0, 0.0]]))[0]
        out["quat"] = Q.mul(qh, np.broadcast_to(Q.conj(p0), qh.shape))
        out["gyro"] = gh @ Q.to_matrix(p0).T
        out["sensor_to_head"] = Q.canonical(Q.mul(p0, mount))
        out["posture_rpy_deg"] = np.degrees([roll0, pitch0, 0.0])
    return out


class Subject(dict):
    pass


def _draw_subject(rng, i):
    s = Subject(
        name=f"S{i + 1}",
        walk_hz=float(rng.uniform(1.7, 2.1)), walk_mps=float(rng.uniform(1.1, 1.5)),
        walk_peak_mg=float(np.clip(rng.normal(369.3, 60), 220, 560)),
        run_hz=float(np.clip(rng.normal(2.82, 0.09), 2.6, 3.1)), run_mps=float(rng.uniform(2.8, 3.8)),
        run_peak_mg=float(np.clip(rng.normal(1043.1, 70), 850, 1250)),
        sprint_hz=float(rng.uniform(3.5, 4.2)), sprint_mps=float(rng.uniform(5.5, 7.5)),
        sprint_peak_mg=float(rng.uniform(1600, 2000)),
        jump_hz=float(rng.uniform(1.8, 2.4)), jump_peak_mg=float(rng.uniform(2500, 3000)),
        bike_rpm=float(rng.uniform(70, 90)), bike_mps=float(rng.uniform(4.5, 7.0)),
        drive_mps=float(rng.uniform(10, 20)),
        height_m=float(rng.uniform(-0.1, 0.12)),
        sway_m=float(rng.uniform(0.018, 0.035)),
        head_osc_deg=float(rng.uniform(1.5, 3.5)),
    )
    s["mount_quat_sensor_to_head"] = small_rotation(rng, 3.0).tolist()
    return s


class Activities(Scenario):
    name = "activities"

    def __init__(self, seed=0, subjects=3, activities=ACTIVITIES, bout_s=None, duration=None, rate_hz=100.0,
                 wear_offset=None, off_s=None):
        super().__init__()
        offset = parse_wear_offset(wear_offset)
        self.rate_hz = float(rate_hz)
        if isinstance(activities, str):
            activities = [a.strip() for a in activities.split(",") if a.strip()]
        bad = [a for a in activities if a not in ACTIVITIES + QUIET]
        if bad or not activities:
            raise ConfigError(f"unknown activity {', '.join(bad) or '(none given)'}; choose from "
                              f"{', '.join(ACTIVITIES + QUIET)}")
        if int(subjects) < 1:
            raise ConfigError(f"--subjects (subjects) must be at least 1, got {subjects}")
        if bout_s is not None and not float(bout_s) >= MIN_BOUT_S:
            raise ConfigError(f"--bout-s (bout_s) must be at least {MIN_BOUT_S:g} s (the ramps in and out of a bout "
                              f"and 2 s between them; got {bout_s!r})")
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities"), 1]))
        self.subjects = [_draw_subject(rng, i) for i in range(int(subjects))]
        if offset is not None:
            # every subject wears the device this far off (drawn mounts replaced; the draw stays,
            # so the rest of the session is the same as without the option)
            q_off = wear_offset_quat(*offset)
            for s_ in self.subjects:
                s_["mount_quat_sensor_to_head"] = q_off.tolist()
        self._mounts = [np.asarray(s["mount_quat_sensor_to_head"]) for s in self.subjects]
        # each subject's walking waveform and the turns within walking and running bouts:
        # their own random stream (the schedule, subjects and every other
        # bout parameter are drawn as without them)
        self._gait_rng = np.random.default_rng(
            np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities/gait"), 1]))
        for subj in self.subjects:
            subj["walk_shape"] = [float(v * self._gait_rng.uniform(*r)) for v, r in zip(WALK_SHAPE, WALK_SHAPE_SPREAD)]
        self._walk_shapes = [_shape("walk", subj["walk_shape"]) for subj in self.subjects]
        # the quiet bouts' tones: their own random stream (drawn in _draw_bout only for them)
        self._quiet_rng = np.random.default_rng(
            np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities/quiet"), 1]))
        self._build_schedule(rng, list(activities), bout_s, duration)
        # postural sway while still (its own random stream: the rest of the session is unchanged)
        rs = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities/sway"), 1]))
        for b in self.bouts:
            if b["label"] == "still":
                b["sway"] = [(float(rs.uniform(0.15, 0.6)), float(rs.uniform(0, 2 * np.pi)),
                              rs.normal(0, 1.0, 3) * [SWAY_M, SWAY_M, SWAY_M / 3],
                              rs.normal(0, 1.0, 3) * SWAY_RAD) for _ in range(3)]
        if off_s is not None:   # after every other draw: the rest of the session is as without it
            self._insert_off(float(off_s))
        self.n_samples = int(round(self.duration_s * self.rate_hz))
        self.meta = {**({} if off_s is None else {"off_s": float(off_s)}),"bouts": [self._bout_meta(b) for b in self.bouts if b["label"] != "still"],
                     "segments": [self._bout_meta(b) for b in self.bouts],
                     "subjects": [dict(s) for s in self.subjects],
                     "activities": list(activities),
                     **({} if offset is None else {"wear_offset": {
                         "pitch_deg": offset[0], "yaw_deg": offset[1],
                         "sensor_to_head": wear_offset_quat(*offset).tolist(),
                         "doc": "every subject's mount_quat_sensor_to_head: the sensor pitched pitch_deg (nose "
                                "down positive) and turned yaw_deg (to the left positive) against the head; "
                                "q_sensor = q_head * sensor_to_head, so truth quat and gyro are the sensor's and "
                                "headmon.simulate.activities.head_truth gives the head's"}}),
                     "features_doc": "peak_mg: target maximum of upward gravity-free head acceleration per step; "
                                     "step_period_ms: mean time between steps (between peaks)"}

    # ------------------------------------------------------------------ schedule
    def _build_schedule(self, rng, acts, bout_s, duration):
        bouts = []
        t = 0.0
        heading = float(rng.uniform(-np.pi, np.pi))
        pos = np.zeros(2)
        total = None if duration is None else float(duration)
        if total is not None and total <= 0:
            raise ConfigError(f"--duration must be positive, got {total} s")
        # the previous bout's activity, posture and subject (whom the next still period hands over from)
        prev: dict[str, Any] = {"label": "still", "heading": heading, "pitch": POSTURE["still"][1], "height": POSTURE["still"][0],
                "subject": 0}
        cycle = 0
        done = False
        while not done:
            for si, subj in enumerate(self.subjects):
                order = [acts[i] for i in rng.permutation(len(acts))]
                for act in order:
                    dur = float(bout_s) if bout_s else DEFAULT_BOUT_S[act] * rng.uniform(0.8, 1.2)
                    dur = max(dur, MIN_BOUT_S)
                    still = STILL_S * rng.uniform(0.8, 1.3)
                    if total is not None and t + still + dur > total:
                        done = True
                        break
                    new_heading = heading + rng.uniform(-2.5, 2.5)
                    h, p = POSTURE[act]
                    bouts.append({"label": "still", "t0": t, "dur": still, "subject": si, "prev_subject": prev["subject"],
                                  "heading0": heading, "heading1": new_heading,
                                  "pitch0": prev["pitch"], "pitch1": p, "h0": prev["height"],
                                  "h1": h + subj["height_m"], "pos": pos.copy()})
                    t += still
                    heading = new_heading
                    b = self._draw_bout(rng, act, si, t, dur, heading, pos.copy(), h + subj["height_m"], p)
                    bouts.append(b)
                    c, s_ = np.cos(heading), np.sin(heading)
                    pos = pos + np.array([[c, -s_], [s_, c]]) @ b["advance"]
                    heading = heading + b["turned"]
                    t += dur
                    prev = {"label": act, "pitch": p, "height": h + subj["height_m"], "subject": si}
                if done:
                    break
            cycle += 1
            if total is None and cycle >= 1:
                done = True
        end = (t + 10.0) if total is None else total
        if end - t > 0:
            bouts.append({"label": "still", "t0": t, "dur": end - t, "subject": prev["subject"],
                          "prev_subject": prev["subject"], "heading0": heading, "heading1": heading,
                          "pitch0": prev["pitch"], "pitch1": POSTURE["still"][1], "h0": prev["height"],
                          "h1": POSTURE["still"][0] + self.subjects[prev["subject"]]["height_m"], "pos": pos.copy()})
        self.bouts = bouts
        self.duration_s = end
        self._t0 = np.array([b["t0"] for b in bouts])

    def _insert_off(self, off_s):
        """``off_s``: at the end of the session the device is taken off and laid on a table for this
        long (truth label ``non-wear``) before the recording stops, as a patient takes it off in the
        evening: a still period that puts it down, then the spell. The motion before it is as
        without (sample for sample; the sensor noise, drawn per chunk of the longer session, is not)."""
        if not off_s >= MIN_BOUT_S:
            raise ConfigError(f"--off-s (off_s) must be at least {MIN_BOUT_S:g} s (got {off_s!r})")
        last = self.bouts[-1]
        t = last["t0"] + last["dur"]
        if last["label"] == "still":
            heading, pitch, height = last["heading1"], last["pitch1"], last["h1"]
        else:
            heading, pitch, height = last["heading"] + last.get("turned", 0.0), last["pitch"], last["height"]
        pos = last["pos"].copy()
        h, p = POSTURE["off"]
        still = {"label": "still", "t0": t, "dur": STILL_S, "subject": last["subject"],
                 "prev_subject": last["subject"], "heading0": heading, "heading1": heading,
                 "pitch0": pitch, "pitch1": p, "h0": height, "h1": h, "pos": pos.copy()}
        rq = self._quiet_rng
        still["sway"] = [(float(rq.uniform(0.15, 0.6)), float(rq.uniform(0, 2 * np.pi)),
                          rq.normal(0, 1.0, 3) * [SWAY_M, SWAY_M, SWAY_M / 3], rq.normal(0, 1.0, 3) * SWAY_RAD)
                         for _ in range(3)]
        off = {"label": "off", "t0": t + STILL_S, "dur": off_s, "subject": last["subject"], "heading": heading,
               "pos": pos.copy(), "height": h, "pitch": p, "step_hz": 0.0, "peak": 0.0, "shape": None, "v": 0.0,
               "sway": 0.0, "surge": 0.0, "osc": {"pitch": 0.0, "roll": 0.0, "yaw": 0.0}, "vib": [], "turns": [],
               "turned": 0.0, "tones": [], "drift": [0.0, 0.0, 0.0], "am": [], "fm": (0.1, 0.0), "phase0": 0.0}
        self.bouts += [still, off]
        self.duration_s = t + STILL_S + off_s
        self._t0 = np.array([b["t0"] for b in self.bouts])

    def _draw_bout(self, rng, act, si, t0, dur, heading, pos, height, pitch):
        s = self.subjects[si]
        b = {"label": act, "t0": t0, "dur": dur, "subject": si, "heading": heading, "pos": pos,
             "height": height, "pitch": pitch}
        # slow modulations (frequencies in Hz, incommensurate) of amplitude and cadence
        b["am"] = [(float(rng.uniform(0.05, 0.4)), float(rng.uniform(0, 2 * np.pi)), 0.08 / np.sqrt(2)) for _ in range(2)]
        b["fm"] = (float(rng.uniform(0.03, 0.12)), 0.04)
        b["phase0"] = float(rng.uniform(0, 2 * np.pi))
        osc = s["head_osc_deg"] * DEG
        b["osc"] = {"pitch": osc * 0.6, "roll": osc * 0.7, "yaw": osc}
        b["vib"] = []
        if act in ("walk", "run", "sprint", "jump"):
            f = s[f"{act}_hz"]
            peak = s[f"{act}_peak_mg"] / 1000 * GRAVITY
            v = s.get(f"{act}_mps", 0.0)
            shape = self._walk_shapes[si] if act == "walk" else SHAPES[act]
            b.update(step_hz=f, peak=peak, shape=_band_limited(shape, f), v=v,
                     sway=s["sway_m"] * (0.0 if act == "jump" else (0.6 if act != "walk" else 1.0)),
                     surge=0.01 if act != "jump" else 0.0)
        elif act == "bike":
            f = s["bike_rpm"] / 60 * 2  # two pedal strokes per revolution
            b.update(step_hz=f, peak=0.04 * GRAVITY, shape=None, v=s["bike_mps"], sway=0.008, surge=0.0)
            b["vib"] = self._vibration(rng, 6, 6.0, 25.0, 0.045 * GRAVITY)
            b["osc"] = {k: v * 0.3 for k, v in b["osc"].items()}
        elif act in QUIET:
            rq = self._quiet_rng
            b.update(step_hz=0.0, peak=0.0, shape=None, v=0.0, sway=0.0, surge=0.0)
            b["osc"] = {k: 0.0 for k in b["osc"]}
            def unit(w):   # a random direction, weighted per axis
                v = rq.normal(0, 1.0, 3) * w
                return v / np.linalg.norm(v)
            # each tone of its stated amplitude (rotation mostly pitch, displacement mostly horizontal)
            b["tones"] = [(float(rq.uniform(*f)), float(rq.uniform(0, 2 * np.pi)),
                           (unit([0.5, 1.0, 0.5]) * a_deg * DEG).tolist(), (unit([1.0, 1.0, 0.7]) * a_m).tolist())
                          for f, a_deg, a_m in QUIET_TONES[act]]
            b["drift"] = (rq.normal(0, 1.0, 3) * QUIET_DRIFT_RAD[act]).tolist()
        else:  # drive
            b.update(step_hz=0.0, peak=0.0, shape=None, v=s["drive_mps"], sway=0.0, surge=0.0)
            b["vib"] = self._vibration(rng, 6, 2.0, 15.0, 0.025 * GRAVITY)
            b["osc"] = {k: v * 0.2 for k, v in b["osc"].items()}
            # speed-ups: x_mod = X1 (W u - sin W u) over the middle of the bout (u = tau - ramp),
            # a whole number of cycles, so velocity and acceleration are continuous at both ends
            mid = dur - 2 * RAMP_S
            ncyc = max(1, int(round(mid / rng.uniform(40, 70))))
            W = 2 * np.pi * ncyc / mid
            b["speed_mod"] = (W, min(0.5 / W**2, 0.25 * b["v"] / W))  # accel <= 0.5 m/s^2, speed +-25 %
            b["glances"] = [(float(t), float(rng.choice([-1, 1]) * rng.uniform(15, 30) * DEG))
                            for t in np.arange(rng.uniform(4, 10), dur - 6, rng.uniform(9, 15))]
            mag = rng.normal(0, 1, 3)
            b["field"] = (mag / np.linalg.norm(mag) * rng.uniform(10, 25)).tolist()
        b["turns"] = self._draw_turns(act, b) if act in TURNS else []
        b["turned"] = float(sum(tn["angle"] for tn in b["turns"]))
        if b["turns"]:
            self._turn_knots(b)
        b["advance"] = self._path(b, np.array([dur]))[0][0]  # (2,) bout frame: forward, left
        return b

    def _draw_turns(self, act, b):
        """Turns of a walking or running bout: 90-180 deg (half of them 180 deg: the end of a
        corridor), left or right at random, each after a straight stretch."""
        rng, c = self._gait_rng, TURNS[act]
        turns = []
        t = RAMP_S + TURN_MARGIN_S
        while True:
            t += float(rng.uniform(*c["straight_s"]))
            ang = np.pi if rng.random() < 0.5 else float(rng.uniform(0.5 * np.pi, np.pi))
            ang = float(ang * rng.choice([-1.0, 1.0]))
            T = abs(ang) / (float(rng.uniform(*c["rate_dps"])) * DEG)
            lead = float(rng.uniform(*c["lead_s"]))
            # sharper turns, shorter steps: the range is for 180 deg, +0.2 at 90 deg
            r_len = min(0.95, float(rng.uniform(*c["step_length"])) + 0.2 * (np.pi - abs(ang)) / (0.5 * np.pi))
            k_cad = float(rng.uniform(*c["cadence"]))
            # speed = step length x cadence; vertical acceleration ~ excursion x cadence^2 with the
            # inverted pendulum's excursion ~ step length^2
            amp = 1 - (r_len * (1 - k_cad)) ** 2
            tn = {"t0": t, "T": T, "angle": ang, "lead": lead, "slow": 1 - r_len * (1 - k_cad),
                  "amp": amp, "amp_impact": 1 - r_len, "cadence": k_cad, "step_length": r_len,
                  # step-to-step irregularity while turning: two tones each of phase and amplitude
                  "jitter": [(float(2 * np.pi * rng.uniform(0.4, 1.2)), float(rng.uniform(*c["jitter_rad"])),
                              float(rng.uniform(0, 2 * np.pi))) for _ in range(2)],
                  "amp_jitter": [(float(2 * np.pi * rng.uniform(0.7, 2.0)), float(rng.uniform(0.15, 0.35)),
                                  float(rng.uniform(0, 2 * np.pi))) for _ in range(2)]}
            tn["b0"], tn["Tb"] = t - TURN_PAD_S, T + 2 * TURN_PAD_S
            if (t - max(lead, TURN_PAD_S) < RAMP_S + TURN_MARGIN_S
                    or t + T + TURN_PAD_S > b["dur"] - RAMP_S - TURN_MARGIN_S):
                break
            turns.append(tn)
            t += T + TURN_PAD_S
        return turns

    # ------------------------------------------------------------------- turns
    @staticmethod
    def _turn_u(tn, tau):
        """Phase (0..1) of the slow-down around a turn (TURN_PAD_S either side of the heading change)."""
        return np.clip((tau - tn["b0"]) / tn["Tb"], 0.0, 1.0)

    def _heading(self, b, tau, lead=False):
        """Walking direction (or, with ``lead``, the head's yaw, which turns ``lead`` s earlier)
        relative to the bout heading: psi, dpsi, ddpsi (rad, rad/s, rad/s^2)."""
        n = tau.size
        psi, dpsi, ddpsi = np.zeros(n), np.zeros(n), np.zeros(n)
        for tn in b["turns"]:
            T = tn["T"]
            u = np.clip((tau - tn["t0"] + (tn["lead"] if lead else 0.0)) / T, 0.0, 1.0)
            s, ds, dds = _pv(_H, u), _pv(_H1, u), _pv(_H2, u)
            psi += tn["angle"] * s
            dpsi += tn["angle"] * ds / T
            ddpsi += tn["angle"] * dds / T**2
        return psi, dpsi, ddpsi

    def _turn_knots(self, b):
        """Path (bout frame, complex x + iy) at each turn's start and end."""
        D = 0j
        s_prev = 0.0
        psi = 0.0
        for tn in b["turns"]:
            s0 = float(self._forward(b, np.array([tn["t0"]]))[0][0])
            D = D + (s0 - s_prev) * np.exp(1j * psi)  # straight, at the bout heading + psi
            tn["psi0"], tn["D0"] = psi, D
            D = D + self._turn_integral(b, tn, np.array([1.0]), psi)[0]
            tn["D1"] = D
            s_prev = float(self._forward(b, np.array([tn["t0"] + tn["T"]]))[0][0])
            psi += tn["angle"]

    def _turn_integral(self, b, tn, u, psi0):
        """int_0^u v (1 - slow W(u')) exp(i (psi0 + angle S(u'))) T du' (24-point Gauss-Legendre:
        the integrand is analytic on the turn, so this is exact to rounding)."""
        uu = u[:, None] * (_GL_X[None, :] + 1) / 2
        ub = (tn["t0"] - tn["b0"] + tn["T"] * uu) / tn["Tb"]
        f = (1 - tn["slow"] * _W(ub)) * np.exp(1j * (psi0 + tn["angle"] * _H(uu)))
        return b["v"] * tn["T"] * u / 2 * (f @ _GL_W)

    def _path(self, b, tau):
        """Walking path in the bout frame: position (n, 2), velocity, acceleration."""
        x, dx, ddx = self._forward(b, tau)
        n = tau.size
        if not b.get("turns"):
            z = np.zeros(n)
            return np.column_stack([x, z]), np.column_stack([dx, z]), np.column_stack([ddx, z])
        psi, dpsi, _ = self._heading(b, tau)
        u_dir = np.exp(1j * psi)
        D = x.astype(complex)  # before the first turn
        for tn in b["turns"]:
            after = tau >= tn["t0"] + tn["T"]
            inside = (tau > tn["t0"]) & ~after
            if np.any(after):
                s1 = float(self._forward(b, np.array([tn["t0"] + tn["T"]]))[0][0])
                D[after] = tn["D1"] + (x[after] - s1) * np.exp(1j * (tn["psi0"] + tn["angle"]))
            if np.any(inside):
                u = np.clip((tau[inside] - tn["t0"]) / tn["T"], 0.0, 1.0)
                D[inside] = tn["D0"] + self._turn_integral(b, tn, u, tn["psi0"])
        V = dx * u_dir
        A = ddx * u_dir + 1j * dx * dpsi * u_dir
        c = lambda z: np.column_stack([z.real, z.imag])
        return c(D), c(V), c(A)

    @staticmethod
    def _vibration(rng, n, f_lo, f_hi, rms):
        f = rng.uniform(f_lo, f_hi, n)
        a = rng.uniform(0.5, 1.0, n)
        a = a * rms * np.sqrt(2) / np.sqrt(np.sum(a**2))  # acceleration amplitudes
        axis = rng.choice([1, 2], n, p=[0.3, 0.7])          # lateral or vertical
        return [(float(fi), float(ai), int(ax), float(rng.uniform(0, 2 * np.pi))) for fi, ai, ax in zip(f, a, axis)]

    def _bout_meta(self, b):
        d = {"label": TRUTH_LABEL.get(b["label"], b["label"]), "subject": self.subjects[b["subject"]]["name"], "t_start_s": b["t0"],
             "t_end_s": b["t0"] + b["dur"]}
        if b["label"] in ("walk", "run", "sprint", "jump"):
            d.update(step_hz=b["step_hz"], step_period_ms=1000 / b["step_hz"], peak_mg=b["peak"] / GRAVITY * 1000,
                     speed_mps=b["v"])
            if b.get("turns"):
                d["turns"] = [{"t_start_s": b["t0"] + tn["t0"], "duration_s": tn["T"],
                               "angle_deg": float(np.degrees(tn["angle"])), "head_lead_s": tn["lead"],
                               "speed_drop": tn["slow"], "step_length_ratio": tn["step_length"],
                               "step_amplitude_drop": tn["amp"],
                               "cadence_drop": tn["cadence"]} for tn in b["turns"]]
        elif b["label"] == "bike":
            d.update(cadence_rpm=b["step_hz"] * 30, speed_mps=b["v"])
        elif b["label"] == "drive":
            d.update(speed_mps=b["v"], car_field_uT=b["field"])
        return d

    # ---------------------------------------------------------------- evaluation
    def _forward(self, b, tau):
        """Forward displacement x, velocity, acceleration (bout frame) at local times tau."""
        dur, r, v = b["dur"], RAMP_S, b["v"]
        e, de, dde = envelope(tau, 0.0, dur, r)
        mid = tau <= dur - r
        E = np.where(mid, r * smoothstep_integral(tau / r),
                     r * smoothstep_integral((dur - r) / r) + r * (0.5 - smoothstep_integral(np.clip((dur - tau) / r, 0, 1))))
        x, dx, ddx = v * E, v * e, v * de
        for tn in b.get("turns", ()):
            # turns lie inside the envelope's plateau (e = 1): speed v (1 - slow W(u))
            u = self._turn_u(tn, tau)
            k, T = tn["slow"] * v, tn["Tb"]
            x = x - k * T * _pv(_WI, u)
            dx = dx - k * _pv(_W, u)
            ddx = ddx - k * _pv(_W1, u) / T
        if "speed_mod" in b:
            W, X1 = b["speed_mod"]
            u = np.clip(tau - r, 0.0, dur - 2 * r)
            inside = (tau > r) & (tau < dur - r)
            s, c = np.sin(W * u), np.cos(W * u)
            x = x + X1 * (W * u - s)
            dx = dx + np.where(inside, X1 * W * (1 - c), 0.0)
            ddx = ddx + np.where(inside, X1 * W * W * s, 0.0)
        return x, dx, ddx

    def _quiet(self, b, tau):
        """A quiet bout (QUIET) in the bout frame: the tones of QUIET_TONES and a posture drift
        (a smoothstep over the bout), faded in and out over RAMP_S; the device off the head has none."""
        n = tau.size
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        ang, dang = np.zeros((n, 3)), np.zeros((n, 3))     # roll, pitch, yaw
        e, de, dde = envelope(tau, 0.0, b["dur"], RAMP_S)
        for f, ph, da, dp in b.get("tones", ()):
            w = 2 * np.pi * f
            c_, s_ = np.cos(w * tau + ph), np.sin(w * tau + ph)
            x, dx, ddx = e * c_, de * c_ - e * w * s_, dde * c_ - 2 * de * w * s_ - e * w * w * c_
            pos += np.outer(x, dp)
            vel += np.outer(dx, dp)
            acc += np.outer(ddx, dp)
            ang += np.outer(x, da)
            dang += np.outer(dx, da)
        if any(b.get("drift", ())):
            T = b["dur"]
            s, ds, _ = smoothstep(tau / T)
            ang += np.outer(s, b["drift"])
            dang += np.outer(ds / T, b["drift"])
        return pos, vel, acc, ang[:, 2], dang[:, 2], ang[:, 1], dang[:, 1], ang[:, 0], dang[:, 0]

    def _bout(self, b, tau):
        """A moving bout in the bout frame: position, velocity, acceleration (n, 3) and the head's
        yaw, pitch, roll and their rates; a quiet bout by :meth:`_quiet`."""
        if b["label"] in QUIET:
            return self._quiet(b, tau)
        n = tau.size
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        e, de, dde = envelope(tau, 0.0, b["dur"], RAMP_S)
        amp, amp_h = self._step_amplitude(b, tau, e, de, dde)
        f0 = b["step_hz"]
        th = self._step_phase(b, tau)
        # surge (forward) and sway (left) oscillations in the walking direction's frame
        osc, dosc, ddosc = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
        if f0 > 0:
            self._bounce(b, th, amp, amp_h, pos, vel, acc)
            A, dA, ddA = amp
            dth, ddth = th[1], th[2]
            if b["sway"]:
                y, dy, ddy = harmonic(b["sway"] * A, b["sway"] * dA, b["sway"] * ddA, th[0] / 2, dth / 2, ddth / 2)
                osc[:, 1], dosc[:, 1], ddosc[:, 1] = y, dy, ddy
            if b["surge"]:
                s0 = b["surge"]
                xx, dxx, ddxx = harmonic(s0 * A, s0 * dA, s0 * ddA, th[0] + 1.3, dth, ddth)
                osc[:, 0], dosc[:, 0], ddosc[:, 0] = xx, dxx, ddxx
        P, V, Acc = self._carried_path(b, tau, osc, dosc, ddosc)
        pos[:, :2] += P
        vel[:, :2] += V
        acc[:, :2] += Acc
        for fv, av, ax, ph in b["vib"]:
            w = 2 * np.pi * fv
            a_v = -av / w**2
            z, dz, ddz = harmonic(a_v * e, a_v * de, a_v * dde, w * tau + ph, np.full(n, w), np.zeros(n))
            pos[:, ax] += z
            vel[:, ax] += dz
            acc[:, ax] += ddz
        return (pos, vel, acc, *self._head_angles(b, tau, th, amp))

    def _step_amplitude(self, b, tau, e, de, dde):
        """``((A, A', A''), (Ah, Ah', Ah''))``: the step shape's amplitude over the bout, for its
        pendular (k <= 2) and its impact (k >= 3) harmonics: the envelope times the amplitude
        modulation m(t), and while turning smaller, uneven steps."""
        n = tau.size
        # amplitude modulation m(t)
        m, dm, ddm = np.ones(n), np.zeros(n), np.zeros(n)
        for f, ph, eps in b["am"]:
            w = 2 * np.pi * f
            m += eps * np.sin(w * tau + ph)
            dm += eps * w * np.cos(w * tau + ph)
            ddm -= eps * w * w * np.sin(w * tau + ph)
        A, dA, ddA = e * m, de * m + e * dm, dde * m + 2 * de * dm + e * ddm
        Ah, dAh, ddAh = A, dA, ddA  # the same for the step shape's impact harmonics (k >= 3)
        for tn in b.get("turns", ()):
            # turning: smaller steps, uneven from step to step: gains 1 - drop W(u) + W(u) sum b sin
            # for the pendular (k <= 2) and the impact (k >= 3) harmonics of the step shape
            u = self._turn_u(tn, tau)
            T = tn["Tb"]
            w_, dw_, ddw_ = _pv(_W, u), _pv(_W1, u) / T, _pv(_W2, u) / T**2
            for key in ("amp", "amp_impact"):
                g, dg, ddg = 1 - tn[key] * w_, -tn[key] * dw_, -tn[key] * ddw_
                for om, bj, ph in tn["amp_jitter"]:
                    bj = bj * (1 - tn[key])
                    sn, cs = np.sin(om * tau + ph), np.cos(om * tau + ph)
                    g = g + bj * w_ * sn
                    dg = dg + bj * (dw_ * sn + w_ * om * cs)
                    ddg = ddg + bj * (ddw_ * sn + 2 * dw_ * om * cs - w_ * om * om * sn)
                if key == "amp":
                    A, dA, ddA = A * g, dA * g + A * dg, ddA * g + 2 * dA * dg + A * ddg
                else:
                    Ah, dAh, ddAh = Ah * g, dAh * g + Ah * dg, ddAh * g + 2 * dAh * dg + Ah * ddg
        return (A, dA, ddA), (Ah, dAh, ddAh)

    def _step_phase(self, b, tau):
        """``(theta, theta', theta'')``: the cadence phase, frequency-modulated, and while turning
        slower with an irregular rhythm."""
        f0 = b["step_hz"]
        fm, dlt = b["fm"]
        wm = 2 * np.pi * fm
        th = 2 * np.pi * f0 * tau + (2 * np.pi * f0 * dlt / wm) * np.sin(wm * tau) + b["phase0"]
        dth = 2 * np.pi * f0 * (1 + dlt * np.cos(wm * tau))
        ddth = -2 * np.pi * f0 * dlt * wm * np.sin(wm * tau)
        for tn in b.get("turns", ()):
            # turning: slower steps (cadence -cadence W(u)) with an irregular rhythm (phase jitter)
            u = self._turn_u(tn, tau)
            T = tn["Tb"]
            w_, dw_, ddw_ = _pv(_W, u), _pv(_W1, u) / T, _pv(_W2, u) / T**2
            k = 2 * np.pi * f0 * tn["cadence"]
            th = th - k * T * _pv(_WI, u)
            dth = dth - k * w_
            ddth = ddth - k * dw_
            for om, aj, ph in tn["jitter"]:
                sn, cs = np.sin(om * tau + ph), np.cos(om * tau + ph)
                th = th + aj * w_ * sn
                dth = dth + aj * (dw_ * sn + w_ * om * cs)
                ddth = ddth + aj * (ddw_ * sn + 2 * dw_ * om * cs - w_ * om * om * sn)
        return th, dth, ddth

    @staticmethod
    def _bounce(b, th3, amp, amp_h, pos, vel, acc):
        """The vertical bounce of each step, added to ``pos``, ``vel``, ``acc``'s z: the step shape
        (its pendular harmonics with amplitude ``amp``, its impact ones with ``amp_h``), or for a
        bike (no shape) a sinusoid at the pedal-stroke rate."""
        th, dth, ddth = th3
        n = th.size
        w0 = 2 * np.pi * b["step_hz"]
        if b["shape"] is None:   # bike: sinusoidal bounce at the pedal-stroke rate
            A, dA, ddA = amp
            a_b = -b["peak"] / w0**2
            z, dz, ddz = harmonic(a_b * A, a_b * dA, a_b * ddA, th, dth, ddth)
            pos[:, 2] += z
            vel[:, 2] += dz
            acc[:, 2] += ddz
            return
        # z = A(t) sum_k a_k cos(k theta + beta_k): with P = sum a_k cos, Q = sum k a_k sin,
        # R = sum k^2 a_k cos (powers of exp(i theta) by recurrence, no trig per harmonic)
        #   dz = A' P - A theta' Q,  d2z = A'' P - (2 A' theta' + A theta'') Q - A theta'^2 R
        e1 = np.exp(1j * th)
        zk = np.ones_like(e1)
        P, Qs, R = np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n))
        for k, ck in enumerate(b["shape"], start=1):
            zk = zk * e1
            a_k = -b["peak"] * abs(ck) / (k * w0) ** 2
            w = zk * np.exp(1j * np.angle(ck))
            j = 0 if k <= 2 else 1
            P[j] += a_k * w.real
            Qs[j] += (a_k * k) * w.imag
            R[j] += (a_k * k * k) * w.real
        for j, (a_, da_, dda_) in enumerate((amp, amp_h)):
            pos[:, 2] += a_ * P[j]
            vel[:, 2] += da_ * P[j] - a_ * dth * Qs[j]
            acc[:, 2] += dda_ * P[j] - (2 * da_ * dth + a_ * ddth) * Qs[j] - a_ * dth**2 * R[j]

    def _carried_path(self, b, tau, osc, dosc, ddosc):
        """The walking path (straight, or turning) plus the oscillations carried along with it:
        horizontal position, velocity and acceleration (n, 2)."""
        P, V, Acc = self._path(b, tau)
        if not b.get("turns", ()):
            return P + osc, V + dosc, Acc + ddosc
        psi_b, dpsi_b, ddpsi_b = self._heading(b, tau)
        c, s_ = np.cos(psi_b), np.sin(psi_b)
        rot = lambda z: np.column_stack([c * z[:, 0] - s_ * z[:, 1], s_ * z[:, 0] + c * z[:, 1]])
        perp = lambda z: np.column_stack([-z[:, 1], z[:, 0]])  # J z (90 deg to the left)
        Ro, Rdo, Rddo = rot(osc), rot(dosc), rot(ddosc)
        P = P + Ro
        V = V + Rdo + dpsi_b[:, None] * perp(Ro)
        Acc = (Acc + Rddo + 2 * dpsi_b[:, None] * perp(Rdo) + ddpsi_b[:, None] * perp(Ro)
               - (dpsi_b**2)[:, None] * Ro)
        return P, V, Acc

    def _head_angles(self, b, tau, th3, amp):
        """``(yaw, yaw', pitch, pitch', roll, roll')`` of the head in the bout frame: oscillations at
        the step (pitch) and stride (roll, yaw) rates, the body's turns (the head 'lead' s ahead)
        and glances to the side."""
        n = tau.size
        th, dth, ddth = th3
        A, dA, ddA = amp
        o = b["osc"]
        if b["step_hz"] > 0:
            pitch, dpitch, _ = harmonic(o["pitch"] * A, o["pitch"] * dA, o["pitch"] * ddA, th + 0.7, dth, ddth)
            roll, droll, _ = harmonic(o["roll"] * A, o["roll"] * dA, o["roll"] * ddA, th / 2 + 0.4, dth / 2, ddth / 2)
            yaw, dyaw, _ = harmonic(o["yaw"] * A, o["yaw"] * dA, o["yaw"] * ddA, th / 2 + 2.0, dth / 2, ddth / 2)
        else:
            pitch = dpitch = roll = droll = yaw = dyaw = np.zeros(n)
        if b.get("turns", ()):
            # the head turns with the body, 'lead' s ahead of it (it anticipates the new direction)
            hy, dhy, _ = self._heading(b, tau, lead=True)
            yaw = yaw + hy
            dyaw = dyaw + dhy
        if b.get("glances"):
            yaw = yaw.copy()
            dyaw = dyaw.copy()
            for tg, ang in b["glances"]:
                # out over 0.6 s, hold 0.8 s, back over 0.6 s
                s1, d1, _ = smoothstep((tau - tg) / 0.6)
                s2, d2, _ = smoothstep((tau - tg - 1.4) / 0.6)
                yaw += ang * (s1 - s2)
                dyaw += ang * (d1 - d2) / 0.6
        return yaw, dyaw, pitch, dpitch, roll, droll

    def evaluate(self, t):
        t = np.asarray(t, float)
        n = t.size
        k = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self.bouts) - 1)
        tr = _Tracks.zeros(n)
        label = np.zeros(n, np.int32)
        subject = np.zeros(n, np.int32)
        for i, a0, b0 in runs(k):
            b = self.bouts[i]
            sel = slice(a0, b0)
            tau = np.clip(t[sel] - b["t0"], 0.0, b["dur"])
            label[sel] = LABELS.index(TRUTH_LABEL.get(b["label"], b["label"]))
            subject[sel] = b["subject"]
            if b["label"] == "still":
                self._still_bout(b, tau, tr, sel)
            else:
                self._moving_bout(b, tau, tr, sel)
        q, gyro = self._sensor_rotation(tr, k, n)
        return Motion(pos=tr.pos, vel=tr.vel, acc=tr.acc, quat=q, gyro=gyro, field=tr.field,
                      extra={"label": Categorical(label, LABELS),
                             "subject": Categorical(subject, [s["name"] for s in self.subjects])})

    def _still_bout(self, b, tau, tr: _Tracks, sel: slice) -> None:
        """A still period into ``tr[sel]``: turn to the next heading, change posture, hand the
        device over (from one subject's mount to the next), with postural sway."""
        # turn to the next heading, change posture, hand the device over: one smooth move
        # over the middle of the still period (2 s margins either side)
        T = max(b["dur"] - 4.0, 1.0)
        s, ds, dds = smoothstep((tau - 2.0) / T)
        h = b["pos"]
        tr.pos[sel, 0], tr.pos[sel, 1] = h[0], h[1]
        tr.pos[sel, 2] = b["h0"] + (b["h1"] - b["h0"]) * s
        tr.vel[sel, 2] = (b["h1"] - b["h0"]) * ds / T
        tr.acc[sel, 2] = (b["h1"] - b["h0"]) * dds / T**2
        tr.psi[sel] = b["heading0"] + (b["heading1"] - b["heading0"]) * s
        tr.dpsi[sel] = (b["heading1"] - b["heading0"]) * ds / T
        tr.pit[sel] = b["pitch0"] + (b["pitch1"] - b["pitch0"]) * s
        tr.dpit[sel] = (b["pitch1"] - b["pitch0"]) * ds / T
        # postural sway: three slow tones (0.15-0.6 Hz), faded in and out over 1 s
        e, de, dde = envelope(tau, 0.0, b["dur"], 1.0)
        for f, ph, dp, da in b.get("sway", ()):
            w = 2 * np.pi * f
            c_, s2 = np.cos(w * tau + ph), np.sin(w * tau + ph)
            x, dx, ddx = e * c_, de * c_ - e * w * s2, dde * c_ - 2 * de * w * s2 - e * w * w * c_
            tr.pos[sel] += np.outer(x, dp)
            tr.vel[sel] += np.outer(dx, dp)
            tr.acc[sel] += np.outer(ddx, dp)
            tr.psi[sel] += x * da[2]
            tr.dpsi[sel] += dx * da[2]
            tr.pit[sel] += x * da[1]
            tr.dpit[sel] += dx * da[1]
            tr.rol[sel] += x * da[0]
            tr.drol[sel] += dx * da[0]
        qa, qb = self._mounts[b["prev_subject"]], self._mounts[b["subject"]]
        rel = Q.to_rotvec(Q.mul(Q.conj(qa), qb))
        ang = float(np.linalg.norm(rel))
        tr.mq[sel] = qa
        if ang > 1e-12:
            tr.max_[sel] = rel / ang
            tr.mth[sel] = ang * s
            tr.dmth[sel] = ang * ds / T

    def _moving_bout(self, b, tau, tr: _Tracks, sel: slice) -> None:
        """A bout (:meth:`_bout`) into ``tr[sel]``: its frame turned to the bout's heading and put
        at its position and height; the subject's mount; a car's field."""
        p, v, a, yaw, dyaw, pitch, dpitch, roll, droll = self._bout(b, tau)
        c, s_ = np.cos(b["heading"]), np.sin(b["heading"])
        R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
        tr.pos[sel] = p @ R.T + np.array([b["pos"][0], b["pos"][1], b["height"]])
        tr.vel[sel] = v @ R.T
        tr.acc[sel] = a @ R.T
        tr.psi[sel] = b["heading"] + yaw
        tr.dpsi[sel] = dyaw
        tr.pit[sel] = b["pitch"] + pitch
        tr.dpit[sel] = dpitch
        tr.rol[sel] = roll
        tr.drol[sel] = droll
        tr.mq[sel] = self._mounts[b["subject"]]
        if "field" in b:
            e, _, _ = envelope(tau, 0.0, b["dur"], RAMP_S)
            tr.field[sel] = e[:, None] * np.asarray(b["field"])

    @staticmethod
    def _sensor_rotation(tr: _Tracks, k, n: int):
        """``(quat (n, 4), gyro (n, 3))`` of the sensor: the head Rz(heading) Ry(pitch) Rx(roll), then
        the subject's mount (constant within a bout; during a hand-over qa * exp(u theta(t)) from
        one subject's mount to the next)."""
        qh, wh = euler_zyx(tr.psi, tr.dpsi, tr.pit, tr.dpit, tr.rol, tr.drol)
        q = np.empty((n, 4))
        gyro = np.empty((n, 3))
        for _, a0, b0 in runs(k):
            sel = slice(a0, b0)
            qm = tr.mq[a0]
            if np.any(tr.mth[sel]) or np.any(tr.dmth[sel]):
                qme = qmul(np.broadcast_to(qm, (b0 - a0, 4)), axis_angle(tr.max_[sel], tr.mth[sel]))
                q[sel] = qmul(qh[sel], qme)
                gyro[sel] = rotate_inverse(qme, wh[sel]) + tr.max_[sel] * tr.dmth[sel][:, None]
            else:
                q[sel] = qmul(qh[sel], qm)
                gyro[sel] = wh[sel] @ Q.to_matrix(qm)
        return q, gyro


@dataclass
class _Tracks:
    """The session's motion sample by sample as :meth:`Activities.evaluate` fills it bout by bout:
    head position, velocity, acceleration (n, 3); heading, pitch, roll and their rates; the
    mount quaternion, and during a hand-over its rotation axis and angle (and rate); the
    magnetic disturbance (n, 3)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    psi: np.ndarray
    dpsi: np.ndarray
    pit: np.ndarray
    dpit: np.ndarray
    rol: np.ndarray
    drol: np.ndarray
    mq: np.ndarray
    max_: np.ndarray
    mth: np.ndarray
    dmth: np.ndarray
    field: np.ndarray

    @classmethod
    def zeros(cls, n: int) -> _Tracks:
        """Every track at rest (zeros; the hand-over axis z) for ``n`` samples."""
        z3 = lambda: np.zeros((n, 3))
        z = lambda: np.zeros(n)
        return cls(pos=z3(), vel=z3(), acc=z3(), psi=z(), dpsi=z(), pit=z(), dpit=z(), rol=z(), drol=z(),
                   mq=np.zeros((n, 4)), max_=np.tile([0.0, 0.0, 1.0], (n, 1)), mth=z(), dmth=z(), field=z3())
