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
  Peaks are *upward* (ENU) maxima; the thesis's Figure 5.2 plots them as minima because its
  z axis pointed down.

  * walk: one dominant peak per step (heel strike into double support), a small secondary
    bump (< 35 %) in single support. Peak: thesis Table 5.1, 369 mg, sd 102 mg (subject
    means sd 60 mg, step-to-step the rest). Step rate 1.7-2.1 Hz (0.48-0.59 s), speed
    1.1-1.5 m/s. The real ear-worn walking recording in shared/data/eargait shows upward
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

While still, the head sways a little (three tones at 0.15-0.6 Hz, ~3 mm and ~0.3 deg each:
quiet-standing postural sway), so "still" is not numerically frozen.

Labels per bout are in ``truth["label"]`` and ``truth_meta["bouts"]``; subjects in
``truth["subject"]`` and ``truth_meta["subjects"]``.
"""
from __future__ import annotations

import zlib

import numpy as np

from headmon import quat as Q
from headmon.errors import ConfigError
from headmon.quat import GRAVITY
from headmon.simulate.base import DEG, Scenario, small_rotation
from headmon.simulate.kinematics import (Categorical, Motion, axis_angle, euler_zyx, qmul,
                                        rotate_inverse, runs, envelope, harmonic, smoothstep,
                                        smoothstep_integral)

ACTIVITIES = ("walk", "run", "sprint", "bike", "drive", "jump")
LABELS = ["still", *ACTIVITIES]
NHARM = 12
RAMP_S = 1.5
STILL_S = 14.0
SWAY_M = 0.003           # postural sway while still: ~3 mm per tone horizontally (1 mm vertically)
SWAY_RAD = 0.3 * np.pi / 180  # and ~0.3 deg per tone of head rotation
DEFAULT_BOUT_S = {"walk": 60.0, "run": 45.0, "sprint": 14.0, "bike": 60.0, "drive": 90.0, "jump": 15.0}

# posture: head height (m) above the floor and baseline pitch (rad, nose down) per activity
POSTURE = {"still": (1.62, 0.05), "walk": (1.62, 0.08), "run": (1.60, 0.12), "sprint": (1.55, 0.26),
           "jump": (1.62, 0.06), "bike": (1.40, 0.35), "drive": (1.15, 0.02)}


def _bump(phi, c, w):
    d = (phi - c + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / w) ** 2)


def _shape(kind, rng=None):
    """Fourier coefficients (k=1..NHARM, complex) of a zero-mean per-step acceleration shape
    with maximum 1 (unit: the peak)."""
    phi = np.arange(512) / 512
    if kind == "walk":
        a = _bump(phi, 0.05, 0.07) + 0.32 * _bump(phi, 0.52, 0.09) - 0.55 * _bump(phi, 0.30, 0.12)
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

    def __init__(self, seed=0, subjects=3, activities=ACTIVITIES, bout_s=None, duration=None, rate_hz=100.0):
        super().__init__()
        self.rate_hz = float(rate_hz)
        if isinstance(activities, str):
            activities = [a.strip() for a in activities.split(",") if a.strip()]
        bad = [a for a in activities if a not in ACTIVITIES]
        if bad or not activities:
            raise ConfigError(f"unknown activity {', '.join(bad) or '(none given)'}; choose from {', '.join(ACTIVITIES)}")
        if int(subjects) < 1:
            raise ConfigError(f"subjects must be at least 1, got {subjects}")
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities"), 1]))
        self.subjects = [_draw_subject(rng, i) for i in range(int(subjects))]
        self._mounts = [np.asarray(s["mount_quat_sensor_to_head"]) for s in self.subjects]
        self._build_schedule(rng, list(activities), bout_s, duration)
        # postural sway while still (its own random stream: the rest of the session is unchanged)
        rs = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"activities/sway"), 1]))
        for b in self.bouts:
            if b["label"] == "still":
                b["sway"] = [(float(rs.uniform(0.15, 0.6)), float(rs.uniform(0, 2 * np.pi)),
                              rs.normal(0, 1.0, 3) * [SWAY_M, SWAY_M, SWAY_M / 3],
                              rs.normal(0, 1.0, 3) * SWAY_RAD) for _ in range(3)]
        self.n_samples = int(round(self.duration_s * self.rate_hz))
        self.meta = {"bouts": [self._bout_meta(b) for b in self.bouts if b["label"] != "still"],
                     "segments": [self._bout_meta(b) for b in self.bouts],
                     "subjects": [dict(s) for s in self.subjects],
                     "activities": list(activities),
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
            raise ConfigError(f"duration must be positive, got {total} s")
        prev = {"label": "still", "heading": heading, "pitch": POSTURE["still"][1], "height": POSTURE["still"][0],
                "subject": 0}
        cycle = 0
        done = False
        while not done:
            for si, subj in enumerate(self.subjects):
                order = [acts[i] for i in rng.permutation(len(acts))]
                for act in order:
                    dur = float(bout_s) if bout_s else DEFAULT_BOUT_S[act] * rng.uniform(0.8, 1.2)
                    dur = max(dur, 2 * RAMP_S + 2)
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
                    pos = pos + b["advance"] * np.array([np.cos(heading), np.sin(heading)])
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
            b.update(step_hz=f, peak=peak, shape=_band_limited(SHAPES[act], f), v=s.get(f"{act}_mps", 0.0),
                     sway=s["sway_m"] * (0.0 if act == "jump" else (0.6 if act != "walk" else 1.0)),
                     surge=0.01 if act != "jump" else 0.0)
        elif act == "bike":
            f = s["bike_rpm"] / 60 * 2  # two pedal strokes per revolution
            b.update(step_hz=f, peak=0.04 * GRAVITY, shape=None, v=s["bike_mps"], sway=0.008, surge=0.0)
            b["vib"] = self._vibration(rng, 6, 6.0, 25.0, 0.045 * GRAVITY)
            b["osc"] = {k: v * 0.3 for k, v in b["osc"].items()}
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
        b["advance"] = self._forward(b, np.array([dur]))[0][0]
        return b

    @staticmethod
    def _vibration(rng, n, f_lo, f_hi, rms):
        f = rng.uniform(f_lo, f_hi, n)
        a = rng.uniform(0.5, 1.0, n)
        a = a * rms * np.sqrt(2) / np.sqrt(np.sum(a**2))  # acceleration amplitudes
        axis = rng.choice([1, 2], n, p=[0.3, 0.7])          # lateral or vertical
        return [(float(fi), float(ai), int(ax), float(rng.uniform(0, 2 * np.pi))) for fi, ai, ax in zip(f, a, axis)]

    def _bout_meta(self, b):
        d = {"label": b["label"], "subject": self.subjects[b["subject"]]["name"], "t_start_s": b["t0"],
             "t_end_s": b["t0"] + b["dur"]}
        if b["label"] in ("walk", "run", "sprint", "jump"):
            d.update(step_hz=b["step_hz"], step_period_ms=1000 / b["step_hz"], peak_mg=b["peak"] / GRAVITY * 1000,
                     speed_mps=b["v"])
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
        if "speed_mod" in b:
            W, X1 = b["speed_mod"]
            u = np.clip(tau - r, 0.0, dur - 2 * r)
            inside = (tau > r) & (tau < dur - r)
            s, c = np.sin(W * u), np.cos(W * u)
            x = x + X1 * (W * u - s)
            dx = dx + np.where(inside, X1 * W * (1 - c), 0.0)
            ddx = ddx + np.where(inside, X1 * W * W * s, 0.0)
        return x, dx, ddx

    def _bout(self, b, tau):
        n = tau.size
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        e, de, dde = envelope(tau, 0.0, b["dur"], RAMP_S)
        # amplitude modulation m(t) and cadence phase theta(t)
        m, dm, ddm = np.ones(n), np.zeros(n), np.zeros(n)
        for f, ph, eps in b["am"]:
            w = 2 * np.pi * f
            m += eps * np.sin(w * tau + ph)
            dm += eps * w * np.cos(w * tau + ph)
            ddm -= eps * w * w * np.sin(w * tau + ph)
        A, dA, ddA = e * m, de * m + e * dm, dde * m + 2 * de * dm + e * ddm
        f0 = b["step_hz"]
        fm, dlt = b["fm"]
        wm = 2 * np.pi * fm
        th = 2 * np.pi * f0 * tau + (2 * np.pi * f0 * dlt / wm) * np.sin(wm * tau) + b["phase0"]
        dth = 2 * np.pi * f0 * (1 + dlt * np.cos(wm * tau))
        ddth = -2 * np.pi * f0 * dlt * wm * np.sin(wm * tau)
        x, dx, ddx = self._forward(b, tau)
        pos[:, 0], vel[:, 0], acc[:, 0] = x, dx, ddx
        if f0 > 0:
            w0 = 2 * np.pi * f0
            if b["shape"] is not None:
                # z = A(t) sum_k a_k cos(k theta + beta_k): with P = sum a_k cos, Q = sum k a_k sin,
                # R = sum k^2 a_k cos (powers of exp(i theta) by recurrence, no trig per harmonic)
                #   dz = A' P - A theta' Q,  d2z = A'' P - (2 A' theta' + A theta'') Q - A theta'^2 R
                e1 = np.exp(1j * th)
                zk = np.ones_like(e1)
                P, Qs, R = np.zeros(n), np.zeros(n), np.zeros(n)
                for k, ck in enumerate(b["shape"], start=1):
                    zk = zk * e1
                    amp = -b["peak"] * abs(ck) / (k * w0) ** 2
                    w = zk * np.exp(1j * np.angle(ck))
                    P += amp * w.real
                    Qs += (amp * k) * w.imag
                    R += (amp * k * k) * w.real
                pos[:, 2] += A * P
                vel[:, 2] += dA * P - A * dth * Qs
                acc[:, 2] += ddA * P - (2 * dA * dth + A * ddth) * Qs - A * dth**2 * R
            else:  # bike: sinusoidal bounce at the pedal-stroke rate
                amp = -b["peak"] / w0**2
                z, dz, ddz = harmonic(amp * A, amp * dA, amp * ddA, th, dth, ddth)
                pos[:, 2] += z
                vel[:, 2] += dz
                acc[:, 2] += ddz
            if b["sway"]:
                y, dy, ddy = harmonic(b["sway"] * A, b["sway"] * dA, b["sway"] * ddA, th / 2, dth / 2, ddth / 2)
                pos[:, 1] += y
                vel[:, 1] += dy
                acc[:, 1] += ddy
            if b["surge"]:
                s0 = b["surge"]
                xx, dxx, ddxx = harmonic(s0 * A, s0 * dA, s0 * ddA, th + 1.3, dth, ddth)
                pos[:, 0] += xx
                vel[:, 0] += dxx
                acc[:, 0] += ddxx
        for fv, av, ax, ph in b["vib"]:
            w = 2 * np.pi * fv
            amp = -av / w**2
            z, dz, ddz = harmonic(amp * e, amp * de, amp * dde, w * tau + ph, np.full(n, w), np.zeros(n))
            pos[:, ax] += z
            vel[:, ax] += dz
            acc[:, ax] += ddz
        # head angles: oscillations at the step (pitch) and stride (roll, yaw) rates
        o = b["osc"]
        if f0 > 0:
            pitch, dpitch, _ = harmonic(o["pitch"] * A, o["pitch"] * dA, o["pitch"] * ddA, th + 0.7, dth, ddth)
            roll, droll, _ = harmonic(o["roll"] * A, o["roll"] * dA, o["roll"] * ddA, th / 2 + 0.4, dth / 2, ddth / 2)
            yaw, dyaw, _ = harmonic(o["yaw"] * A, o["yaw"] * dA, o["yaw"] * ddA, th / 2 + 2.0, dth / 2, ddth / 2)
        else:
            pitch = dpitch = roll = droll = yaw = dyaw = np.zeros(n)
        if b.get("glances"):
            yaw = yaw.copy()
            dyaw = dyaw.copy()
            for tg, ang in b["glances"]:
                # out over 0.6 s, hold 0.8 s, back over 0.6 s
                s1, d1, _ = smoothstep((tau - tg) / 0.6)
                s2, d2, _ = smoothstep((tau - tg - 1.4) / 0.6)
                yaw += ang * (s1 - s2)
                dyaw += ang * (d1 - d2) / 0.6
        return pos, vel, acc, yaw, dyaw, pitch, dpitch, roll, droll

    def evaluate(self, t):
        t = np.asarray(t, float)
        n = t.size
        k = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self.bouts) - 1)
        pos, vel, acc = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        psi, dpsi = np.zeros(n), np.zeros(n)
        pit, dpit = np.zeros(n), np.zeros(n)
        rol, drol = np.zeros(n), np.zeros(n)
        mq = np.zeros((n, 4))
        max_ = np.tile([0.0, 0.0, 1.0], (n, 1))
        mth, dmth = np.zeros(n), np.zeros(n)
        field = np.zeros((n, 3))
        label = np.zeros(n, np.int32)
        subject = np.zeros(n, np.int32)
        for i, a0, b0 in runs(k):
            b = self.bouts[i]
            sel = slice(a0, b0)
            tau = np.clip(t[sel] - b["t0"], 0.0, b["dur"])
            label[sel] = LABELS.index(b["label"])
            subject[sel] = b["subject"]
            if b["label"] == "still":
                # turn to the next heading, change posture, hand the device over: one smooth move
                # over the middle of the still period (2 s margins either side)
                T = max(b["dur"] - 4.0, 1.0)
                s, ds, dds = smoothstep((tau - 2.0) / T)
                h = b["pos"]
                pos[sel, 0], pos[sel, 1] = h[0], h[1]
                pos[sel, 2] = b["h0"] + (b["h1"] - b["h0"]) * s
                vel[sel, 2] = (b["h1"] - b["h0"]) * ds / T
                acc[sel, 2] = (b["h1"] - b["h0"]) * dds / T**2
                psi[sel] = b["heading0"] + (b["heading1"] - b["heading0"]) * s
                dpsi[sel] = (b["heading1"] - b["heading0"]) * ds / T
                pit[sel] = b["pitch0"] + (b["pitch1"] - b["pitch0"]) * s
                dpit[sel] = (b["pitch1"] - b["pitch0"]) * ds / T
                # postural sway: three slow tones (0.15-0.6 Hz), faded in and out over 1 s
                e, de, dde = envelope(tau, 0.0, b["dur"], 1.0)
                for f, ph, dp, da in b.get("sway", ()):
                    w = 2 * np.pi * f
                    c_, s2 = np.cos(w * tau + ph), np.sin(w * tau + ph)
                    x, dx, ddx = e * c_, de * c_ - e * w * s2, dde * c_ - 2 * de * w * s2 - e * w * w * c_
                    pos[sel] += np.outer(x, dp)
                    vel[sel] += np.outer(dx, dp)
                    acc[sel] += np.outer(ddx, dp)
                    psi[sel] += x * da[2]
                    dpsi[sel] += dx * da[2]
                    pit[sel] += x * da[1]
                    dpit[sel] += dx * da[1]
                    rol[sel] += x * da[0]
                    drol[sel] += dx * da[0]
                qa, qb = self._mounts[b["prev_subject"]], self._mounts[b["subject"]]
                rel = Q.to_rotvec(Q.mul(Q.conj(qa), qb))
                ang = float(np.linalg.norm(rel))
                mq[sel] = qa
                if ang > 1e-12:
                    max_[sel] = rel / ang
                    mth[sel] = ang * s
                    dmth[sel] = ang * ds / T
                continue
            p, v, a, yaw, dyaw, pitch, dpitch, roll, droll = self._bout(b, tau)
            c, s_ = np.cos(b["heading"]), np.sin(b["heading"])
            R = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
            pos[sel] = p @ R.T + np.array([b["pos"][0], b["pos"][1], b["height"]])
            vel[sel] = v @ R.T
            acc[sel] = a @ R.T
            psi[sel] = b["heading"] + yaw
            dpsi[sel] = dyaw
            pit[sel] = b["pitch"] + pitch
            dpit[sel] = dpitch
            rol[sel] = roll
            drol[sel] = droll
            mq[sel] = self._mounts[b["subject"]]
            if "field" in b:
                e, _, _ = envelope(tau, 0.0, b["dur"], RAMP_S)
                field[sel] = e[:, None] * np.asarray(b["field"])
        # head: Rz(heading) Ry(pitch) Rx(roll); then the subject's mount (constant within a bout;
        # during a hand-over qa * exp(u theta(t)) from one subject's mount to the next)
        qh, wh = euler_zyx(psi, dpsi, pit, dpit, rol, drol)
        q = np.empty((n, 4))
        gyro = np.empty((n, 3))
        for i, a0, b0 in runs(k):
            sel = slice(a0, b0)
            qm = mq[a0]
            if np.any(mth[sel]) or np.any(dmth[sel]):
                qme = qmul(np.broadcast_to(qm, (b0 - a0, 4)), axis_angle(max_[sel], mth[sel]))
                q[sel] = qmul(qh[sel], qme)
                gyro[sel] = rotate_inverse(qme, wh[sel]) + max_[sel] * dmth[sel][:, None]
            else:
                q[sel] = qmul(qh[sel], qm)
                gyro[sel] = wh[sel] @ Q.to_matrix(qm)
        return Motion(pos=pos, vel=vel, acc=acc, quat=q, gyro=gyro, field=field,
                      extra={"label": Categorical(label, LABELS),
                             "subject": Categorical(subject, [s["name"] for s in self.subjects])})
