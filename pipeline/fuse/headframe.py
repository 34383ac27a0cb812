"""The head frame: the rotation sensor -> head (FLU: x naso-occipital forward, y interaural
left, z up) found from the recording itself (``headmon fuse --head-frame auto``), and the one
way every later stage applies it (:func:`sensor_to_head`, :func:`head_orientation`,
:func:`head_rates`).

How the frame is found (:func:`estimate_head_frame` on arrays, :func:`estimate_head_frame_file`
on a stage file's ``/imu`` in batches, one pass, memory a few numbers per second of recording):

- the recording is cut into windows of ``window_s`` (1 s). A window is *still* when every
  accelerometer axis varies by less than ``still_accel_sd`` and every gyroscope axis by less
  than ``still_gyro_sd`` (standard deviations: a biased gyroscope passes, its mean is not
  looked at; a recording without a gyroscope, all NaN, by the accelerometer alone). Its mean accelerometer direction is where "up" is in the sensor frame;
- *vertical*: of the still windows' up directions that are *upright* (within ``max_tilt_deg``
  of the sensor's own +z after ``ingest --mount``: sitting or standing, not lying), the most
  common one (:func:`mode_direction`: the peak of their histogram, then the mean of the
  windows within ``cluster_deg`` of it), so the posture held most of the still time wins over
  an occasional other (bent over handlebars). The head's z is that direction: the frame is
  the head *as held upright and still*; a habitual head pitch while still (a few degrees nose
  down is common) is read as part of the mount;
- *forward*: in windows of gait (the accelerometer band-passed to the step band
  ``step_band_hz``, 1.3-4 Hz, with a vertical RMS of at least ``gait_min_rms``), the 3x3
  covariance of the band-passed acceleration is summed; at the end it is projected onto the
  horizontal plane (normal to the vertical) and its principal axis is the head's x: the head
  surges forward and back at every step more than it sways sideways at that rate (the
  sideways sway is at half the step rate, below the band). Its sign is the one nearest the
  sensor's +x (after ``--mount``), since the sensor is worn roughly right and this refines it;
- y = z x x. Without upright still windows, the vertical comes from the mean accelerometer of
  the gait windows (over whole strides the head's acceleration averages out) and a note says
  so; without gait, the forward axis is the sensor's +x laid level (yaw 0) and a note says so;
  with neither, the rotation is the identity (sensor axes) and the note says that too.

The result (:class:`HeadFrame`, ``to_dict()`` goes into the ``fusion`` metadata as
``head_frame``) holds the rotation ``sensor_to_head`` (w, x, y, z: ``v_head = q v_sensor
q*``), the sensor's attitude in the head frame as roll, pitch (nose down positive), yaw and
total tilt in degrees, the seconds of still and gait data used, and its spread: the angular SD
of the single windows' estimates about the result and the standard error of the result
(SD / sqrt(windows)), for vertical and forward, and the ratio of the horizontal covariance's
eigenvalues (1: no preferred direction, large: a clear forward axis). ``confidence`` is
``good`` (the vertical from upright still windows and the forward axis from walking, each
from at least ``min_good_s`` of data with standard errors under 0.5 deg), ``fair`` (both
estimated, e.g. the vertical from walking), ``vertical only``, ``forward only`` or ``none``
(``given`` for ``--head-frame mount``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from headmon import quat as Q

MODES = ("none", "mount", "auto")
IDENTITY = (1.0, 0.0, 0.0, 0.0)
#: samples per accumulator update when reading a file (the read batch is cut into these)
SUB_BATCH = 65_536
#: what ``frame`` says in stats.parquet, activities.parquet and the report, by mode
FRAME_NAMES = {"none": "sensor", "mount": "head (mount)", "auto": "head (auto)"}


@dataclass(frozen=True)
class HeadFrameParams:
    """How :func:`estimate_head_frame` decides (units in the names)."""

    window_s: float = 1.0
    still_accel_sd: float = 0.15      # m/s^2, per axis
    still_gyro_sd: float = 0.05       # rad/s, per axis (about 3 deg/s: quiet standing sways ~1)
    max_tilt_deg: float = 30.0        # an upright still window's up is this close to the sensor's +z
    cluster_deg: float = 5.0          # the vertical: mean of the still windows this close to the most common
    step_band_hz: tuple = (1.3, 4.0)  # band of the step rate (walking 1.6-2.2 Hz, running 2.5-3.5)
    gait_min_rms: float = 0.8         # m/s^2: vertical RMS in the band that makes a window gait
    gait_max_rms: float = 15.0        # m/s^2: above this, not gait (impacts, a dropped sensor)
    min_good_s: float = 30.0          # seconds of each kind for confidence "good"


@dataclass
class HeadFrame:
    """The estimated sensor -> head rotation and how well it is known (module doc)."""

    mode: str
    sensor_to_head: tuple = IDENTITY
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    tilt_deg: float = 0.0
    vertical_from_s: float = 0.0
    forward_from_s: float = 0.0
    vertical_source: str = "none"     # "still", "gait" (mean accelerometer while walking) or "none"
    vertical_spread_deg: float | None = None
    vertical_se_deg: float | None = None
    forward_spread_deg: float | None = None
    forward_se_deg: float | None = None
    forward_eig_ratio: float | None = None
    confidence: str = "none"
    note: str = ""
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["sensor_to_head"] = [float(v) for v in self.sensor_to_head]
        d["frame"] = FRAME_NAMES[self.mode]
        d.pop("warnings")
        return d


def fixed_frame(mode: str) -> HeadFrame:
    """The frame of ``--head-frame none`` (sensor axes as ingest left them) or ``mount`` (the
    sensor after ``ingest --mount`` is taken as the head): the identity either way."""
    note = ("sensor axes as ingest wrote /imu (after its --mount, if any); not a head frame" if mode == "none"
            else "the sensor frame after ingest's --mount is taken as the head frame")
    return HeadFrame(mode=mode, confidence="given" if mode == "mount" else "none", note=note)


def _angle_deg(a, b):
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b))))


class HeadFrameAccumulator:
    """One pass over ``(accel, gyro)`` batches (sensor frame, m/s^2 and rad/s): per window a few
    numbers are kept (a day at 1 s windows: 86 400 x 15 floats), so the result can be robust
    (second passes over the window summaries) with memory that does not depend on the rate."""

    def __init__(self, rate_hz: float, params: HeadFrameParams = HeadFrameParams()):
        from scipy import signal

        self.p = params
        self.rate = float(rate_hz)
        self.n = max(8, int(round(params.window_s * self.rate)))
        lo, hi = params.step_band_hz
        hi = min(hi, 0.45 * self.rate)
        self._sos = signal.butter(2, [lo, hi], btype="bandpass", fs=self.rate, output="sos")
        self._zi = None
        self._rest_a = np.empty((0, 3))
        self._rest_g = np.empty((0, 3))
        self._rest_b = np.empty((0, 3))
        self.mean: list[np.ndarray] = []   # per window: mean accelerometer (3)
        self.still: list[np.ndarray] = []  # per window: still (bool)
        self.cov: list[np.ndarray] = []    # per window: 3x3 covariance of the band-passed accelerometer (6 numbers)

    def update(self, accel, gyro):
        from scipy import signal

        a = np.asarray(accel, float)
        g = np.asarray(gyro, float)
        if g.size and not np.isfinite(g).any():
            # no gyroscope (an accelerometer-only device, headmon.fuse.tilt): still windows by the
            # accelerometer's spread alone
            g = np.zeros_like(a)
        ok = np.isfinite(a).all(axis=1) & np.isfinite(g).all(axis=1)
        a, g = a[ok], g[ok]
        if not len(a):
            return
        if self._zi is None:
            self._zi = signal.sosfilt_zi(self._sos)[:, :, None] * a[0][None, None, :]
        b, self._zi = signal.sosfilt(self._sos, a, axis=0, zi=self._zi)
        a = np.concatenate([self._rest_a, a])
        g = np.concatenate([self._rest_g, g])
        b = np.concatenate([self._rest_b, b])
        k = len(a) // self.n
        m = k * self.n
        self._rest_a, self._rest_g, self._rest_b = a[m:], g[m:], b[m:]
        if k == 0:
            return
        A = a[:m].reshape(k, self.n, 3)
        G = g[:m].reshape(k, self.n, 3)
        B = b[:m].reshape(k, self.n, 3)
        self.mean.append(A.mean(axis=1))
        self.still.append((A.std(axis=1).max(axis=1) <= self.p.still_accel_sd)
                          & (G.std(axis=1).max(axis=1) <= self.p.still_gyro_sd))
        Bc = B - B.mean(axis=1, keepdims=True)
        C = np.einsum("kni,knj->kij", Bc, Bc) / self.n
        self.cov.append(C)

    def result(self, mode="auto") -> HeadFrame:
        """The head frame of the windows seen so far (the module doc's steps, one helper each)."""
        p = self.p
        if not self.mean:
            hf = HeadFrame(mode=mode, note="too short to estimate a head frame: sensor axes kept")
            hf.warnings.append("head frame: recording shorter than one window; sensor axes kept")
            return hf
        w = self._windows()
        notes: list[str] = []
        warn: list[str] = []
        vert, gait = _vertical(w, p, notes, warn)
        fwd = _forward(w, p, vert, gait, notes, warn)
        if vert.source == "gait":
            warn.append("head frame: no upright still span: the vertical is the mean accelerometer while walking "
                        "(less certain); record 10 s standing or sitting still for a better one")
        v, f = vert.direction, fwd.direction
        y = np.cross(v, f)
        R = np.stack([f, y, v])                         # rows: head axes in sensor coordinates
        q = Q.canonical(Q.from_matrix(R))
        rpy = np.degrees(Q.to_rpy(q[None])[0])         # the sensor's attitude in the head frame
        return HeadFrame(mode=mode, sensor_to_head=tuple(float(c) for c in q), roll_deg=float(rpy[0]),
                         pitch_deg=float(rpy[1]), yaw_deg=float(rpy[2]), tilt_deg=_angle_deg(v, _Z_NOM),
                         vertical_from_s=vert.n * p.window_s, forward_from_s=fwd.n * p.window_s,
                         vertical_source=vert.source, vertical_spread_deg=vert.spread_deg, vertical_se_deg=vert.se_deg,
                         forward_spread_deg=fwd.spread_deg, forward_se_deg=fwd.se_deg, forward_eig_ratio=fwd.eig_ratio,
                         confidence=_confidence(vert, fwd, p),
                         note="; ".join(notes) or "vertical from upright still spans, forward from walking",
                         warnings=warn)

    def _windows(self) -> _Windows:
        """The per-window summaries as arrays, with each window's up direction."""
        mean = np.concatenate(self.mean)
        norm = np.linalg.norm(mean, axis=1)
        good = norm > 0.5 * Q.GRAVITY
        u = np.zeros_like(mean)
        u[good] = mean[good] / norm[good, None]
        return _Windows(mean=mean, up=u, good=good, still=np.concatenate(self.still), cov=np.concatenate(self.cov))


_Z_NOM = np.array([0.0, 0.0, 1.0])
_X_NOM = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class _Windows:
    """The accumulator's windows: mean accelerometer (k, 3), its direction ``up`` (zero where
    the norm is under half of gravity: not ``good``), still (k,) and band-passed covariance (k, 3, 3)."""

    mean: np.ndarray
    up: np.ndarray
    good: np.ndarray
    still: np.ndarray
    cov: np.ndarray


@dataclass(frozen=True)
class _Vertical:
    """The head's z in sensor coordinates and what it rests on (``source`` "still", "gait" or "none")."""

    direction: np.ndarray
    source: str = "none"
    n: int = 0
    spread_deg: float | None = None
    se_deg: float | None = None


@dataclass(frozen=True)
class _Forward:
    """The head's x in sensor coordinates (``n`` 0: not estimated, the sensor's +x laid level)."""

    direction: np.ndarray
    n: int = 0
    spread_deg: float | None = None
    se_deg: float | None = None
    eig_ratio: float | None = None


def _spread(u, v) -> tuple[float, float]:
    """RMS angle (deg) of the unit vectors ``u`` about ``v``, and its standard error (RMS / sqrt(n))."""
    d = np.degrees(np.arccos(np.clip(u @ v, -1, 1)))
    spread = float(np.sqrt(np.mean(d ** 2)))
    return spread, spread / math.sqrt(len(u))


def _gait_windows(w: _Windows, p: HeadFrameParams, v) -> np.ndarray:
    """Gait windows: not still, with the vertical (found, or provisional) band RMS in range."""
    vert_var = np.einsum("i,kij,j->k", v, w.cov, v)
    return w.good & ~w.still & (vert_var >= p.gait_min_rms ** 2) & (vert_var <= p.gait_max_rms ** 2)


def _vertical(w: _Windows, p: HeadFrameParams, notes: list[str], warn: list[str]) -> tuple[_Vertical, np.ndarray]:
    """The vertical (module doc: from upright still windows, else from the gait windows' mean
    accelerometer, else the sensor's z with a warning) and the gait windows it defines."""
    cos_max = math.cos(math.radians(p.max_tilt_deg))
    upright = w.still & w.good & (w.up @ _Z_NOM >= cos_max)
    if upright.any():
        v, sel = mode_direction(w.up[upright], _Z_NOM, p.cluster_deg, p.max_tilt_deg)
        spread, se = _spread(w.up[upright][sel], v)
        return _Vertical(v, "still", int(sel.sum()), spread, se), _gait_windows(w, p, v)
    gait = _gait_windows(w, p, _Z_NOM)
    if gait.any():
        # no upright still span: over whole strides the head's acceleration averages out,
        # so the mean accelerometer of the gait windows points up
        m = w.mean[gait].mean(axis=0)
        if m @ _Z_NOM >= cos_max * np.linalg.norm(m):
            v = m / np.linalg.norm(m)
            spread, se = _spread(w.up[gait], v)
            notes.append("no upright still span: vertical from the mean accelerometer while walking")
            return _Vertical(v, "gait", int(gait.sum()), spread, se), _gait_windows(w, p, v)
    notes.append("no upright still span and no walking: vertical not estimated (sensor z kept)")
    held = w.still & w.good
    if held.any():   # still spans, but up is far from the sensor's +z: worn far from upright
        m = w.up[held].mean(axis=0)
        off = _angle_deg(m / np.linalg.norm(m), _Z_NOM)
        warn.append(f"head frame: the still spans' up is {off:.0f} deg from the sensor's +z (more than "
                    f"{p.max_tilt_deg:g}): the sensor is worn far from upright; give ingest --mount so that "
                    "+z is roughly up and +x forward (auto refines that), or the exact mount with fuse "
                    "--head-frame mount; sensor z kept")
    else:
        warn.append(f"head frame: no upright still span (>= {p.window_s:g} s with the accelerometer steady "
                    f"within {p.max_tilt_deg:g} deg of the sensor's +z) and no walking in the recording: "
                    "the vertical could not be estimated, sensor z kept; record 10 s standing or sitting "
                    "still, or give the mount (ingest --mount, fuse --head-frame mount)")
    return _Vertical(_Z_NOM), gait


def _forward(w: _Windows, p: HeadFrameParams, vert: _Vertical, gait, notes: list[str], warn: list[str]) -> _Forward:
    """Forward: the principal axis of the horizontal band-passed acceleration during gait, its
    sign nearest the sensor's +x; without gait the sensor's +x laid level."""
    v = vert.direction
    P = np.eye(3) - np.outer(v, v)
    if not gait.any():
        f = P @ _X_NOM
        if np.linalg.norm(f) < 1e-6:
            f = P @ np.array([0.0, -1.0, 0.0])
        notes.append("no walking: forward not estimated (yaw 0: the sensor's +x laid level)")
        if vert.source != "none":
            warn.append(f"head frame: no walking in the recording (no {p.window_s:g} s window with step-band "
                        f"vertical acceleration of {p.gait_min_rms:g} m/s^2 RMS or more): vertical only "
                        f"(from {vert.n * p.window_s:g} s still), yaw 0; forward is the sensor's +x laid level")
        return _Forward(f / np.linalg.norm(f))
    e1 = P @ _X_NOM
    if np.linalg.norm(e1) < 1e-6:
        e1 = P @ np.array([0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(v, e1)
    E = np.stack([e1, e2])                      # (2, 3) horizontal basis
    C2 = np.einsum("ai,kij,bj->kab", E, w.cov[gait], E)
    S = C2.sum(axis=0)
    ew, V = np.linalg.eigh(S)
    ax = V[:, 1]
    if ax[0] < 0:                               # the sign nearest the sensor's +x
        ax = -ax
    ratio = float(ew[1] / ew[0]) if ew[0] > 0 else float("inf")
    # spread: each gait window's own principal axis (mod 180 deg) about the result
    th = 0.5 * np.arctan2(2 * C2[:, 0, 1], C2[:, 0, 0] - C2[:, 1, 1])
    th0 = math.atan2(ax[1], ax[0])
    dth = (th - th0 + np.pi / 2) % np.pi - np.pi / 2
    f_n = int(gait.sum())
    f_spread = float(np.degrees(np.sqrt(np.mean(dth ** 2))))
    return _Forward(ax @ E, f_n, f_spread, f_spread / math.sqrt(f_n), ratio)


def _confidence(vert: _Vertical, fwd: _Forward, p: HeadFrameParams) -> str:
    """``good`` / ``fair`` / ``vertical only`` / ``forward only`` / ``none`` (module doc)."""
    if vert.source != "none" and fwd.n:
        assert vert.se_deg is not None and fwd.se_deg is not None   # set whenever a direction is estimated
        if (vert.source == "still" and vert.n * p.window_s >= p.min_good_s and fwd.n * p.window_s >= p.min_good_s
                and vert.se_deg < 0.5 and fwd.se_deg < 0.5):
            return "good"
        return "fair"
    return {True: "vertical only", False: "forward only" if fwd.n else "none"}[vert.source != "none"]


def mode_direction(u, ref=(0.0, 0.0, 1.0), radius_deg=5.0, span_deg=90.0):
    """The most common direction of unit vectors ``u`` (k, 3): the peak of their 1-deg histogram
    (smoothed) in angles about ``ref``, then the mean of the vectors within ``radius_deg`` of it,
    twice. Returns (direction, mask of the vectors used). A posture held most of the still time
    (standing, sitting upright) wins over the occasional other (bent over a bike, lying back)."""
    from scipy.ndimage import gaussian_filter

    u = np.asarray(u, float)
    r = np.asarray(ref, float)
    e1 = np.cross([0.0, 1.0, 0.0], r) if abs(r[1]) < 0.9 else np.cross(r, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(r, e1)
    c = u @ r
    a, b = np.degrees(np.arctan2(u @ e1, c)), np.degrees(np.arctan2(u @ e2, c))
    edges = np.arange(-span_deg, span_deg + 1.0, 1.0)
    H, _, _ = np.histogram2d(a, b, bins=[edges, edges])
    H = gaussian_filter(H, 1.5, mode="constant")
    ia, ib = np.unravel_index(int(np.argmax(H)), H.shape)
    a0, b0 = np.radians(edges[ia] + 0.5), np.radians(edges[ib] + 0.5)
    m = r + np.tan(a0) * e1 + np.tan(b0) * e2
    m /= np.linalg.norm(m)
    cos_r = math.cos(math.radians(radius_deg))
    sel = np.ones(len(u), bool)
    for _ in range(3):
        near = u @ m >= cos_r
        if not near.any():
            break
        sel = near
        m = u[sel].mean(axis=0)
        m /= np.linalg.norm(m)
    return m, sel


def estimate_head_frame(accel, gyro, rate_hz, params: HeadFrameParams = HeadFrameParams()) -> HeadFrame:
    """The head frame of whole arrays: ``accel`` (N, 3) m/s^2 and ``gyro`` (N, 3) rad/s in the
    sensor frame (after ``--mount``), ``rate_hz`` the sample rate. See the module doc."""
    acc = HeadFrameAccumulator(rate_hz, params)
    acc.update(accel, gyro)
    return acc.result("auto")


def estimate_head_frame_file(f, rate_hz, params: HeadFrameParams = HeadFrameParams(),
                             batch_size=1_000_000) -> HeadFrame:
    """The head frame of a :class:`~headmon.mcapio.StageFile`'s ``/imu``, read in batches
    (bounded memory for a day-long file). A gap only costs the window it falls in."""
    acc = HeadFrameAccumulator(rate_hz, params)
    for d in f.iter_batches("/imu", batch_size=batch_size):
        for a in range(0, len(d["accel"]), SUB_BATCH):   # cache-sized pieces: small temporaries
            acc.update(d["accel"][a:a + SUB_BATCH], d["gyro"][a:a + SUB_BATCH])
    return acc.result("auto")


# ------------------------------------------------------------------ the consumers' one way
def head_frame_meta(meta) -> dict | None:
    """The ``fusion.head_frame`` record of a fused file's metadata, or None (an older file, or
    not a fused one)."""
    fu = meta.get("fusion") if isinstance(meta, dict) else None
    hf = fu.get("head_frame") if isinstance(fu, dict) else None
    return hf if isinstance(hf, dict) else None


def sensor_to_head(meta) -> np.ndarray | None:
    """The rotation sensor -> head (4,) w, x, y, z that ``fuse --head-frame`` recorded, or None
    when the file has none (fused without ``--head-frame``, or before it existed: sensor axes).
    The identity for ``--head-frame mount``; None for ``none``."""
    hf = head_frame_meta(meta)
    if hf is None or hf.get("mode") == "none":
        return None
    q = hf.get("sensor_to_head")
    if not (isinstance(q, (list, tuple)) and len(q) == 4 and all(isinstance(v, (int, float)) for v in q)):
        return None
    q = np.asarray(q, float)
    n = np.linalg.norm(q)
    return q / n if n > 0 else None


def frame_name(meta) -> str:
    """What a table or the report says about the axes its figures are in: ``head (auto)``,
    ``head (mount)`` or ``sensor`` (also for files without a head-frame record)."""
    hf = head_frame_meta(meta)
    if hf is None or sensor_to_head(meta) is None:
        return "sensor"
    mode = hf.get("mode")
    return FRAME_NAMES.get(mode, "sensor") if isinstance(mode, str) else "sensor"


def head_orientation(orientation, q_s2h):
    """Head-to-ENU quaternions from the fused sensor-to-ENU ones: ``q_head = q_sensor (x)
    conj(q_s2h)`` (``q_s2h`` None: unchanged)."""
    if q_s2h is None:
        return orientation
    q = np.asarray(orientation, float)
    return Q.mul(q, np.broadcast_to(Q.conj(q_s2h), q.shape))


def head_rates(vectors, q_s2h):
    """Sensor-frame vectors (angular rate, specific force) (n, 3) in the head frame
    (``q_s2h`` None: unchanged)."""
    if q_s2h is None:
        return vectors
    v = np.asarray(vectors, float)
    return v @ Q.to_matrix(q_s2h).T


def head_frame_of(f, mode: str, rate_hz: float, batch_size=1_000_000) -> dict:
    """``fusion["head_frame"]`` for ``fuse --head-frame MODE`` on a StageFile ``f`` (its /imu
    read again in batches for ``auto``); the estimate's warnings are issued here, one line each."""
    import warnings

    from headmon.errors import HeadmonWarning

    if mode not in MODES:
        raise ValueError(f"head frame mode {mode!r}: one of {', '.join(MODES)}")
    hf = fixed_frame(mode) if mode != "auto" else estimate_head_frame_file(f, rate_hz, batch_size=batch_size)
    for w in hf.warnings:
        warnings.warn(f"{f.path}: {w}", HeadmonWarning, stacklevel=3)
    return hf.to_dict()


def describe(hf: dict | None) -> str:
    """One line for people about a ``head_frame`` record (None: a file without one)."""
    if not isinstance(hf, dict):
        return "sensor axes (the fused file has no head frame: fused before `fuse --head-frame` or without it)"
    mode = hf.get("mode")
    if mode == "none":
        return "sensor axes (fused with --head-frame none: the axes ingest wrote, after its --mount if any)"
    if mode == "mount":
        return "head axes = the sensor's after ingest's --mount (fused with --head-frame mount)"

    def num(k, fmt="{:.1f}"):
        v = hf.get(k)
        return fmt.format(v) if isinstance(v, (int, float)) else "?"
    vert = (f"vertical from {num('vertical_from_s', '{:g}')} s of {hf.get('vertical_source')} data (SE "
            f"{num('vertical_se_deg', '{:.2f}')} deg)" if hf.get("vertical_from_s") else
            "vertical not estimated (no upright still span or walking: the sensor's z)")
    fwd = (f"forward from {num('forward_from_s', '{:g}')} s of walking (SE {num('forward_se_deg', '{:.2f}')} deg)"
           if hf.get("forward_from_s") else "forward not estimated (no walking: yaw 0, the sensor's +x laid level)")
    return (f"head axes estimated from the recording (--head-frame auto, confidence {hf.get('confidence', '?')}): "
            f"the sensor sits pitched {num('pitch_deg')} deg (nose down +), rolled {num('roll_deg')} deg and turned "
            f"{num('yaw_deg')} deg (left +) against the head; {vert}, {fwd}")
