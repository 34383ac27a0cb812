"""Head tilt from the accelerometer alone: ``headmon fuse`` on a recording without a gyroscope.

Several clinic devices (Axivity AX3, GENEActiv) have an accelerometer only. Without a
gyroscope no filter of :mod:`headmon.fuse.methods` applies; what remains is the thesis's own
tilt computation (§2.3.4): roll and pitch from the accelerometer (eqs. 11-12; here in their
exact z-y'-x'' form, :func:`headmon.fuse.align.roll_pitch_from_accel`, as ``--method
kalman`` and the initial alignment use them), on the accelerometer low-passed by the Kaiser
FIR of §2.3.2/§4.5.1 (eqs. 6-8: order 28, beta 4.11, 6 Hz; ``--fir-order``, ``--fir-beta``,
``--fir-cutoff-hz``, ``--fir-mode``), the low-pass the thesis puts on the accelerometer's
angles (§2.3.3: "accelerometer based angles are filtered using a low pass filter"; its
complementary filter without the gyroscope's high-passed branch). The rotation of eqs.
(17)-(18) then projects the measurements onto the level frame (eq. 19 with gamma = 0):

- ``/orientation``: ``q = Rz(0) Ry(pitch) Rx(roll)`` (sensor to a *level* frame whose x is
  the sensor's forward laid level). **Yaw is not observed**: with neither gyroscope nor
  magnetometer nothing measures a rotation about the vertical (§2.3.4: the heading "cannot
  be computed using only accelerometer data"). It is written as 0 -- not NaN -- because every
  reader rotates with the quaternion (gravity removal, the head frame, stats' linear
  acceleration), and a rotation about the vertical changes none of pitch, roll, the vertical
  or the horizontal norm; the file's ``fusion`` metadata says so (``method: accel-tilt``,
  ``yaw_observed: false``) and ``laps`` (which needs a heading) refuses such a file.
  ``gyro_bias`` is NaN (there is no gyroscope), ``flags`` carry FLAG_INIT (the first
  ``init_s`` after a start or gap) and FLAG_INVALID (a NaN accelerometer row: the last valid
  one is held through the filter, as the other methods hold their estimate).
- ``/accel_world``: gravity removed along the estimated tilt, ``R(q) a - (0, 0, g)``
  (eqs. 17-19 and the gravity removal of §2.3.4): its vertical part and horizontal norm are
  meaningful; its east/north split is in the level frame that turns with the head.
- ``/imu_filtered``: the FIR-filtered accelerometer (and magnetometer, NaN here), gyroscope
  NaN, exactly as the other methods write it.

Accuracy: the tilt is right when the head's own acceleration is small against g. While
walking or running the step accelerations that pass the 6 Hz filter tilt the estimate by
several degrees (``tests/acconly/test_fuse.py`` states the bound measured on a simulated
session against its true orientation). ``--fir-mode zero_phase`` removes the filter's
delay of M/2 samples (140 ms) for recorded files.

:class:`TiltFuser` streams with the interface of :class:`headmon.fuse.core.Fuser`
(``update``/``finish``/``restarts``), so the file wrapper feeds it the same batches. Gaps
(a time or sample-index jump of more than ``max_gap_s``, or the index going backwards)
restart the filter.
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.errors import DegenerateInput, HeadmonError
from headmon.fuse import fir as F
from headmon.fuse.align import gravity_free, roll_pitch_from_accel
from headmon.fuse.core import FLAG_INIT, FLAG_INVALID, gap_breaks  # the same bits as the filters'
from headmon.rate import estimate_rate_hz

#: the ``fusion.method`` of an accelerometer-only file
METHOD = "accel-tilt"
#: one line for people: what the file holds and what it lacks
NOTE = "accelerometer only (no gyroscope): tilt (pitch, roll) from the low-passed accelerometer, no yaw"

#: m/s^2: a filtered specific force whose norm is further than this from g is not gravity alone;
#: the tilt is held over it (the quasi-static test of headmon.fuse.quality, the same 1.5 m/s^2)
NORM_TOL = 1.5



def gyro_absent(meta: dict | None, gyro=None) -> bool:
    """True when a recording has no gyroscope: its device metadata says ``has_gyro: false``,
    or a fused file was fused by :data:`METHOD`, or ``gyro`` (the first samples' rates, (n, 3),
    when given) is all NaN -- how an accelerometer-only file's ``/imu`` is written. Either
    signals it (the one rule of fuse, classify, stats, laps, the report and study)."""
    md: dict = meta if isinstance(meta, dict) else {}
    dev = md.get("device")
    if isinstance(dev, dict) and dev.get("has_gyro") is False:
        return True
    fus = md.get("fusion")
    if not isinstance(fus, dict):
        fus = {}
    if fus.get("method") == METHOD:
        return True
    if gyro is not None:
        g = np.asarray(gyro, float)
        return g.size > 0 and not bool(np.isfinite(g).any())
    return False


#: samples of /imu that :func:`no_gyroscope` looks at (as fuse's no_magnetometer)
FIRST_SAMPLES = 1000


def no_gyroscope(f, meta=None) -> bool:
    """:func:`gyro_absent` of a :class:`~headmon.mcapio.StageFile` (its metadata and the first
    1000 samples of ``/imu``, or ``/imu_filtered`` of a fused file whose /imu is not beside it):
    one small read, the same cost for a day-long file."""
    meta = f.metadata if meta is None else meta
    if gyro_absent(meta):
        return True
    for topic in ("/imu", "/imu_filtered"):
        if topic not in f.topics:
            continue
        try:
            first = next(iter(f.iter_batches(topic, batch_size=FIRST_SAMPLES)), None)
        except HeadmonError:   # a linked /imu whose file is not beside this one: try the next topic
            continue
        if first is None or len(first["log_time"]) == 0:
            continue
        g = first.get("gyro")
        return g is None or gyro_absent(None, g[:FIRST_SAMPLES])
    return False


def tilt_quaternion(acc):
    """Sensor-to-level quaternions (N, 4) from specific force (N, 3) m/s^2: roll and pitch of
    eqs. (11)-(12) (exact z-y'-x'' form), yaw 0 (eqs. 17-19 with gamma = 0)."""
    roll, pitch = roll_pitch_from_accel(acc)
    return Q.canonical(Q.from_rpy(np.stack([roll, pitch, np.zeros_like(roll)], axis=-1)))


def _empty():
    e = np.empty(0, np.int64)
    return {"log_time": e, "sample_index": e}


def _cat(parts):
    parts = [p for p in parts if p is not None and len(p["log_time"])]
    if not parts:
        return _empty()
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


class TiltFuser:
    """Accelerometer-only fusion, streamed: ``update(t_ns, sample_index, gyro, accel, mag)``
    returns ``{"orientation": rows, "imu_filtered": rows}`` as :class:`headmon.fuse.core.Fuser`
    does (``gyro`` is ignored: it is absent); :meth:`finish` flushes the zero-phase FIR's
    tail. Any split of a stream into batches gives the same rows."""

    SUB_BATCH = 32768

    def __init__(self, params, rate_hz: float | None = None):
        self.p = params
        self.rate_hz = rate_hz or params.rate_hz
        self._fir: F.FirFilter | None = None
        self._last_t: int | None = None
        self._last_idx: int | None = None
        self._hold: np.ndarray | None = None       # last valid accelerometer row (held over NaN rows)
        self._since = 0              # samples since the last (re)start
        # rows given to the FIR and not yet emitted: time, index, raw accel, valid, init flag
        self._pend: dict[str, np.ndarray] | None = None
        self._tilt_hold: np.ndarray | None = None  # the last filtered row that read gravity (see _gated)
        self.held = 0                # rows whose tilt was held (norm off g by more than NORM_TOL)
        self.restarts: list[tuple[int, int, str]] = []   # (log_time, sample_index, reason) of every (re)start

    def _setup(self, t, idx):
        if self.rate_hz is None:
            if len(t) < 2:
                raise DegenerateInput("cannot tell the sample rate from the first batch (fewer than two samples): "
                                      "pass --rate-hz")
            self.rate_hz = estimate_rate_hz(t, idx)   # as Fuser: index steps discount dropped samples
        taps = F.kaiser_taps(self.p.fir_order, self.p.fir_beta, self.p.fir_cutoff_hz, self.rate_hz)
        self._fir = F.FirFilter(taps, self.p.fir_mode)
        self._gap = self.p.max_gap_s * self.rate_hz
        self._init = int(round(self.p.init_s * self.rate_hz))

    def _filter(self) -> F.FirFilter:
        """The FIR, made by :meth:`_setup` on the first batch."""
        assert self._fir is not None
        return self._fir

    def update(self, t_ns, sample_index, gyro, accel, mag=None) -> dict:
        t = np.asarray(t_ns, np.int64)
        n = len(t)
        if n == 0:
            return {"orientation": _empty(), "imu_filtered": _empty()}
        idx = None if sample_index is None else np.asarray(sample_index, np.int64)
        if self._fir is None:
            self._setup(t, idx)
        fir = self._filter()
        acc = np.asarray(accel, float).reshape(n, 3)
        mg = np.full((n, 3), np.nan) if mag is None else np.asarray(mag, float).reshape(n, 3)
        brk, why = gap_breaks(t, idx, self._last_t, self._last_idx, self.p.max_gap_s, self._gap)
        self._last_t = int(t[-1])
        if idx is not None:
            self._last_idx = int(idx[-1])
        cuts = sorted(set([0, *np.flatnonzero(brk).tolist(), n]))
        ori, filt = [], []
        for a, b in zip(cuts[:-1], cuts[1:]):
            if brk[a]:
                self.restarts.append((int(t[a]), int(idx[a]) if idx is not None else -1, why.get(a, "")))
                o, i = self._flush()
                ori.append(o)
                filt.append(i)
                fir.reset()
                self._since = 0
                self._hold = None
                self._tilt_hold = None
            o, i = self._segment(t[a:b], None if idx is None else idx[a:b], acc[a:b], mg[a:b])
            ori.append(o)
            filt.append(i)
        return {"orientation": _cat(ori), "imu_filtered": _cat(filt)}

    def _segment(self, t, idx, acc, mg) -> tuple[dict, dict]:
        n = len(t)
        valid = np.isfinite(acc).all(axis=1)
        a_in = acc.copy()
        if not valid.all():   # hold the last valid row over NaN rows (before the first: the first valid one)
            first = acc[np.argmax(valid)] if valid.any() else None
            hold = self._hold if self._hold is not None else first
            if hold is None:
                hold = np.array([0.0, 0.0, Q.GRAVITY])  # a segment without one valid row: flagged invalid throughout
            pos = np.where(valid, np.arange(n), -1)
            last = np.maximum.accumulate(pos)
            a_in = np.where((last >= 0)[:, None], acc[np.maximum(last, 0)], hold)
        if valid.any():
            self._hold = acc[np.flatnonzero(valid)[-1]].copy()
        k = self._since + np.arange(n)
        self._since += n
        flags = ((k < self._init).astype(np.uint8) * np.uint8(FLAG_INIT)) | ((~valid).astype(np.uint8)
                                                                               * np.uint8(FLAG_INVALID))
        new = {"t": t, "idx": idx if idx is not None else np.full(n, -1, np.int64), "acc": acc, "flags": flags}
        self._pend = new if self._pend is None else {kk: np.concatenate([self._pend[kk], new[kk]]) for kk in new}
        y = self._filter().update(np.concatenate([a_in, mg], axis=1))
        return self._rows(y)

    def _rows(self, y) -> tuple[dict, dict]:
        if y is None or not len(y):
            return _empty(), _empty()
        m = len(y)
        P = self._pend
        assert P is not None   # the FIR gives back only rows it was given (_segment keeps them here)
        t, idx, acc, flags = P["t"][:m], P["idx"][:m], P["acc"][:m], P["flags"][:m]
        self._pend = {kk: v[m:] for kk, v in P.items()}
        fa = y[:, 0:3]
        q = tilt_quaternion(self._gated(fa))
        nan3 = np.full((m, 3), np.nan)
        raw = np.where(np.isfinite(acc), acc, fa)     # a held row's gravity-free acceleration: the filter's
        ori = {"log_time": t, "sample_index": idx, "orientation": q, "rpy": Q.to_rpy(q), "gyro_bias": nan3,
               "flags": flags, "accel_world": gravity_free(q, raw)}
        filt = {"log_time": t, "sample_index": idx, "accel": fa, "gyro": nan3.copy(), "mag": y[:, 3:6]}
        return ori, filt

    def _gated(self, fa):
        """The filtered specific force whose direction gives the tilt: rows whose norm is more than
        :data:`NORM_TOL` from g (free fall in a jump, a sprint's push, braking) take the last row
        that read gravity (eqs. 11-12 hold only when the accelerometer reads gravity alone)."""
        norm = np.linalg.norm(fa, axis=1)
        good = np.abs(norm - Q.GRAVITY) <= NORM_TOL
        self.held += int((~good).sum())
        if good.all():
            self._tilt_hold = fa[-1].copy()
            return fa
        n = len(fa)
        pos = np.where(good, np.arange(n), -1)
        last = np.maximum.accumulate(pos)
        hold = self._tilt_hold if self._tilt_hold is not None else (fa[np.argmax(good)] if good.any() else None)
        out = np.where((last >= 0)[:, None], fa[np.maximum(last, 0)], fa if hold is None else hold)
        self._tilt_hold = out[-1].copy()
        return out

    def _flush(self):
        tail = self._fir.finish() if self._fir is not None else None
        return self._rows(tail)

    def finish(self):
        if self._fir is None:
            return {"orientation": _empty(), "imu_filtered": _empty()}
        o, i = self._flush()
        self._fir.reset()
        return {"orientation": o, "imu_filtered": i}


def summary_fields() -> dict:
    """The ``fusion`` metadata fields an accelerometer-only file adds (readers look for
    ``method == "accel-tilt"`` or ``yaw_observed is False``)."""
    return {"yaw_observed": False, "gyroscope": False, "note": NOTE,
            "tilt": "roll and pitch from the FIR low-passed accelerometer (thesis eqs. 11-12, 17-19; FIR §4.5.1); "
                    "yaw written as 0, not observed"}
