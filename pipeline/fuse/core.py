"""``headmon.fuse`` core: parameters, the incremental :class:`Fuser` and the array function :func:`fuse`.

One streaming core (:class:`Fuser`) serves the file wrapper (day-long files in batches),
``headmon live`` (sample batches as they arrive) and :func:`fuse` (whole arrays): feed
batches with :meth:`Fuser.update`, end with :meth:`Fuser.finish`. The state (filter,
FIR history, gap detector) carries across calls, so any split of a stream gives the same
output as one call (tested).

Per input sample the outputs are:

- ``orientation`` (N, 4): sensor-to-ENU quaternion (w, x, y, z); ``rpy`` (N, 3): the
  thesis's roll/pitch/yaw view (rad, ``headmon.quat.to_rpy``);
- ``gyro_bias`` (N, 3): estimated gyroscope bias, rad/s, sensor frame;
- ``flags`` (N,) uint8: :data:`FLAG_REST` (bit 0) rest detected, :data:`FLAG_MAG_REJECTED`
  (bit 1) magnetic disturbance detected / magnetometer rejected, :data:`FLAG_INIT` (bit 2)
  (re)initialising (the first ``init_s`` after the start or a gap), :data:`FLAG_INVALID`
  (bit 3) gyro or accelerometer sample was NaN/inf: no update, the last estimate is held;
- ``accel_world`` (N, 3): gravity-free ENU acceleration ``R(q) a - (0, 0, g)`` (thesis
  §2.3.4 eqs. 17-19 and gravity removal; with the current orientation, not only the initial
  one as the thesis did);
- ``imu_filtered`` (accel, gyro, mag): the Kaiser FIR of §2.3.2/§4.5.1 applied to the
  accelerometer and magnetometer, as the thesis (and the firmware) filter them; the gyroscope
  is passed through unfiltered unless ``fir_gyro`` (§4.5.1 filters only the accelerometer and
  magnetometer, whose angles are noisy; the gyro is integrated, which already smooths it). In
  ``zero_phase`` mode these rows are emitted M/2 samples late, each with its own time.

Gaps: a jump of more than ``max_gap_s`` in the time stamps or in the device sample index
(or a sample index going backwards) restarts everything (filter, FIR, initial alignment):
nothing is integrated across a gap. Shorter jumps (a few dropped samples) are bridged at
the nominal rate: online, the gyro rate is held over the missing sample periods (no
accelerometer/magnetometer update for them), so a dropped radio packet does not cost the
rotation it spanned. A run of invalid (NaN) samples longer than ``max_gap_s`` is a gap too.
A NaN magnetometer row just skips the magnetometer for that sample.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from headmon import quat as Q
from headmon.errors import ConfigError, DegenerateInput, check_number
from headmon.rate import estimate_rate_hz  # noqa: F401  (moved to headmon.rate; still imported from here)
from headmon.params import check, param
from headmon.fuse import fir as F
from headmon.fuse.align import gravity_free, initial_orientation
from headmon.fuse.headframe import MODES as HEAD_FRAME_MODES
from headmon.fuse.methods import (KALMAN_TILTS, ComplementaryEstimator, KalmanEstimator, KalmanNoise,
                                  VqfEstimator, vqf_offline)

FLAG_REST = 1
FLAG_MAG_REJECTED = 2
FLAG_INIT = 4
FLAG_INVALID = 8


# ----------------------------------------------------------------------------- the methods


def check_fir_cutoff(cutoff_hz: float, rate_hz: float, why: str, where: str = "") -> None:
    """ConfigError unless the FIR's cutoff is below the Nyquist frequency of ``rate_hz`` (a
    low-rate device, e.g. a GENEActiv or AX3 at 10-12.5 Hz, is below the thesis's 6 Hz x 2),
    naming a cutoff that fits (0.4 x the rate)."""
    if cutoff_hz >= rate_hz / 2:
        raise ConfigError(f"{where}--fir-cutoff-hz {cutoff_hz:g} Hz must be below the Nyquist frequency "
                          f"({rate_hz / 2:g} Hz: {why}); give one below it, e.g. --fir-cutoff-hz {0.4 * rate_hz:g}")

@dataclass(frozen=True)
class FuseMethod:
    """One orientation filter of ``headmon fuse --method`` (and ``live --method``): an entry of
    :data:`FUSE_METHODS`, the one list the option's choices and help, the filter's construction
    (:class:`Fuser`), its start and the ``--offline``/``--noise`` checks are read from."""

    name: str
    #: what the ``--method`` help says of it, after its name
    help: str
    #: ``make(params, ts_s)``: the estimator (an object with ``update(gyr, acc, mag)``,
    #: ``reset()``, and ``set_initial(q)`` unless self-starting; :mod:`headmon.fuse.methods`)
    make: Callable[[FuseParams, float], Any]
    #: True: it starts from its own first samples (VQF; the Kalman filter as schemas/kalman.md
    #: defines it, like the device). False: it starts from the initial alignment of the first
    #: ``init_s`` seconds (headmon.fuse.align, eqs. 12-16), and its rows wait for that window
    self_starting: bool
    #: ``--offline``: ``offline(params, gyr, acc, mag, ts_s)`` runs the acausal variant on one
    #: window (a dict of ``q``, ``bias``, ``rest``, ``mag_dist`` rows, as
    #: :func:`headmon.fuse.methods.vqf_offline`); None: the method has none
    offline: Callable[[FuseParams, Any, Any, Any, float], dict] | None = None
    #: ``--noise noise.json`` (``calibrate noise`` figures) sets its process noise
    #: (:func:`headmon.fuse.files.params_with_noise`)
    uses_noise: bool = False


def _make_vqf(p: FuseParams, ts: float) -> VqfEstimator:
    return VqfEstimator(ts, p.use_mag, p.vqf_kwargs())


def _make_complementary(p: FuseParams, ts: float) -> ComplementaryEstimator:
    return ComplementaryEstimator(ts, p.use_mag, p.comp_tau_acc_s, p.comp_tau_mag_s)


def _offline_vqf(p: FuseParams, gyr, acc, mag, ts: float) -> dict:
    return vqf_offline(gyr, acc, mag, ts, p.vqf_kwargs())


def _make_kalman(p: FuseParams, ts: float) -> KalmanEstimator:
    # schemas/kalman.md: the FIR of §4.5.1 (causal, as on the device) on accelerometer and magnetometer
    taps = F.kaiser_taps(p.fir_order, p.fir_beta, p.fir_cutoff_hz, 1.0 / ts)
    return KalmanEstimator(ts, p.use_mag, p.kalman_noise, taps=taps, tilt=p.kalman_tilt)


#: The fusion methods, by name, in the order ``--method`` lists them (the first is the default).
#: Adding one is its entry here (README "Where things go").
FUSE_METHODS: dict[str, FuseMethod] = {m.name: m for m in (
    FuseMethod("vqf", "VQF 2023, most accurate", _make_vqf, self_starting=True,
               offline=_offline_vqf),
    FuseMethod("complementary", "thesis Fig. 2.3", _make_complementary, self_starting=False),
    FuseMethod("kalman", "thesis App. B; the device's filter, schemas/kalman.md", _make_kalman,
               self_starting=True, uses_noise=True),
)}
METHODS = tuple(FUSE_METHODS)
_METHOD_HELP = "Orientation filter: " + ", ".join(f"{m.name} ({m.help})" for m in FUSE_METHODS.values()) + "."


@dataclass(frozen=True)
class FuseParams:
    """Tuning of ``headmon fuse``. Units are in the names; defaults are the recommended ones."""

    # param() fields are the `headmon fuse` options (headmon.params; cli/fuse.py generates them)
    method: str = param(METHODS[0], _METHOD_HELP, choices=METHODS)
    use_mag: bool = param(True, "9-axis fusion with the magnetometer; --no-mag: 6-axis (gyro and accelerometer; "
                          "heading then drifts).", option="--mag")
    # magnetic declination (deg, east positive): 9-axis headings refer to magnetic north; this
    # turns them to true-north ENU (q_enu = Rz(-declination) q_magnetic). 0: magnetic north.
    declination_deg: float = param(0.0, "Magnetic declination, east positive: 9-axis heading to true north "
                                   "(0: magnetic north).", unit="degrees", range={"at_least": -180, "at_most": 180})
    offline: bool = param(False, "Acausal offline VQF (uses future samples; recorded sessions only). Default: "
                          "online, as live.")
    rate_hz: float | None = param(None, "Sample rate. Default: from the device metadata, else the time stamps.",
                                  unit="Hz", range={"above": 0}, kind=float)
    # VQF: time constants (small = trust accelerometer/magnetometer, large = trust gyro)
    tau_acc_s: float = param(3.0, "VQF accelerometer time constant (small: trust the accelerometer). Use 10-20 "
                             "for speed skating: sustained centripetal acceleration in the turns "
                             "(pipeline/fuse/ACCURACY.md).", unit="s", range={"above": 0}, option="--tau-acc")
    tau_mag_s: float = param(9.0, "VQF magnetometer time constant (small: trust the magnetometer; 0 trusts its "
                             "heading at once; --no-mag ignores it).", unit="s", range={"at_least": 0},
                             option="--tau-mag")
    vqf_params: dict = field(default_factory=dict)  # any further VQF parameter (VQFParams names)
    # complementary filter time constants
    comp_tau_acc_s: float = 1.0
    comp_tau_mag_s: float = 5.0
    kalman_noise: KalmanNoise = KalmanNoise()
    # Kalman roll/pitch from the accelerometer: "euler" (atan2, exact) or "thesis" (eqs. 11-12 as printed)
    kalman_tilt: str = param("euler", "--method kalman: roll/pitch from the accelerometer as exact Euler angles "
                             "(atan2) or as thesis eqs. 11-12 print them (the device's COMPUTE_ORIENTATION has the "
                             "same choice; schemas/kalman.md).", choices=KALMAN_TILTS)
    # FIR (thesis §4.5.1): order M (even), Kaiser beta, cut-off (-6 dB point), mode
    fir_order: int = param(F.THESIS_ORDER, "FIR order M (even; delay M/2 samples). Thesis: 28.",
                           range={"at_least": 2})
    fir_beta: float = param(F.THESIS_BETA, "Kaiser window beta (the window's shape). Thesis: 4.11.",
                            range={"at_least": 0})
    fir_cutoff_hz: float = param(F.THESIS_CUTOFF_HZ, "FIR cut-off (-6 dB point). Thesis: 6 Hz.", unit="Hz",
                                 range={"above": 0})
    fir_mode: str = param("causal", "causal: as on the device (delay M/2 samples); zero_phase: "
                          "delay-compensated.", choices=F.MODES)
    fir_gyro: bool = param(False, "Low-pass the gyroscope in /imu_filtered too. Default: accelerometer and "
                           "magnetometer only, as the thesis (§4.5.1) and the device.")
    # gaps and (re)initialisation
    max_gap_s: float = param(1.0, "Gaps in time or sample index longer than this restart the filter.", unit="s",
                             range={"above": 0}, option="--max-gap")
    # gyroscope bias from the recording's still spans (headmon.fuse.bias), subtracted before the filter
    gyro_bias: str = param("auto", "Gyroscope bias: auto = measured on the recording's still spans (0.5 s blocks "
                           "whose gyro and accelerometer spread is at the sensor's noise, >= 3 s) and subtracted "
                           "before the filter, which tracks what remains; off = the filter's own estimate only "
                           "(VQF clips it at 2 deg/s).", choices=("auto", "off"))
    # the sensor -> head rotation recorded for stats, classify and the report (headmon.fuse.headframe)
    head_frame: str = param("none", "Head frame for the later stages: none (sensor axes as ingested, after its "
                            "--mount), mount (the ingested frame is the head's: a known --mount), auto (estimated "
                            "from the recording: vertical from upright still spans, forward from walking).",
                            choices=HEAD_FRAME_MODES)
    bridge_drops: bool = True  # online: hold the gyro rate over shorter drops (see Fuser._estimate)
    init_s: float = 2.0  # initial alignment window (still seconds) and FLAG_INIT duration
    offline_window_s: float = 3600.0  # offline: samples processed per window (bounds memory)
    offline_overlap_s: float = 60.0  # offline: context each side of a window

    def __post_init__(self):
        # messages name the `headmon fuse` options (the library field where there is no option),
        # so a user of the CLI can act on them as they are
        check(self)
        if self.offline and FUSE_METHODS[self.method].offline is None:
            have = " or ".join(m.name for m in FUSE_METHODS.values() if m.offline is not None)
            raise ConfigError(f"--offline is available for --method {have} only (got {self.method})")
        check_number("comp_tau_acc_s", self.comp_tau_acc_s, above=0, unit="s")
        check_number("comp_tau_mag_s", self.comp_tau_mag_s, above=0, unit="s")
        _check_vqf_params(self.vqf_params)
        if self.fir_order % 2:
            raise ConfigError(f"--fir-order must be an even whole number >= 2 (got {self.fir_order!r}) so the "
                              "FIR delay is a whole number of samples (order/2); the thesis uses 28")
        check_number("init_s", self.init_s, at_least=0, unit="s", hint=" (the initial alignment window)")
        check_number("offline_window_s", self.offline_window_s, above=0, unit="s")
        check_number("offline_overlap_s", self.offline_overlap_s, at_least=0, unit="s")
        if self.rate_hz is not None:
            check_fir_cutoff(self.fir_cutoff_hz, self.rate_hz, f"at --rate-hz {self.rate_hz:g}")

    def vqf_kwargs(self) -> dict:
        kw = {"tauAcc": self.tau_acc_s, "tauMag": self.tau_mag_s}
        kw.update(self.vqf_params)
        return kw

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        return d


#: VQF's time constants (s): filterCoeffs() asserts tau > 0 for some (an abort in C++, not an
#: exception), others divide by them; <= 0 switches a few of them off in VQF, which our
#: options never mean, so every one must be positive here
VQF_TIME_CONSTANTS = ("tauAcc", "restFilterTau", "biasForgettingTime", "magCurrentTau", "magRefTau")
#: VQF's durations (s), and tauMag (0: the heading follows the magnetometer at once): >= 0
VQF_DURATIONS = ("tauMag", "restMinT", "magNewTime", "magNewFirstTime", "magMinUndisturbedTime", "magMaxRejectionTime")
_VQF_OPTION = {"tauAcc": "--tau-acc", "tauMag": "--tau-mag"}


def _check_vqf_params(vp):
    if not isinstance(vp, dict):
        raise ConfigError(f"vqf_params must be a dict of VQF parameters (got {type(vp).__name__})")
    known = None
    if vp:
        try:
            from vqf import VQF
            known = set(VQF(0.01).params)
        except Exception:  # pragma: no cover - vqf is a dependency
            pass
    if known is not None:
        unknown = sorted(set(vp) - known)
        if unknown:
            raise ConfigError(f"vqf_params: unknown VQF parameter(s) {', '.join(unknown)}; VQF's are "
                              f"{', '.join(sorted(known))}")
    for k in VQF_TIME_CONSTANTS:
        if k in vp:
            name = f"vqf_params[{k!r}]" + (f" ({_VQF_OPTION[k]})" if k in _VQF_OPTION else "")
            check_number(name, vp[k], above=0, unit="s")
    for k in VQF_DURATIONS:
        if k in vp:
            check_number(f"vqf_params[{k!r}]" + (f" ({_VQF_OPTION[k]})" if k in _VQF_OPTION else ""), vp[k],
                         at_least=0, unit="s")


def _cat(parts, width, dtype=float):
    parts = [x for x in parts if x is not None and len(x)]
    if not parts:
        return np.empty((0,) + ((width,) if width else ()), dtype=dtype)
    return np.concatenate(parts, axis=0)


def gap_breaks(t, idx, last_t, last_idx, max_gap_s: float, gap_samples: float) -> tuple[np.ndarray, dict]:
    """Rows of a batch before which a stream restarts: a time gap over ``max_gap_s``, a sample
    index jump over ``gap_samples`` (or backwards), and the first row of the stream
    (``last_t`` None); with the reason of each. ``last_t``/``last_idx``: the previous batch's
    last row. Shared by :class:`Fuser` and :class:`headmon.fuse.tilt.TiltFuser`."""
    pt = np.concatenate([[last_t if last_t is not None else t[0]], t[:-1]])
    dt_s = (t - pt) / 1e9
    brk = dt_s > max_gap_s
    reasons = {int(i): f"time gap of {dt_s[i]:.3g} s" for i in np.flatnonzero(brk)}
    if idx is not None:
        pi = np.concatenate([[last_idx if last_idx is not None else idx[0]], idx[:-1]])
        di = idx - pi
        b2 = (di > gap_samples) | (di < 0)
        for i in np.flatnonzero(b2 & ~brk):
            reasons[int(i)] = f"sample index jump of {di[i]}"
        brk |= b2
    if last_t is None:
        brk[0] = True
        reasons[0] = "start"
    return brk, reasons


class Fuser:
    """Incremental fusion: ``update(t_ns, sample_index, gyro, accel, mag) -> outputs``.

    ``outputs`` is a dict with ``orientation`` (the rows for ``log_time``/``sample_index``,
    see the module doc) and ``imu_filtered``; both carry their own ``log_time`` and
    ``sample_index`` because some rows are emitted late: offline VQF works in windows, the
    zero-phase FIR lags M/2 samples, and complementary/Kalman hold back the first ``init_s``
    seconds after a (re)start until their initial alignment window is complete. The default
    (online VQF, causal FIR) returns every row it is given at once. Call :meth:`finish` after
    the last batch to flush what is still buffered.

    Live use (``headmon live``): one Fuser per stream, fed whatever batches arrive::

        f = Fuser(FuseParams(), rate_hz=100.0)
        out = f.update(t_ns, sample_index, gyro, accel, mag)  # (n,) / (n, 3) arrays, any n
        q = out["orientation"]["orientation"]                 # (n, 4) w, x, y, z, sensor-to-ENU
        flags = out["orientation"]["flags"]

    ``f.restarts`` lists (log_time, sample_index, reason) of the start and every restart.
    """

    def __init__(self, params: FuseParams = FuseParams(), rate_hz: float | None = None, bias_schedule=None):
        self.p = params
        self.rate_hz: float | None = rate_hz or params.rate_hz
        # headmon.fuse.bias.BiasSchedule or None: the bias subtracted before the filter (the
        # caller measures it on the whole recording; live has none and relies on the filter)
        self.bias_schedule = bias_schedule
        # set up by the first batch (_setup): the estimator FUSE_METHODS[method].make builds
        # (none offline) and the FIR
        self._est: Any = None
        self._fir: Any = None
        self._last_t: int | None = None
        self._last_idx: int | None = None
        self._since_init = 0  # samples since the last (re)start
        self._invalid_run = 0
        self._q_hold = np.full(4, np.nan)
        self._b_hold = np.zeros(3)
        self._prev_pos: int | None = None
        self._init_buf: dict | None = None
        self._bias_carry = np.zeros(3)
        self._fir_pending_t = np.empty(0, np.int64)
        self._fir_pending_i = np.empty(0, np.int64)
        self._fir_pending_g = np.empty((0, 3))  # the unfiltered gyro rows, when not fir_gyro
        # offline buffers
        self._buf: dict | None = None
        self._ctx: dict | None = None
        self.restarts: list[tuple[int, int, str]] = []  # (log_time, sample_index, reason) of the start and every restart

    # ---------------------------------------------------------------- setup
    def _setup(self, t_ns, idx):
        if self.rate_hz is None:
            if len(t_ns) < 2:
                raise DegenerateInput("cannot tell the sample rate from the first batch (fewer than two "
                                      "samples): pass rate_hz (--rate-hz)")
            self.rate_hz = estimate_rate_hz(t_ns, idx)
        self.ts = 1.0 / self.rate_hz
        taps = F.kaiser_taps(self.p.fir_order, self.p.fir_beta, self.p.fir_cutoff_hz, self.rate_hz)
        self._fir = F.FirFilter(taps, self.p.fir_mode)
        if not self.p.offline:
            self._est = FUSE_METHODS[self.p.method].make(self.p, self.ts)
        self._gap_samples = self.p.max_gap_s * self.rate_hz
        self._init_samples = int(round(self.p.init_s * self.rate_hz))

    # ---------------------------------------------------------------- breaks
    def _breaks(self, t, idx, valid):
        """Indices where the stream restarts (gap before that row), with reasons."""
        n = len(t)
        brk, reasons = gap_breaks(t, idx, self._last_t, self._last_idx, self.p.max_gap_s, self._gap_samples)
        # long runs of invalid samples: restart at the first valid sample after them
        inv = np.concatenate([[False], ~valid, [False]]).astype(np.int8)
        d = np.diff(inv)
        r0, r1 = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        carry = 0
        for a, b in zip(r0, r1):
            length = int(b - a) + (self._invalid_run if a == 0 else 0)
            if b == n:
                carry = length
            elif length > self._gap_samples and not brk[b]:
                brk[b] = True
                reasons[int(b)] = f"{length} invalid (NaN) samples"
        if valid[-1]:
            carry = 0
        self._invalid_run = carry
        return brk, reasons

    # ---------------------------------------------------------------- update
    #: rows processed per internal step: large batches are cut into cache-sized pieces
    #: (several times faster than whole-megasample temporaries; results are identical)
    SUB_BATCH = 32768

    def update(self, t_ns, sample_index, gyro, accel, mag=None) -> dict:
        t = np.asarray(t_ns, dtype=np.int64)
        n = len(t)
        if n > self.SUB_BATCH:
            outs = []
            for a in range(0, n, self.SUB_BATCH):
                b = a + self.SUB_BATCH
                outs.append(self.update(t[a:b], None if sample_index is None else sample_index[a:b], gyro[a:b],
                                        accel[a:b], None if mag is None else mag[a:b]))
            return {k: _merge([o[k] for o in outs]) for k in ("orientation", "imu_filtered")}
        idx = None if sample_index is None else np.asarray(sample_index, dtype=np.int64)
        gyr = np.asarray(gyro, dtype=float).reshape(n, 3)
        acc = np.asarray(accel, dtype=float).reshape(n, 3)
        mg = None if (mag is None or not self.p.use_mag) else np.asarray(mag, dtype=float).reshape(n, 3)
        if n == 0:
            return self._empty()
        if self._fir is None:
            self._setup(t, idx)
        valid = np.all(np.isfinite(gyr), axis=1) & np.all(np.isfinite(acc), axis=1)
        if mg is not None:
            mg = np.where(np.all(np.isfinite(mg), axis=1, keepdims=True), mg, 0.0)  # 0 = skip (VQF)
        # the filter sees the rate less the measured bias; /imu_filtered keeps the gyro as it came
        gyr_est = gyr if self.bias_schedule is None else gyr - self.bias_schedule.bias_at(t)
        brk, reasons = self._breaks(t, idx, valid)
        self._last_t = int(t[-1])
        if idx is not None:
            self._last_idx = int(idx[-1])
        starts = [int(i) for i in np.flatnonzero(brk)] + [n]
        if starts[0] != 0:
            starts = [0] + starts
        ori_parts, fir_parts = [], []
        for a, b in zip(starts[:-1], starts[1:]):
            restart = bool(brk[a])
            if restart:
                self.restarts.append((int(t[a]), int(idx[a]) if idx is not None else -1, reasons.get(int(a), "")))
            sl = slice(a, b)
            fir_parts.append(self._fir_step(t[sl], None if idx is None else idx[sl], gyr[sl], acc[sl],
                                            None if mg is None else mg[sl], restart))
            if self.p.offline:
                ori_parts.append(self._offline_step(t[sl], idx, sl, gyr_est[sl], acc[sl],
                                                    None if mg is None else mg[sl], valid[sl], restart))
            else:
                ori_parts.append(self._online_step(t[sl], None if idx is None else idx[sl], gyr_est[sl], acc[sl],
                                                   None if mg is None else mg[sl], valid[sl], restart))
        return {"orientation": _merge(ori_parts), "imu_filtered": _merge(fir_parts)}

    def finish(self) -> dict:
        """Flush buffered rows (offline VQF windows, the zero-phase FIR tail)."""
        if self._fir is None:
            return self._empty()
        ori = self._offline_flush() if self.p.offline else self._init_flush()
        fir = self._fir_flush()
        return {"orientation": ori if ori is not None else _merge([]), "imu_filtered": fir if fir is not None else _merge([])}

    def _empty(self):
        return {"orientation": _merge([]), "imu_filtered": _merge([])}

    # ---------------------------------------------------------------- FIR
    def _fir_flush(self):
        tail = self._fir.finish()
        if tail is None or not len(tail):
            return None
        out = self._fir_rows(tail)
        self._fir.reset()
        return out

    def _fir_rows(self, y):
        k = len(y)
        t, i = self._fir_pending_t[:k], self._fir_pending_i[:k]
        self._fir_pending_t, self._fir_pending_i = self._fir_pending_t[k:], self._fir_pending_i[k:]
        if self.p.fir_gyro:
            return {"log_time": t, "sample_index": i, "accel": y[:, 0:3], "gyro": y[:, 3:6], "mag": y[:, 6:9]}
        # the gyro of each row is its own sample's, as the device keeps it (no delay, no filter)
        g, self._fir_pending_g = self._fir_pending_g[:k], self._fir_pending_g[k:]
        return {"log_time": t, "sample_index": i, "accel": y[:, 0:3], "gyro": g, "mag": y[:, 3:6]}

    def _fir_step(self, t, idx, gyr, acc, mg, restart):
        parts = []
        if restart:
            f = self._fir_flush()
            if f is not None:
                parts.append(f)
            self._fir.reset()
        self._fir_pending_t = np.concatenate([self._fir_pending_t, t])
        self._fir_pending_i = np.concatenate([self._fir_pending_i, idx if idx is not None else np.full(len(t), -1)])
        m = mg if mg is not None else np.zeros_like(acc)
        if self.p.fir_gyro:
            y = self._fir.update(np.concatenate([acc, gyr, m], axis=1))
        else:
            self._fir_pending_g = np.concatenate([self._fir_pending_g, np.asarray(gyr, float)])
            y = self._fir.update(np.concatenate([acc, m], axis=1))
        if len(y):
            parts.append(self._fir_rows(y))
        return _merge(parts)

    # ---------------------------------------------------------------- online
    def _initial_q(self, gyr, acc, mg, valid):
        n = max(1, min(len(acc), self._init_samples))
        v = valid[:n]
        if not v.any():
            return None
        return initial_orientation(acc[:n][v], None if mg is None else mg[:n][v])

    def _flags_init(self, n, restart):
        if restart:
            self._since_init = 0
        k = np.arange(self._since_init, self._since_init + n)
        self._since_init += n
        return (k < self._init_samples).view(np.uint8) * np.uint8(FLAG_INIT)

    def _online_step(self, t, idx, gyr, acc, mg, valid, restart):
        """VQF and Kalman (schemas/kalman.md: it starts from its first sample, as on the device):
        process at once. Complementary starts from the initial alignment of the first
        ``init_s`` seconds (``headmon.fuse.align``, eqs. 12-16), so after a (re)start its rows are held back
        until that window is complete (or the segment ends): the result never depends on how
        the stream was cut into batches."""
        if FUSE_METHODS[self.p.method].self_starting:
            return self._online_process(t, idx, gyr, acc, mg, valid, restart)
        parts = []
        if restart:
            parts.append(self._init_flush())
            self._init_buf = {"t": t, "idx": idx, "gyr": gyr, "acc": acc, "mg": mg, "valid": valid}
        elif self._init_buf is not None:
            B = self._init_buf
            new = {"t": t, "idx": idx, "gyr": gyr, "acc": acc, "mg": mg, "valid": valid}
            self._init_buf = {k: None if B[k] is None else np.concatenate([B[k], new[k]]) for k in B}
        else:
            return self._online_process(t, idx, gyr, acc, mg, valid, False)
        if len(self._init_buf["t"]) >= max(1, self._init_samples):
            parts.append(self._init_flush())
        return _merge(parts)

    def _init_flush(self):
        B, self._init_buf = self._init_buf, None
        if B is None or not len(B["t"]):
            return None
        return self._online_process(B["t"], B["idx"], B["gyr"], B["acc"], B["mg"], B["valid"], True)

    def _online_process(self, t, idx, gyr, acc, mg, valid, restart):
        n = len(t)
        if restart:
            self._est.reset()
            self._q_hold = np.full(4, np.nan)
            self._b_hold = np.zeros(3)
            if not FUSE_METHODS[self.p.method].self_starting:
                q0 = self._initial_q(gyr, acc, mg, valid)
                if q0 is not None:
                    self._est.set_initial(q0)
        flags = self._flags_init(n, restart)
        if restart:
            self._prev_pos = None
        if valid.all():
            q, bias, rest, dist = self._estimate(t, idx, gyr, acc, mg)
        else:
            q = np.empty((n, 4))
            bias = np.empty((n, 3))
            rest = np.zeros(n, bool)
            dist = np.zeros(n, bool)
            vi = np.flatnonzero(valid)
            q[vi], bias[vi], rest[vi], dist[vi] = self._estimate(
                t[vi], None if idx is None else idx[vi], gyr[vi], acc[vi], None if mg is None else mg[vi])
            _hold(q, bias, valid, self._q_hold, self._b_hold)
            flags |= (~valid).view(np.uint8) * np.uint8(FLAG_INVALID)
        if n:
            self._q_hold, self._b_hold = q[-1].copy(), bias[-1].copy()
        flags |= rest.view(np.uint8) * np.uint8(FLAG_REST)
        flags |= dist.view(np.uint8) * np.uint8(FLAG_MAG_REJECTED)
        return self._rows(t, idx, q, bias, flags, acc)

    def _estimate(self, t, idx, gyr, acc, mg):
        """Run the estimator on valid rows; dropped samples in between are bridged.

        A step of ``d > 1`` sample periods since the previous valid sample (dropped packets,
        NaN rows; longer than ``max_gap_s`` is a restart instead) is integrated over its real
        length: the gyro rate is held over the ``d - 1`` missing periods (zero-order hold,
        as any integration assumes within a step), with no accelerometer or magnetometer
        update for them. Only the real samples' estimates are returned; nothing is invented
        in the output.
        """
        n = len(t)
        if n == 0:
            e = np.empty((0,))
            return np.empty((0, 4)), np.empty((0, 3)), e.astype(bool), e.astype(bool)
        if idx is not None and np.all(idx >= 0):
            pos = np.asarray(idx, dtype=np.int64)
            prev = self._prev_pos if self._prev_pos is not None else pos[0] - 1
            steps = np.diff(pos, prepend=prev)
        else:
            ts_ns = 1e9 * self.ts
            pos = np.asarray(t, dtype=np.int64)
            prev = self._prev_pos if self._prev_pos is not None else pos[0] - ts_ns
            steps = np.round(np.diff(pos.astype(float), prepend=float(prev)) / ts_ns).astype(np.int64)
        self._prev_pos = int(pos[-1])
        steps = np.clip(steps, 1, None)
        if self.p.bridge_drops and np.any(steps > 1):
            rep = np.repeat(np.arange(n), steps)
            last = np.cumsum(steps) - 1
            pad = np.ones(len(rep), bool)
            pad[last] = False
            g2 = gyr[rep]
            a2 = acc[rep]
            a2[pad] = 0.0  # VQF (and our filters) skip all-zero accelerometer/magnetometer rows
            m2 = None
            if mg is not None:
                m2 = mg[rep]
                m2[pad] = 0.0
            r = self._est.update(g2, a2, m2)
            return r["q"][last], r["bias"][last], r["rest"][last], r["mag_dist"][last]
        r = self._est.update(gyr, acc, mg)
        return r["q"], r["bias"], r["rest"], r["mag_dist"]

    def _rows(self, t, idx, q, bias, flags, acc):
        if self.p.declination_deg and self.p.use_mag:
            q = Q.mul(Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), -np.deg2rad(self.p.declination_deg)), q)
        q = Q.canonical(q)
        if self.bias_schedule is not None:  # the whole bias: measured before the filter + the filter's own
            bias = bias + self.bias_schedule.bias_at(t)
        return {"log_time": t, "sample_index": idx if idx is not None else np.full(len(t), -1, np.int64),
                "orientation": q, "rpy": Q.to_rpy(q), "gyro_bias": bias, "flags": flags,
                "accel_world": gravity_free(q, acc)}

    # ---------------------------------------------------------------- offline
    def _offline_step(self, t, idx_all, sl, gyr, acc, mg, valid, restart):
        parts = []
        if restart:
            f = self._offline_flush()
            if f is not None:
                parts.append(f)
            self._buf = None
            self._ctx = None
            self._q_hold = np.full(4, np.nan)
            self._b_hold = np.zeros(3)
            self._bias_carry = np.zeros(3)
        flags = self._flags_init(len(t), restart)
        idx = idx_all[sl] if idx_all is not None else np.full(len(t), -1, np.int64)
        m = mg if mg is not None else np.zeros_like(acc)
        new = {"t": t, "idx": idx, "gyr": gyr, "acc": acc, "mag": m, "valid": valid, "flags": flags}
        self._buf = new if self._buf is None else {k: np.concatenate([self._buf[k], new[k]]) for k in new}
        rate = self.rate_hz
        assert rate is not None   # set up by the first batch
        W = max(1, int(self.p.offline_window_s * rate))
        O = int(self.p.offline_overlap_s * rate)
        while len(self._buf["t"]) >= W + O:
            parts.append(self._offline_window(W, O))
        return _merge(parts)

    def _offline_flush(self):
        if self._buf is None or not len(self._buf["t"]):
            return None
        out = self._offline_window(len(self._buf["t"]), 0)
        self._buf = None
        self._ctx = None
        return out

    def _offline_window(self, W, O):
        """Run offline VQF on context + buffer[:W+O]; emit buffer[:W]."""
        B = self._buf
        assert B is not None   # _offline_step and _offline_flush call it with rows buffered
        ctx = self._ctx
        keys = ("gyr", "acc", "mag", "valid")
        take = {k: B[k][:W + O] for k in keys}
        if ctx is not None:
            take = {k: np.concatenate([ctx[k], take[k]]) for k in keys}
        nc = 0 if ctx is None else len(ctx["valid"])
        v = take["valid"]
        vi = np.flatnonzero(v)
        nt = len(v)
        q = np.full((nt, 4), np.nan)
        bias = np.zeros((nt, 3))
        rest = np.zeros(nt, bool)
        dist = np.zeros(nt, bool)
        if len(vi):
            # carry the bias learnt so far into this window: the offline estimator starts from
            # zero bias, and without a rest period (or, 6-axis, at all for the vertical axis)
            # it cannot learn it again, so it runs on pre-compensated rates
            carry = self._bias_carry
            offline = FUSE_METHODS[self.p.method].offline
            assert offline is not None  # FuseParams refuses --offline for a method without one
            r = offline(self.p, take["gyr"][vi] - carry, take["acc"][vi],
                        take["mag"][vi] if self.p.use_mag else None, self.ts)
            q[vi], bias[vi], rest[vi], dist[vi] = r["q"], r["bias"] + carry, r["rest"], r["mag_dist"]
        if ctx is not None and not self.p.use_mag:
            # 6-axis heading is arbitrary per window: align it to what was already emitted
            e = Q.mul(ctx["q"], Q.conj(q[:nc]))
            ang = 2 * np.arctan2(e[:, 3], e[:, 0])
            ok = np.isfinite(ang)
            if ok.any():
                off = np.arctan2(np.mean(np.sin(ang[ok])), np.mean(np.cos(ang[ok])))
                q = Q.mul(Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), off), q)
        q, bias, rest, dist = q[nc:nc + W], bias[nc:nc + W], rest[nc:nc + W], dist[nc:nc + W]
        valid = B["valid"][:W]
        if valid.any():
            self._bias_carry = bias[np.flatnonzero(valid)[-1]].copy()
        _hold(q, bias, valid, self._q_hold, self._b_hold)
        if len(q):
            self._q_hold, self._b_hold = q[-1].copy(), bias[-1].copy()
        flags = B["flags"][:W] | (~valid).view(np.uint8) * np.uint8(FLAG_INVALID)
        flags |= rest.view(np.uint8) * np.uint8(FLAG_REST) | dist.view(np.uint8) * np.uint8(FLAG_MAG_REJECTED)
        rows = self._rows(B["t"][:W], B["idx"][:W], q, bias, flags, B["acc"][:W])
        if O:
            ks = max(0, W - O)
            self._ctx = {k: B[k][ks:W] for k in keys}
            self._ctx["q"] = rows["orientation"][ks - W:] if W - ks else np.empty((0, 4))
        self._buf = {k: val[W:] for k, val in B.items()}
        return rows


def _hold(q, bias, valid, q_hold, b_hold):
    """Fill invalid rows with the last valid estimate (or ``q_hold`` before the first)."""
    if valid.all():
        return
    n = len(valid)
    pos = np.where(valid, np.arange(n), -1)
    last = np.maximum.accumulate(pos)
    before = last < 0
    src = np.where(before, 0, last)
    q[:] = np.where(before[:, None], q_hold, q[src])
    bias[:] = np.where(before[:, None], b_hold, bias[src])


def _merge(parts):
    parts = [p for p in parts if p is not None and len(p["log_time"])]
    if not parts:
        return {"log_time": np.empty(0, np.int64), "sample_index": np.empty(0, np.int64)}
    if len(parts) == 1:
        return parts[0]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


@dataclass
class Fused:
    """Result of :func:`fuse`: per-sample orientation outputs and the FIR-filtered IMU."""

    log_time: np.ndarray  # (N,) int64 ns
    sample_index: np.ndarray  # (N,)
    orientation: np.ndarray  # (N, 4) w, x, y, z sensor-to-ENU
    rpy: np.ndarray  # (N, 3) rad
    gyro_bias: np.ndarray  # (N, 3) rad/s
    flags: np.ndarray  # (N,) uint8
    accel_world: np.ndarray  # (N, 3) m/s^2 ENU, gravity removed
    imu_filtered: dict  # log_time, sample_index, accel, gyro, mag
    rate_hz: float
    restarts: list
    #: headmon.fuse.bias.StillSpan that set the bias (gyro_bias="auto"; steady turns set aside, split_turns)
    still_spans: list = field(default_factory=list)


def fuse(t_ns, gyro, accel, mag=None, sample_index=None, params: FuseParams = FuseParams(), rate_hz=None) -> Fused:
    """Fuse whole arrays: gyro (N, 3) rad/s, accel (N, 3) m/s^2, mag (N, 3) uT or None, sensor FLU.

    ``t_ns`` (N,) int64 ns; ``sample_index`` (N,) optional device counter (for gap detection).
    Inputs are not modified. See :class:`Fuser` and the module docs for the outputs.
    """
    if len(t_ns) == 0:
        raise DegenerateInput("nothing to fuse: the IMU stream has no samples")
    spans: list = []
    schedule = None
    if params.gyro_bias == "auto":
        from headmon.fuse import bias as B

        rate = rate_hz or params.rate_hz or estimate_rate_hz(t_ns, sample_index)
        _, schedule = B.estimate(t_ns, gyro, accel, rate, mag if params.use_mag else None,
                                 max_gap_s=params.max_gap_s)
        # the spans that set the bias, as fuse_file's gyro_bias record lists them (steady turns set aside)
        spans = schedule.spans if schedule is not None else []
        rate_hz = rate
    f = Fuser(params, rate_hz, bias_schedule=schedule)
    a = f.update(t_ns, sample_index, gyro, accel, mag)
    b = f.finish()
    o = _merge([a["orientation"], b["orientation"]])
    i = _merge([a["imu_filtered"], b["imu_filtered"]])
    assert f.rate_hz is not None   # the first batch sets it (from the time stamps when not given)
    return Fused(o["log_time"], o["sample_index"], o["orientation"], o["rpy"], o["gyro_bias"], o["flags"],
                 o["accel_world"], i, f.rate_hz, f.restarts, spans)
