"""The ``skate`` scenario: a short-track speed-skating session as in thesis §5.3.

Track (ISU Special Regulations, short track: curve radius 8.00 m at the blocks; the track is
measured 0.50 m outside the blocks and is 111.12 m long): the reference line is two
semicircles of radius **8.5 m** joined by two straights of **28.856 m**
(2 x 28.856 + 2 pi 8.5 = 111.12 m). Skaters do not switch curvature instantly, so the line's
curvature is the nominal one smoothed with a 6 m Hann kernel (total turning and length are
unchanged; the line stays within ~0.2 m of the nominal oval). Track position ``s`` is arc
length along that line from the start, which is the exit of a curve; a half lap is 55.56 m,
from one curve exit to the next, and half-lap boundaries are the curve exits — where the
thesis's skaters straighten their heads and shift their weight outward, giving the minima of
lateral head acceleration that the laps stage looks for (§5.3.1, Fig. 5.6). Skating is
counter-clockwise (left turns), as in competition.

Motion:

- speed: 5 s standing still (the thesis assumes the device is still at power-on), a
  standing start (up to 3.5 m/s^2, falling with speed), then per half lap a target speed
  drawn in 6.0-9.6 m/s (a random walk, so consecutive half laps differ by up to ~1 m/s, as in
  Table 5.3 and Fig. 5.10); the skater tracks it with a first-order acceleration response
  (time constant 0.8 s, |a| <= 1.5 m/s^2 after the start), so every half-lap mean is within
  5.5-10 m/s. After the last half lap the skater glides down at ~1 m/s^2 and stands still.
- line: after each curve exit the skater drifts 0.4 m outward over 10 m and back in over the
  rest of the straight (weight transfer to the outside, §5.3.1).
- head: stroke sway +-7 cm at the stride rate (0.7-0.9 Hz, faster in curves and at the
  start), vertical bob 1.5 cm at twice that; height from 1.62 m standing to 1.07 m crouched
  at speed; roll into the curves ``-head_lean_ratio * atan(v^2 kappa / g)`` (kappa the line's
  curvature; the body leans exactly atan(v^2/(r g)), the head slightly less, ratio 0.85 by
  default) plus +-3 deg stroke roll; pitch (nose down) from 3 deg standing to 25 deg at 8 m/s
  ("tilted forward at speed", Fig. 5.8a) plus +-2 deg; yaw along the line plus +-4 deg at the
  stride rate (Fig. 5.7's periodic yaw).
- the head's lean lags the line's curvature by 3 m (~0.4 s): entering a curve the
  centripetal acceleration comes first, leaving it the head is still tilted while the
  centripetal acceleration has gone, so the *head-frame* lateral acceleration (the thesis's
  Fig. 5.6a: sensor axes, gravity removed with the initial head orientation) has a sharp
  minimum 0.2-0.35 s after every curve exit (-2..-5 m/s^2 after a 0.5 s moving average). In
  the gravity-free ENU acceleration the exit is the falling edge of the centripetal
  acceleration (v^2 kappa, ~1 g in the curves) instead.
- the device sits on the helmet a few degrees off the head axes (sd 4 deg per axis).
- magnetic field: the earth's, plus with ``rink_field_uT`` > 0 (default 0: off) the rink's
  steel (pipes and rebar under the ice): four smooth spatial waves (8-30 m wavelength,
  sd ``rink_field_uT`` per component at 1 m height, falling as 1/height); at 2 uT the
  magnetometer heading wanders by a few degrees around the track.

All motion is sampled on a 200 Hz grid and represented by quintic splines, so the position,
velocity, acceleration, angles and angular rates the engine uses are exactly consistent.
"""
from __future__ import annotations

import zlib

import numpy as np
from functools import lru_cache

from scipy.interpolate import CubicSpline, make_interp_spline

from headmon.errors import ConfigError
from headmon.quat import GRAVITY
from headmon.simulate.base import DEG, Scenario, small_rotation
from headmon.simulate.kinematics import Motion, chain, smoothstep, smoothstep7

TRACK_M = 111.12
RADIUS_M = 8.5           # measured line: 8.00 m block radius + 0.50 m
BLOCK_RADIUS_M = 8.0
STRAIGHT_M = (TRACK_M - 2 * np.pi * RADIUS_M) / 2
HALF_M = TRACK_M / 2
SMOOTH_M = 6.0
DS = 0.01                # m, grid step of the line
GRID_HZ = 200.0
PRE_S = 5.0
POST_S = 5.0
ROLL_LAG_M = 3.0         # the head's lean lags the line's curvature by this distance


def _line():
    """Smoothed reference line on a grid over one lap: s, x, y, heading, curvature."""
    n = int(round(TRACK_M / DS))
    s = np.arange(n) * DS
    # lap layout: straight [0, L), curve [L, L + pi R), straight, curve; s = 0 at a curve exit
    L, C = STRAIGHT_M, np.pi * RADIUS_M
    k = np.where(((s >= L) & (s < L + C)) | (s >= 2 * L + C), 1.0 / RADIUS_M, 0.0)
    w = int(round(SMOOTH_M / DS))
    ker = np.hanning(w + 2)[1:-1]
    ker /= ker.sum()
    kp = np.concatenate([k[-w:], k, k[:w]])
    ks = np.convolve(kp, ker, mode="same")[w:-w]
    ks *= (2 * np.pi) / (ks.sum() * DS)  # exactly one turn per lap
    psi = np.concatenate([[0.0], np.cumsum((ks[1:] + ks[:-1]) / 2) * DS])
    # Simpson-like accurate integration of the direction
    cx, cy = np.cos(psi), np.sin(psi)
    x = np.concatenate([[0.0], np.cumsum((cx[1:] + cx[:-1]) / 2) * DS])
    y = np.concatenate([[0.0], np.cumsum((cy[1:] + cy[:-1]) / 2) * DS])
    # close the loop (the residual is ~1e-6 m): remove the linear drift
    end_x = x[-1] + (cx[-1] + 1.0) / 2 * DS
    end_y = y[-1] + (cy[-1] + 0.0) / 2 * DS
    x -= end_x * s / TRACK_M
    y -= end_y * s / TRACK_M
    # centre the oval on the origin
    x -= (x.max() + x.min()) / 2
    y -= (y.max() + y.min()) / 2
    return s, x, y, psi, ks


@lru_cache(maxsize=1)
def _line_splines():
    """Periodic cubic splines (5 cm knots) of the line's x, y, heading (minus its mean
    growth) and curvature against s. (Linear interpolation would put a kink into the path at
    every grid step, which its second derivative turns into acceleration noise.)"""
    sg, xg, yg, psig, kg = _line()
    xs = np.append(sg[::5], TRACK_M)
    out = {}
    for name, vals in (("x", xg), ("y", yg), ("psi", psig - 2 * np.pi * sg / TRACK_M), ("kappa", kg)):
        out[name] = CubicSpline(xs, np.append(vals[::5], vals[0]), bc_type="periodic")
    return out


def _at(name, s):
    return _line_splines()[name](np.mod(s, TRACK_M))


def _offset(s):
    """Outward drift after each curve exit (negative = to the right = outward), and d/ds, d2/ds2."""
    u = np.mod(s, HALF_M)
    D, rise = 0.4, 10.0
    fall = STRAIGHT_M - rise - 1.0
    s1, d1, dd1 = smoothstep7(u / rise)
    s2, d2, dd2 = smoothstep7((u - rise) / fall)
    o = -D * (s1 - s2)
    do = -D * (d1 / rise - d2 / fall)
    ddo = -D * (dd1 / rise**2 - dd2 / fall**2)
    return o, do, ddo


from headmon.simulate.limits import HEAD_LEAN_MAX  # noqa: E402


class Skate(Scenario):
    name = "skate"

    def __init__(self, seed=0, laps=None, head_lean_ratio=0.85, rink_field_uT=0.0, duration=None, rate_hz=100.0):
        super().__init__()
        self.rate_hz = float(rate_hz)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"skate"), 1]))
        if laps is not None and int(laps) < 1:
            raise ConfigError(f"--laps (laps) must be at least 1, got {laps}")
        if duration is not None and float(duration) < 30:
            raise ConfigError(f"a skating session needs at least 30 s (one lap and the stops), got {duration} s")
        if not 0 <= float(head_lean_ratio) <= HEAD_LEAN_MAX:
            raise ConfigError(f"--head-lean-ratio (head_lean_ratio) must be in [0, {HEAD_LEAN_MAX:g}] (head roll as a "
                              f"fraction of the body's lean; 0: head upright, 1: with the body; got {head_lean_ratio!r})")
        if not float(rink_field_uT) >= 0:
            raise ConfigError(f"--rink-field (rink_field_uT) must be >= 0 uT (got {rink_field_uT!r})")
        self.head_lean_ratio = float(head_lean_ratio)
        self.rink_heading = float(rng.uniform(-np.pi, np.pi))
        self.mount = small_rotation(rng, 4.0)
        # rink disturbance: 4 spatial waves, wavelengths 8-30 m, rink_field_uT each at 1 m height
        # (its own random stream, so the option changes nothing else)
        self._rink_waves = []
        rng_rink = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(b"skate/rink"), 1]))
        for _ in range(4):
            lam, ang = rng_rink.uniform(8, 30), rng_rink.uniform(0, np.pi)
            k = 2 * np.pi / lam * np.array([np.cos(ang), np.sin(ang)])
            amp = rng_rink.normal(0, 1.0, 3) * float(rink_field_uT)
            self._rink_waves.append((k, float(rng_rink.uniform(0, 2 * np.pi)), amp))
        self.rink_field_uT = float(rink_field_uT)
        targets = self._targets(rng, 400)
        n_laps = 4 if laps is None else int(laps)
        if duration is not None and laps is None:
            n_laps = max(1, int((float(duration) - PRE_S - POST_S - 12.0) / (TRACK_M / 7.8)))
        while True:
            sim = self._speed(targets[: 2 * n_laps], rng_seed=seed)
            end = sim["t_stop"] + POST_S
            if duration is None or end <= float(duration) or n_laps == 1:
                break
            # too long for the requested duration: drop laps
            n_laps = max(1, min(n_laps - 1, int(n_laps * float(duration) / end)))
        if duration is not None and end > float(duration):
            raise ConfigError(f"{n_laps} lap(s) need {end:.0f} s; give --duration of at least that or fewer --laps")
        self.n_laps = n_laps
        self.duration_s = end if duration is None else float(duration)
        self.n_samples = int(round(self.duration_s * self.rate_hz))
        self._build(sim, rng)

    # ------------------------------------------------------------------ speed
    @staticmethod
    def _targets(rng, n):
        v = [float(rng.uniform(7.0, 8.5))]
        for _ in range(n - 1):
            v.append(float(np.clip(v[-1] + rng.normal(0, 0.6), 6.0, 9.6)))
        return np.array(v)

    def _speed(self, targets, rng_seed):
        dt = 1.0 / GRID_HZ
        nh = len(targets)
        t_max = PRE_S + nh * HALF_M / 5.0 + 60.0
        n = int(t_max / dt)
        s = np.zeros(n)
        v = np.zeros(n)
        a = np.zeros(n)
        tau = 0.8
        si, vi, ai = 0.0, 0.0, 0.0
        stop = None
        k_stop = n
        for k in range(n):
            t = k * dt
            if t >= PRE_S:
                h = int(si // HALF_M)
                if h < nh:
                    tgt = targets[h]
                    amax = 3.5 * max(0.15, 1 - vi / 11.0) if t - PRE_S < 8 else 1.5
                    cmd = np.clip(1.2 * (tgt - vi), -1.5, amax)
                else:
                    # glide down at ~1 m/s^2, then a critically damped stop (no jerk spike, no
                    # overshoot into negative speed)
                    cmd = max(-1.0, -0.83 * vi)
                    if vi <= 1e-4 and stop is None:
                        stop = t
                lag = 0.3 if (t - PRE_S < 1.0 or h >= nh) else tau
                ai += (cmd - ai) * dt / lag
                vi = max(0.0, vi + ai * dt)
                si += vi * dt
            s[k], v[k], a[k] = si, vi, ai
            if stop is not None and t > stop + 0.1:
                k_stop = k + 1
                break
        if stop is None:
            raise RuntimeError("skate speed profile did not stop")  # pragma: no cover
        # hold still after the stop
        extra = int((POST_S + 2.0) / dt)
        s = np.concatenate([s[:k_stop], np.full(extra, s[k_stop - 1])])
        t_grid = np.arange(s.size) * dt
        return {"t": t_grid, "s": s, "t_stop": stop + 0.1, "targets": targets}

    # ------------------------------------------------------------------ build
    def _build(self, sim, rng):
        sg, xg, yg, psig, kg = _line()
        self._line_grid = (sg, xg, yg, psig, kg)
        t = np.concatenate([np.arange(-2.0, 0.0, 1 / GRID_HZ), sim["t"], sim["t"][-1] + np.arange(1, 3 * GRID_HZ) / GRID_HZ])
        s = np.concatenate([np.zeros(int(2.0 * GRID_HZ)), sim["s"], np.full(3 * int(GRID_HZ) - 1, sim["s"][-1])])
        # the ODE's s(t) is C1 (acceleration continuous); its quintic spline gives v and dv/dt
        s_spl = make_interp_spline(t, s, k=5)
        v = s_spl(t, 1)
        self._s_spl = s_spl
        cs, sn = np.cos(self.rink_heading), np.sin(self.rink_heading)
        x = _at("x", s)
        y = _at("y", s)
        psi_unwrapped = _at("psi", s) + 2 * np.pi * s / TRACK_M
        kap = _at("kappa", s)
        nx, ny = -np.sin(psi_unwrapped), np.cos(psi_unwrapped)        # left normal (inward in curves)
        o, do, ddo = _offset(s)
        o = np.where(s > 0, o, 0.0)
        in_laps = (s > 0) & (s < 2 * self.n_laps * HALF_M)
        o = np.where(in_laps, o, 0.0)
        # stroke phase: stride-cycle frequency, faster in curves and during the start
        since = np.clip(t - PRE_S, 0, None)
        moving = smoothstep(v / 1.0)[0]
        curve = np.clip(kap * RADIUS_M, 0, 1)
        f = (0.7 + 0.2 * curve + 0.5 * np.exp(-since / 3.0)) * moving
        phase = np.cumsum(f) / GRID_HZ * 2 * np.pi + float(rng.uniform(0, 2 * np.pi))
        sway_amp = (0.06 - 0.025 * curve) * moving
        sway = sway_amp * np.sin(phase)
        lat = o + sway
        crouch = smoothstep(v / 4.0)[0]
        height = 1.62 - 0.55 * crouch + 0.015 * moving * np.sin(2 * phase + 0.5)
        px = x + nx * lat
        py = y + ny * lat
        # rotate the rink
        X = cs * px - sn * py
        Y = sn * px + cs * py
        self._pos_spl = make_interp_spline(t, np.column_stack([X, Y, height]), k=5)
        # head angles
        # the head leans late: it follows the curvature ROLL_LAG_M behind, so at a curve exit the
        # head is still tilted while the centripetal acceleration has gone -> the head-frame
        # lateral specific force dips (gravity leaks into y): the thesis's minima (Fig. 5.6a)
        sl = s - ROLL_LAG_M
        # (at the standing start the line begins in the tail of the smoothed curve: fade it in)
        kap_l = np.where(sl > 0, _at("kappa", sl), 0.0) * smoothstep(sl / 5.0)[0]
        ddo_l = np.where((sl > 0) & (sl < 2 * self.n_laps * HALF_M), _offset(sl)[2], 0.0)
        kline = kap_l + ddo_l
        roll = -self.head_lean_ratio * np.arctan(v**2 * kline / GRAVITY) + 3 * DEG * moving * np.sin(phase + 0.3)
        pitch = 3 * DEG + 22 * DEG * smoothstep(v / 8.0)[0] + 2 * DEG * moving * np.sin(2 * phase)
        yaw = (psi_unwrapped + self.rink_heading + np.arctan(np.where(in_laps, do, 0.0))
               + 4 * DEG * moving * np.sin(phase + 1.9))
        self._ang_spl = make_interp_spline(t, np.column_stack([yaw, pitch, roll]), k=5)
        self._grid_t = t
        self._meta(sim, rng)

    def _time_at(self, s_target):
        """Times (s) at which the track position first reaches each of ``s_target``."""
        tg = self._grid_t
        sg = self._s_spl(tg)
        out = []
        for st in np.atleast_1d(s_target):
            i = int(np.searchsorted(sg, st))
            lo, hi = tg[max(i - 1, 0)], tg[min(i, tg.size - 1)]
            for _ in range(60):  # bisection on the (monotone) spline
                mid = (lo + hi) / 2
                if self._s_spl(mid) < st:
                    lo = mid
                else:
                    hi = mid
            out.append((lo + hi) / 2)
        return np.array(out)

    def _meta(self, sim, rng):
        nh = 2 * self.n_laps
        bounds = np.arange(1, nh + 1) * HALF_M
        t_go = PRE_S
        ends = self._time_at(bounds)
        starts = np.concatenate([[t_go], ends[:-1]])
        halves = []
        for k in range(nh):
            tt = np.linspace(starts[k], ends[k], max(200, int((ends[k] - starts[k]) * 1000)))
            p = self._pos_spl(tt)
            head_d = float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))
            dur = ends[k] - starts[k]
            halves.append({"half_lap": k + 1, "t_start_s": float(starts[k]), "t_end_s": float(ends[k]),
                           "duration_s": float(dur), "distance_m": HALF_M, "mean_speed_mps": HALF_M / dur,
                           "target_speed_mps": float(sim["targets"][k]),
                           "head_path_distance_m": head_d, "head_mean_speed_mps": head_d / dur,
                           "ends_at": "curve exit"})
        self._half_bounds = np.concatenate([[0.0], bounds])
        sg, xg, yg, psig, kg = self._line_grid
        self.meta = {
            "half_laps": halves,
            "laps": self.n_laps,
            "track": {
                "length_m": TRACK_M, "radius_m": RADIUS_M, "block_radius_m": BLOCK_RADIUS_M,
                "straight_m": STRAIGHT_M, "curvature_smoothing_m": SMOOTH_M, "half_lap_m": HALF_M,
                "direction": "counter-clockwise", "rink_heading_rad": self.rink_heading,
                "centre_enu_m": [0.0, 0.0],
                "start": "standing start at s = 0, a curve exit; half-lap boundaries at the curve exits "
                         "(s = k * 55.56 m)",
                "exit_drift_m": 0.4,
                "why": "ISU short track: 8.00 m curve radius at the blocks, track measured 0.50 m outside "
                       "them (8.5 m), 111.12 m long -> straights (111.12 - 2 pi 8.5) / 2 = 28.856 m",
            },
            "head_lean_ratio": self.head_lean_ratio,
            "rink_field": {"doc": "B_dist(p) = sum_i amp_i cos(k_i . p_xy + phase_i) / max(p_z, 0.3 m), uT",
                           "waves": [{"k_per_m": k.tolist(), "phase": ph, "amp_uT": a.tolist()}
                                     for k, ph, a in self._rink_waves]},
            "mount_quat_sensor_to_head": self.mount.tolist(),
            "t_go_s": t_go, "t_stop_s": float(sim["t_stop"]),
        }

    def rink_field(self, pos):
        """World-frame magnetic disturbance (uT) at head positions (N, 3): the steel of the
        rink (refrigeration pipes and rebar under the ice, boards), modelled as a few smooth
        spatial waves whose amplitude falls off with height above the ice."""
        out = np.zeros_like(pos)
        h = np.clip(pos[:, 2], 0.3, None)
        for k, ph, amp in self._rink_waves:
            arg = pos[:, :2] @ k + ph
            out += np.outer(np.cos(arg), amp)
        return out * (1.0 / h)[:, None]

    # -------------------------------------------------------------- evaluation
    def evaluate(self, t):
        t = np.asarray(t, float)
        n = t.size
        pos = self._pos_spl(t)
        vel = self._pos_spl(t, 1)
        acc = self._pos_spl(t, 2)
        ang = self._ang_spl(t)
        dang = self._ang_spl(t, 1)
        ez, ey, ex = np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), np.array([1.0, 0, 0])
        q, gyro = chain([("rot", ez, ang[:, 0], dang[:, 0]), ("rot", ey, ang[:, 1], dang[:, 1]),
                         ("rot", ex, ang[:, 2], dang[:, 2]), ("const", self.mount)], n)
        s = self._s_spl(t)
        v = self._s_spl(t, 1)
        h = np.searchsorted(self._half_bounds, s, side="left")
        h = np.where((t >= PRE_S) & (h <= 2 * self.n_laps) & (s > 0), h, 0).astype(np.int16)
        return Motion(pos=pos, vel=vel, acc=acc, quat=q, gyro=gyro,
                      field=self.rink_field(pos) if self.rink_field_uT else None,
                      extra={"speed": v, "track_position": np.mod(s, TRACK_M), "distance_m": s, "half_lap": h})
