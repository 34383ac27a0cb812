"""File wrapper of ``headmon fuse``: imu.mcap -> fused.mcap, streamed in batches.

Reads ``/imu`` (the output of ``calibrate apply``, or ``ingest``'s output directly) batch by
batch (``StageFile.iter_batches``) through one :class:`~headmon.fuse.core.Fuser`, so a
day-long file never has to fit in memory and the filter state carries across batches.
Writes ``/orientation`` (Orientation), ``/accel_world`` (AccelWorld), ``/imu_filtered``
(Imu: accelerometer and magnetometer Kaiser-FIR filtered as in §4.5.1, gyro as it came
unless ``--fir-gyro``), links ``/imu`` to the input (not copied: StageFile reads it from
there), copies ``/events`` and every metadata record through
(so later stages need only fused.mcap), adds ``fusion`` metadata (method and every
parameter, the sample rate, the restarts at gaps) and, for each restart, a ``fuse_restart``
event on ``/events``.
"""
from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field
from typing import Protocol

from headmon.results import RecordResult
from headmon.errors import ConfigError, HeadmonWarning, InputError
from headmon.fuse.bias import StillBlocks, TurnSplit, bias_schedule, bias_summary, split_turns
from headmon.fuse.core import FLAG_INIT, FLAG_INVALID, FLAG_MAG_REJECTED, FLAG_REST, Fuser, FuseParams, estimate_rate_hz
from headmon.fuse.core import FUSE_METHODS
from headmon.fuse.quality import GravityResidual, quality
from headmon.jsonvalues import jsonable, read_json
from headmon.rate import rate_from_metadata


def params_with_noise(params: FuseParams, noise: dict) -> FuseParams:
    """Apply ``calibrate noise`` figures (noise.json) to the filter parameters.

    Sensor properties from a still recording set the Kalman filter's process noise: the
    angle random walk (gyro white-noise density squared, rad^2/s) and the gyro bias random
    walk ((rad/s)^2/s). The measurement noise R of the accelerometer angles is left at its
    default because on a moving head it is dominated by head acceleration, not by the
    sensor noise a still recording shows. VQF's parameters are rate-independent time
    constants and thresholds tuned by its authors and are not changed by noise figures.
    """
    import dataclasses

    f = noise.get("filter", noise) if isinstance(noise, dict) else None
    if not isinstance(f, dict):
        raise ConfigError("noise file: expected the JSON object written by `headmon calibrate noise`")
    kn = params.kalman_noise
    changes = {}
    gyro_var = f.get("gyro_noise_var")
    rate = f.get("sample_rate_hz")
    if gyro_var and rate:
        # per-sample variance at the recording's rate -> density^2 (rad^2/s)
        changes["angle_rw_rad2_s"] = float(sum(gyro_var) / len(gyro_var) / rate)
    bias_rw = f.get("gyro_bias_rw_var_per_s")
    if bias_rw:
        changes["bias_rw_rad2_s3"] = float(sum(bias_rw) / len(bias_rw))
    if not changes:
        raise ConfigError("noise file has no gyro figures (gyro_noise_var, gyro_bias_rw_var_per_s); "
                          "write it with `headmon calibrate noise still.mcap -o noise.json`")
    return dataclasses.replace(params, kalman_noise=dataclasses.replace(kn, **changes))


#: topics fuse writes; everything else but /imu and /events is not carried over
FUSED_TOPICS = ("/orientation", "/accel_world", "/imu_filtered")


def _warn_refuse(src, dst, topics, meta):
    """A warning when ``src`` was fused already: its orientation is recomputed, not kept.

    Re-fusing is a normal way to try other filter settings (the output is another file, the
    input is never changed), so this warns instead of refusing; it says that the new file's
    results replace the old ones, and which later-stage topics it does not carry over.
    """
    old = [t for t in FUSED_TOPICS if t in topics]
    if not old:
        return
    prev = meta.get("fusion") if isinstance(meta.get("fusion"), dict) else {}
    how = f" (fused by {prev['method']})" if isinstance(prev.get("method"), str) else ""
    dropped = sorted(t for t in topics if t not in FUSED_TOPICS + ("/imu", "/events"))
    drop = f"; {', '.join(dropped)} are not copied" if dropped else ""
    warnings.warn(f"{src} already has {', '.join(old)}{how}: {dst} gets them recomputed from its /imu with these "
                  f"options, replacing the old ones{drop} ({src} is unchanged)", HeadmonWarning, stacklevel=3)


def uncalibrated_sensors(meta) -> list[str] | None:
    """Sensors ``calibrate apply`` left uncorrected (from the ``calibration`` metadata), or None
    when the file has no calibration record (ingest output: every sensor nominal)."""
    cal = meta.get("calibration")
    if not isinstance(cal, dict):
        return None
    applied = cal.get("applied")
    uncal = applied.get("uncalibrated") if isinstance(applied, dict) else None
    if isinstance(uncal, list):
        return [str(s) for s in uncal]
    sensors = cal.get("sensors")
    if isinstance(sensors, dict):
        return [s for s in ("accel", "gyro", "mag") if s not in sensors]
    return None  # not a `calibrate apply` record: nothing to say


def _how_to_fit(sensor) -> str:
    """``calibrate fit --method`` choices that fit ``sensor`` (headmon.calibrate.files.CALIBRATION_METHODS)."""
    from headmon.calibrate.files import methods_fitting
    return "|".join(methods_fitting(sensor))


def _warn_partial_calibration(src, meta, params, gyro=True):
    """Name the sensors a partial calibration left uncorrected that the filter uses
    (``gyro`` False: the recording has none, so it is not named)."""
    missing = uncalibrated_sensors(meta)
    if not missing:
        return
    used = [s for s in missing if (s != "mag" or params.use_mag) and (s != "gyro" or gyro)]
    if not used:
        return
    have = [s for s in ("accel", "gyro", "mag") if s not in missing]
    cal = meta["calibration"]
    what = f"the {cal['method']} calibration" if isinstance(cal.get("method"), str) else "the calibration"
    effect = {"accel": "tilt errors", "mag": "magnetometer rejection",
              "gyro": "gyro scale and axis errors (its bias is measured on the still spans)"
              if params.gyro_bias == "auto" else "drift from gyro bias"}
    fits = ", ".join(f"{s}: --method {_how_to_fit(s)}" for s in used)
    warnings.warn(f"{src}: no {' and '.join(used)} calibration ({what} applied to /imu covers "
                  f"{', '.join(have) or 'no sensor'} only; expect {' and '.join(effect[s] for s in used)}): fit "
                  f"{'it' if len(used) == 1 else 'them'} with `headmon calibrate fit ... --update cal.json` ({fits}) "
                  "and run `headmon calibrate apply` again", HeadmonWarning, stacklevel=3)


def load_noise(path) -> dict:
    return read_json(path, "noise file", hint="; write it with `headmon calibrate noise`")


#: samples whose magnetometer field :func:`no_magnetometer` looks at
FIRST_SAMPLES = 1000


def no_magnetometer(f, meta=None) -> bool:
    """True when the input (a :class:`~headmon.mcapio.StageFile` with ``/imu``) has no
    magnetometer: ingest says so (``device.has_mag`` false, a CSV without mag columns), or
    ``/imu`` has no mag field, or the first 1000 samples' field is all NaN (how a file
    without one is written). The one rule of ``fuse`` and ``laps``; it reads one small batch,
    not the file, so it costs the same for a day-long recording."""
    import numpy as np

    meta = f.metadata if meta is None else meta
    dev = meta.get("device") if isinstance(meta.get("device"), dict) else {}
    if dev.get("has_mag") is False:
        return True
    first = next(iter(f.iter_batches("/imu", batch_size=FIRST_SAMPLES)), None)
    if first is None:
        return False
    # a batch is "about" its size (a whole sample block): cut it, so the rule does not depend
    # on how the file was chunked
    return first.get("mag") is None or not bool(np.isfinite(first["mag"][:FIRST_SAMPLES]).any())


def file_still_spans(f, rate, params: FuseParams, batch_size):
    """Still spans of ``f``'s /imu (:mod:`headmon.fuse.bias`), read in batches (bounded memory:
    two spreads per 0.5 s block, and the other figures of the blocks that can be still): ``(spans, rate_hz)``; the rate from the first batch
    when ``rate`` is None, as the filter takes it."""
    blocks = None
    for d in f.iter_batches("/imu", batch_size=batch_size):
        if blocks is None:
            if rate is None:
                if len(d["log_time"]) < 2:
                    continue
                rate = estimate_rate_hz(d["log_time"], d["sample_index"])
            blocks = StillBlocks(rate, max_gap_s=params.max_gap_s, keep_all=False)
        m = d.get("mag") if params.use_mag else None
        blocks.add(d["log_time"], d["gyro"], d["accel"], m)
    if blocks is None:
        return [], rate
    return blocks.spans(), rate


@dataclass(frozen=True)
class FuseResult(RecordResult):
    """What :func:`fuse_file` did, typed: the figures of the ``fusion`` metadata record it wrote
    (the record itself, every key, is :meth:`as_dict`, as fuse_file returned it before)."""

    method: str                  # a FUSE_METHODS name
    mag: bool                    # 9-axis (False: 6-axis, by --no-mag or because the input has no magnetometer)
    offline: bool
    no_magnetometer_in_input: bool
    rate_hz: float
    samples: int
    restarts: list               # [{"log_time", "sample_index", "reason"}] of every restart after the start
    flag_counts: dict            # rest, mag_rejected, initialising, invalid: samples with that flag
    parameters: dict             # every FuseParams field, as written
    noise_file_used: bool
    input_uncalibrated: list | None   # sensors calibrate apply left uncorrected (None: no calibration record)
    gyro_bias: dict              # headmon.fuse.bias.bias_summary, or {"method": "off ..."}
    quality: dict                # headmon.fuse.quality.quality: figures, thresholds, warnings
    head_frame: dict | None      # headmon.fuse.headframe.head_frame_of
    yaw_observed: bool | None    # False: accelerometer only (headmon.fuse.tilt), yaw written as 0; None: observed
    record: dict = field(repr=False, compare=False, default_factory=dict)   # the metadata record, every key


#: samples per read batch of fuse_file (``--batch-size``'s default)
BATCH_SIZE = 1_000_000


class _StreamFuser(Protocol):
    """What fuse_file asks of its filter: :class:`~headmon.fuse.core.Fuser` or
    :class:`~headmon.fuse.tilt.TiltFuser` (no gyroscope)."""

    SUB_BATCH: int
    rate_hz: float | None
    restarts: list[tuple[int, int, str]]

    def update(self, t_ns, sample_index, gyro, accel, mag=None) -> dict: ...

    def finish(self) -> dict: ...


@dataclass(frozen=True)
class _Setup:
    """How the input is fused, once the options met the file: ``params`` as the filter runs
    them (noise figures applied, 6-axis without a magnetometer in the input)."""

    params: FuseParams
    no_gyro: bool              # no gyroscope: headmon.fuse.tilt's accel-tilt instead of params.method
    no_mag_input: bool         # 9-axis asked for, but the input has no magnetometer
    noise_used: bool           # --noise given and used by the method

    @property
    def method(self) -> str:
        """The method that runs (what the record and the restart events name)."""
        from headmon.fuse.tilt import METHOD
        return METHOD if self.no_gyro else self.params.method


def _imu_samples(src, topics) -> int:
    """Samples of ``src``'s /imu; InputError when it has none or no /imu (saying what to run first)."""
    if "/imu" not in topics:
        have = ", ".join(sorted(topics)) or "no topics"
        hint = (" (this looks like raw device counts: run `headmon ingest` first)" if "/imu_raw" in topics
                else "; fuse needs the output of `headmon ingest` or `headmon calibrate apply`")
        raise InputError(f"{src}: no /imu channel ({have}){hint}")
    n_total = topics["/imu"][1]
    if n_total == 0:
        raise InputError(f"{src}: /imu has no samples; nothing to fuse")
    return n_total


def _known_rate(src, params: FuseParams, meta) -> float | None:
    """The sample rate before the data is read (--rate-hz, else the device record; None: from
    the time stamps later), its FIR cutoff checked against it before anything is written or warned."""
    rate = params.rate_hz
    if rate is None:
        rate = rate_from_metadata(meta, records=("device",))
    if rate is not None:
        from headmon.fuse.core import check_fir_cutoff
        check_fir_cutoff(params.fir_cutoff_hz, rate, f"the file is sampled at {rate:g} Hz", where=f"{src}: ")
    return rate


def _apply_noise(params: FuseParams, noise, no_gyro: bool) -> tuple[FuseParams, bool]:
    """``params`` with the noise file's figures (:func:`params_with_noise`; the file is checked even
    when it is not used, and a warning says when it is not), and whether the method uses them."""
    from headmon.fuse.tilt import METHOD

    noise_used = noise is not None and FUSE_METHODS[params.method].uses_noise and not no_gyro
    if noise is None:
        return params, noise_used
    params = params_with_noise(params, noise)
    if no_gyro:
        warnings.warn(f"--noise is ignored: the recording has no gyroscope, and its tilt from the accelerometer "
                      f"({METHOD}) has no process noise to set", HeadmonWarning, stacklevel=3)
    elif not noise_used:
        users = [m.name for m in FUSE_METHODS.values() if m.uses_noise]
        warnings.warn(f"--noise sets only the {'/'.join(users)} method's process noise; --method {params.method} "
                      f"does not use it (ignored): add --method {users[0]} to use it", HeadmonWarning, stacklevel=3)
    return params, noise_used


def _refuse_without_gyro(src, params: FuseParams, method_given: bool) -> None:
    """ConfigError for an asked-for method or --offline on a recording without a gyroscope."""
    from headmon.fuse.tilt import METHOD

    if method_given or params.offline:
        what = f"--method {params.method}" if method_given else "--offline (offline VQF)"
        raise ConfigError(f"{src}: {what} needs a gyroscope, and this recording has none "
                          "(device has_gyro false / the gyro columns are all NaN); leave it out: fuse then "
                          f"computes tilt (pitch, roll) from the low-passed accelerometer ({METHOD}, no yaw)")


class _FusedOutput:
    """Writes the fuser's rows (/orientation, /accel_world, /imu_filtered) as they come and keeps
    what the record needs of them: the flag counts and the gravity residual (headmon.fuse.quality)."""

    def __init__(self, w, fuser: _StreamFuser):
        self.w = w
        self.fuser = fuser
        self.gravity: GravityResidual | None = None
        self.n_flags = {"rest": 0, "mag_rejected": 0, "initialising": 0, "invalid": 0}

    def put(self, out: dict) -> None:
        """Write one ``update``/``finish`` result."""
        o = out["orientation"]
        if len(o["log_time"]):
            self.w.write("/orientation", "Orientation", o["log_time"], sample_index=o["sample_index"],
                         orientation=o["orientation"], rpy=o["rpy"], gyro_bias=o["gyro_bias"], flags=o["flags"])
            self.w.write("/accel_world", "AccelWorld", o["log_time"], sample_index=o["sample_index"],
                         accel=o["accel_world"])
            if self.gravity is None:
                assert self.fuser.rate_hz is not None   # known once the fuser has given rows
                self.gravity = GravityResidual(self.fuser.rate_hz)
            self.gravity.add(o["accel_world"])
            self._count_flags(o["flags"])
        i = out["imu_filtered"]
        if len(i["log_time"]):
            self.w.write("/imu_filtered", "Imu", i["log_time"], sample_index=i["sample_index"],
                         accel=i["accel"], gyro=i["gyro"], mag=i["mag"])

    def _count_flags(self, fl) -> None:
        """Add the samples with each flag bit to ``n_flags``."""
        for name, bit in (("rest", FLAG_REST), ("mag_rejected", FLAG_MAG_REJECTED), ("initialising", FLAG_INIT),
                          ("invalid", FLAG_INVALID)):
            self.n_flags[name] += int((fl & bit).astype(bool).sum())

    def gravity_angles_deg(self):
        """The gravity residual's block angles (none without rows)."""
        return self.gravity.angles_deg() if self.gravity else []


def _fuse_batches(f, fuser: _StreamFuser, out: _FusedOutput, batch_size: int, on_batch, n_total: int) -> int:
    """Feed /imu through ``fuser`` in read batches cut into cache-sized pieces, rows written as
    they come, the FIR's tail at the end; returns the samples read."""
    n_done = 0
    for d in f.iter_batches("/imu", batch_size=batch_size):
        if fuser.rate_hz is None and len(d["log_time"]) > 1:  # from the whole first read batch
            fuser.rate_hz = estimate_rate_hz(d["log_time"], d["sample_index"])
        m = d.get("mag")
        for a in range(0, len(d["log_time"]), fuser.SUB_BATCH):  # cache-sized pieces, written as they come
            b = a + fuser.SUB_BATCH
            out.put(fuser.update(d["log_time"][a:b], d["sample_index"][a:b], d["gyro"][a:b], d["accel"][a:b],
                                 None if m is None else m[a:b]))
        n_done += len(d["log_time"])
        if on_batch:
            on_batch(n_done, n_total)
    out.put(fuser.finish())
    return n_done


def _write_events(w, f, restarts, method: str) -> None:
    """/events: the input's events and a ``fuse_restart`` event per restart, in time order."""
    ev = f.events() if "/events" in f.topics else []
    for t, i, why in restarts:
        ev.append({"log_time": t, "sample_index": i, "kind": "fuse_restart",
                   "detail": {"reason": why, "method": method}})
    if ev:
        ev.sort(key=lambda e: e["log_time"])
        w.write_events("/events", [e["log_time"] for e in ev], [e["sample_index"] for e in ev],
                       [e["kind"] for e in ev], [e["detail"] for e in ev])


def _fusion_record(src, s: _Setup, meta, fuser: _StreamFuser, out: _FusedOutput, n_done: int, split) -> dict:
    """The ``fusion`` metadata record (all but ``head_frame``), its quality warnings given, and
    for a recording without a gyroscope the fields and the one warning line of headmon.fuse.tilt."""
    from headmon.fuse import tilt as T

    params = s.params
    uncal = uncalibrated_sensors(meta)
    if s.no_gyro:
        bias: dict = {"method": "none: no gyroscope", "estimated": None}
    else:
        bias = bias_summary(split) if params.gyro_bias == "auto" else {"method": "off (--gyro-bias off)"}
    qual = quality(n_done, out.n_flags, params.use_mag, out.gravity_angles_deg(), bias,
                   gyro_calibrated=None if uncal is None else "gyro" not in uncal,
                   duration_s=n_done / fuser.rate_hz if fuser.rate_hz else float("inf"),
                   mag_calibrated=None if uncal is None else "mag" not in uncal, gyro=not s.no_gyro)
    for line in qual["warnings"]:
        warnings.warn(f"{src}: {line}", HeadmonWarning, stacklevel=3)
    summary = {
        "method": s.method, "mag": params.use_mag, "offline": params.offline,
        "no_magnetometer_in_input": s.no_mag_input,
        "rate_hz": fuser.rate_hz, "samples": n_done,
        "restarts": [{"log_time": t, "sample_index": i, "reason": why} for t, i, why in fuser.restarts[1:]],
        "flag_counts": out.n_flags,
        "flags": {"bit0": "rest detected", "bit1": "magnetic disturbance detected / magnetometer rejected",
                  "bit2": "(re)initialising", "bit3": "invalid (NaN) input, estimate held"},
        "parameters": jsonable(params.to_dict()),
        "noise_file_used": s.noise_used,
        # sensors calibrate apply left uncorrected (None: no calibration record), for later stages
        "input_uncalibrated": uncal,
        # the bias subtracted before the filter: every still span (headmon.fuse.bias)
        "gyro_bias": bias,
        # the self-check (headmon.fuse.quality): figures, thresholds, the warnings given
        "quality": qual,
    }
    if s.no_gyro:   # headmon.fuse.tilt: what the file lacks, for every later stage (and one warning line)
        summary.update(T.summary_fields())
        summary["parameters"]["method"] = T.METHOD   # what ran, not FuseParams' default
        warnings.warn(f"{src}: no gyroscope: tilt (pitch, roll) from the FIR low-passed accelerometer (thesis eqs. "
                      "11-12), yaw not observed (written as 0; fusion.yaw_observed false), no angular rate; while "
                      "walking or running the step accelerations tilt it by several degrees (README: "
                      "Accelerometer-only devices)", HeadmonWarning, stacklevel=3)
    return summary


def fuse_file(src, dst, params: FuseParams = FuseParams(), noise=None, command=None, batch_size=BATCH_SIZE,
              on_batch=None, method_given: bool = False) -> FuseResult:
    """Fuse ``src`` (MCAP with /imu) into ``dst``; returns a :class:`FuseResult` (its
    ``as_dict()`` is the ``fusion`` metadata record written).

    ``noise``: a ``calibrate noise`` result (dict) or None. ``on_batch(n_done, n_total)``
    is called after each batch (progress bars).

    A recording without a gyroscope (:func:`headmon.fuse.tilt.no_gyroscope`: ``device.has_gyro``
    false or an all-NaN gyro) is fused by :class:`headmon.fuse.tilt.TiltFuser` (``method``
    ``accel-tilt``: tilt from the low-passed accelerometer, no yaw) whatever ``params.method``
    says, unless ``method_given`` (the user asked for a method by name: every one of them needs
    the gyroscope, so that is refused with a ConfigError).
    """
    from headmon.fuse import tilt as T
    from headmon.fuse.headframe import head_frame_of
    from headmon.mcapio import StageFile, StageWriter

    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ConfigError(f"--batch-size must be a whole number of samples >= 1 (got {batch_size!r})")
    f = StageFile(src)
    topics = f.topics
    n_total = _imu_samples(src, topics)
    meta = f.metadata
    rate = _known_rate(src, params, meta)
    no_gyro = T.no_gyroscope(f, meta)
    params, noise_used = _apply_noise(params, noise, no_gyro)
    _warn_refuse(src, dst, topics, meta)
    no_mag_input = params.use_mag and no_magnetometer(f, meta)
    if no_mag_input:   # a recording without a magnetometer (a CSV with accel and gyro only): 6-axis
        params = dataclasses.replace(params, use_mag=False)
    if no_gyro:
        _refuse_without_gyro(src, params, method_given)
    _warn_partial_calibration(src, meta, params, gyro=not no_gyro)
    setup = _Setup(params, no_gyro, no_mag_input, noise_used)
    split, schedule = TurnSplit([], [], 0, 0), None
    if params.gyro_bias == "auto" and not no_gyro:  # a first pass over /imu: the still spans and their bias
        spans, rate = file_still_spans(f, rate, params, batch_size)
        split = split_turns(spans)   # once: the schedule and the summary both take it
        schedule = bias_schedule(split)
    fuser: _StreamFuser = T.TiltFuser(params, rate) if no_gyro else Fuser(params, rate, bias_schedule=schedule)
    with StageWriter(dst, command=command, inputs=[src]) as w:
        # /imu is not copied (format version 2): readers take it from the input, beside this file
        w.link_topic("/imu", src, n_total, topics["/imu"][0])
        out = _FusedOutput(w, fuser)
        n_done = _fuse_batches(f, fuser, out, batch_size, on_batch, n_total)
        _write_events(w, f, fuser.restarts[1:], setup.method)
        for name, val in meta.items():
            if name not in ("provenance", "fusion"):
                w.add_metadata(name, val)
        summary = _fusion_record(src, setup, meta, fuser, out, n_done, split)
        # fuse --head-frame: the rotation for the later stages
        assert fuser.rate_hz is not None   # set by the first batch (the file has samples)
        summary["head_frame"] = head_frame_of(f, params.head_frame, fuser.rate_hz, batch_size)
        w.add_metadata("fusion", summary)
    return FuseResult.from_record(summary)
