"""File wrapper of ``headmon laps``: fused.mcap -> laps.parquet (+ speed.mcap, compare.parquet).

Input: the output of ``headmon fuse`` (``/imu`` and ``/orientation``, whose orientation is
the first pass; the ``fusion`` metadata's parameters are reused for the skating-aware
pass), or an MCAP with ``/imu`` only (``ingest`` or ``calibrate apply`` output), in which
case the first pass is computed here with the fuse library.

Outputs (each atomic, through :func:`headmon.mcapio.atomic_path`):

- ``laps.parquet``: one row per half lap (:data:`headmon.laps.core.HALF_LAP_UNITS`, units
  in the schema metadata under ``units``, the track and the run summary under ``headmon``),
  pyarrow + zstd; a session without skating gives a valid table with no rows.
- ``speed.mcap``: ``/speed`` (``Speed``: Kalman speed and its variance, track position,
  forward acceleration, half-lap number per sample), the corrected ``/orientation`` and
  ``/accel_world``, and ``laps`` metadata (track, passes, summary).
- ``compare.parquet`` (optional): two half laps' head-motion traces aligned on distance
  (:func:`headmon.laps.core.compare_traces`).

A recording up to ``window_s + 2 overlap_s`` (80 minutes by default) is analysed in one
piece; longer ones in windows of an hour with 10 minutes of context each side
(:mod:`headmon.laps.windowed`), so memory stays bounded for day-long files (8 h: peak RSS
380 MiB).
"""
from __future__ import annotations

import dataclasses
from contextlib import nullcontext
from dataclasses import dataclass, field

from pathlib import Path

import numpy as np

from headmon.results import RecordResult
from headmon.errors import HeadmonError, InputError
from headmon.laps.core import COMPARE_UNITS, HALF_LAP_UNITS, LapsParams, analyse, compare_traces
from headmon.laps.track import Track
from headmon.jsonvalues import jsonable


def fuse_params_from_metadata(meta: dict):
    """The ``headmon fuse`` parameters recorded in a fused file (None when absent/unreadable)."""
    try:
        from headmon.fuse.core import FuseParams
        from headmon.fuse.methods import KalmanNoise
    except ImportError:  # pragma: no cover
        return None
    par = (meta.get("fusion") or {}).get("parameters") if isinstance(meta.get("fusion"), dict) else None
    if not isinstance(par, dict):
        return None
    names = {f.name for f in dataclasses.fields(FuseParams)}
    kw = {k: v for k, v in par.items() if k in names and k != "kalman_noise"}
    try:
        if isinstance(par.get("kalman_noise"), dict):
            kn = {f.name for f in dataclasses.fields(KalmanNoise)}
            kw["kalman_noise"] = KalmanNoise(**{k: v for k, v in par["kalman_noise"].items() if k in kn})
        return FuseParams(**kw)
    except (TypeError, ValueError, HeadmonError):  # an older or hand-edited record: the defaults
        return None


def read_input(src, start_ns=None, end_ns=None, f=None, no_mag=None) -> dict:
    """Arrays of a fused (or ingest/calibrate) MCAP: t_ns, sample_index, accel, gyro, mag and,
    when present, orientation and gyro_bias aligned to the /imu samples; plus metadata.
    ``start_ns``/``end_ns`` limit the time range (inclusive). ``mag`` is None when the file has
    no magnetometer by ``fuse``'s rule (:func:`headmon.fuse.files.no_magnetometer`; ``no_mag``:
    its answer, when the caller has it already), whatever the range holds."""
    from headmon.fuse.files import no_magnetometer
    from headmon.mcapio import StageFile

    f = f or StageFile(src)
    topics = f.topics
    if "/imu" not in topics:
        have = ", ".join(sorted(topics)) or "no topics"
        raise InputError(f"{src}: no /imu channel ({have}); laps needs the output of `headmon fuse` "
                         "(or of `headmon ingest` / `calibrate apply`)")
    imu = f.read("/imu", start_ns=start_ns, end_ns=end_ns)
    n = len(imu["log_time"])
    if n == 0 and start_ns is None:
        raise InputError(f"{src}: /imu has no samples")
    out = {"t_ns": imu["log_time"], "sample_index": imu["sample_index"], "accel": imu["accel"],
           "gyro": imu["gyro"], "mag": imu.get("mag"), "orientation": None, "gyro_bias": None,
           "metadata": f.metadata, "topics": topics}
    if out["mag"] is not None and (no_magnetometer(f, out["metadata"]) if no_mag is None else no_mag):
        out["mag"] = None
    if "/orientation" in topics and topics["/orientation"][1] and n:
        o = f.read("/orientation", start_ns=start_ns, end_ns=end_ns)
        # align on log time (fuse writes one orientation per /imu sample)
        if len(o["log_time"]) == 0:
            return out
        pos = np.searchsorted(o["log_time"], imu["log_time"])
        pos = np.clip(pos, 0, len(o["log_time"]) - 1)
        exact = o["log_time"][pos] == imu["log_time"]
        if exact.all():
            out["orientation"] = o["orientation"][pos]
            out["gyro_bias"] = o["gyro_bias"][pos]
        elif exact.mean() > 0.99:
            keep = exact
            for k in ("t_ns", "sample_index", "accel", "gyro"):
                out[k] = out[k][keep]
            if out["mag"] is not None:
                out["mag"] = out["mag"][keep]
            out["orientation"] = o["orientation"][pos[keep]]
            out["gyro_bias"] = o["gyro_bias"][pos[keep]]
        # else: orientation of another stream; recompute
    return out


def first_pass_input(d: dict):
    """``(orientation, gyro_bias)`` for :func:`~headmon.laps.core.analyse` from
    :func:`read_input`'s arrays: the fused file's, or (None, None) when it was fused by a
    headmon that did not measure the gyro bias on still spans (VQF alone follows no bias
    above 2 deg/s), so that the first pass is computed again here, with it."""
    fusion = d["metadata"].get("fusion")
    if d["orientation"] is not None and isinstance(fusion, dict) and "gyro_bias" not in fusion:
        return None, None
    return d["orientation"], d["gyro_bias"]


def _write_parquet(path, cols: dict, units: dict, extra_meta: dict, types=None):
    from headmon.mcapio import write_table
    meta = {"headmon": extra_meta}
    if isinstance(extra_meta.get("track"), dict):
        meta["track"] = extra_meta["track"]
    write_table(path, cols, {k: units[k] for k in cols}, meta, types)


def _table_types():
    import pyarrow as pa
    types = {k: pa.float64() for k in HALF_LAP_UNITS}
    types.update({"half_lap": pa.int32(), "lap": pa.int32(), "bout": pa.int32(), "t_start_ns": pa.int64(),
                  "t_end_ns": pa.int64(), "start_source": pa.string(), "end_source": pa.string()})
    return types


@dataclass(frozen=True)
class LapsSummary(RecordResult):
    """What :func:`laps_file` did, typed: the figures of the run summary stored in the laps
    table's ``headmon`` metadata and the speed MCAP's ``laps`` record (:meth:`as_dict`, every key,
    is that summary with the outputs' final names, as laps_file returned it before)."""

    input: str
    n_samples: int
    rate_hz: float
    n_half_laps: int
    track: dict                  # headmon.laps.track.Track.to_dict(): length_m, ...
    passes: list                 # the orientation passes run
    messages: list               # one line each: why a figure may not be right
    direction: str               # "counter-clockwise" or "clockwise"
    speeds_mps: list             # per half lap
    params: dict
    windows: dict | None = None  # window_s, overlap_s when processed in windows
    speed_out: str | None = None     # the speed MCAP written, or None
    compare_out: str | None = None   # the comparison table written, or None
    compared: list | None = None     # the half laps compared
    record: dict = field(repr=False, compare=False, default_factory=dict)


def laps_file(src, dst, speed_out=None, compare_out=None, compare=None, track: Track = Track(),
              params: LapsParams = LapsParams(), command=None, window_s=3600.0, overlap_s=600.0,
              without_gyro: str = "refuse") -> LapsSummary:
    """Run :func:`headmon.laps.core.analyse` on ``src`` and write the outputs; returns a
    :class:`LapsSummary` (``n_half_laps``, ``messages``, ``passes``, per-half-lap speeds ...).

    All or nothing: every output is written to a temporary file beside it (created first,
    so an unwritable folder fails before the analysis) and all are renamed into place only
    when every one was written; on any error none of them is created or replaced.

    Recordings longer than ``window_s + 2 overlap_s`` are processed in windows of
    ``window_s`` with ``overlap_s`` of context each side (:func:`_laps_windowed`), so memory
    does not grow with the recording.

    A recording without a gyroscope (:func:`headmon.fuse.tilt.no_gyroscope`) is refused with an
    InputError (``without_gyro="refuse"``), or (``"empty"``, ``laps --empty-without-gyro``: batch
    runs such as ``headmon study``) warned about and analysed as it is: without a yaw rate no
    curve is found, so the laps table is empty."""
    import warnings

    from headmon.errors import HeadmonWarning
    from headmon.fuse.tilt import no_gyroscope
    from headmon.mcapio import StageFile, atomic_outputs

    f = StageFile(src) if Path(src).is_file() else None
    if f is not None and "/imu" in f.topics and no_gyroscope(f):   # one look at the first samples
        if without_gyro == "empty":
            warnings.warn(f"{src}: no gyroscope (an accelerometer-only recording): laps needs the head's yaw rate to "
                          "find the curves, so the laps table is empty", HeadmonWarning, stacklevel=2)
        else:   # before any output exists
            raise InputError(f"{src}: no gyroscope (an accelerometer-only recording): laps finds the curves by the "
                             "head's yaw rate and integrates speed along a heading, neither of which an accelerometer "
                             "alone measures; record the skating with a device that has a gyroscope (--empty-without-gyro: an "
                             "empty laps table and a warning instead, for batch runs)")
    with atomic_outputs(dst, speed_out, compare_out) as (t_dst, t_speed, t_compare):
        summary = _laps_file(src, t_dst, t_speed, t_compare, compare, track, params, command, window_s, overlap_s)
    for key, target in (("speed_out", speed_out), ("compare_out", compare_out)):
        if key in summary:   # it names the temporary file it was written to
            summary[key] = str(target)
    return LapsSummary.from_record(summary)


def _summary(src, params, *, n_samples, rate_hz, n_half_laps, track, passes, messages, direction, speeds, **extra):
    """The run summary stored in the laps table and the speed MCAP (one builder for both paths)."""
    return {
        "input": str(src), "n_samples": int(n_samples), "rate_hz": rate_hz, "n_half_laps": int(n_half_laps),
        "track": track.to_dict(), "passes": passes, "messages": messages,
        "direction": "counter-clockwise" if direction >= 0 else "clockwise", **extra,
        "speeds_mps": [round(float(v), 4) for v in speeds],
        "params": {"centripetal": params.centripetal, "passes": params.passes,
                   "detect": dataclasses.asdict(params.detect), "speed": dataclasses.asdict(params.speed)},
    }


def _write_samples(w, s, idx):
    """One stretch of per-sample outputs (a :class:`headmon.laps.windowed.WindowSamples` or a
    :class:`headmon.laps.core.LapsResult`) with their sample indices into the speed MCAP."""
    t = s.t_ns
    w.write("/speed", "Speed", t, sample_index=idx, speed=s.speed,
            speed_variance=np.nan_to_num(s.speed_variance, nan=0.0),
            track_position=np.nan_to_num(s.track_position, nan=0.0), forward_accel=s.forward_accel,
            half_lap=np.asarray(s.half_lap, np.int32))
    w.write("/orientation", "Orientation", t, sample_index=idx, orientation=s.orientation, rpy=s.rpy,
            gyro_bias=np.nan_to_num(s.gyro_bias), flags=np.asarray(s.flags, np.uint8))
    w.write("/accel_world", "AccelWorld", t, sample_index=idx, accel=s.accel_world)


def _speed_writer(speed_out, command, src):
    from headmon.mcapio import StageWriter
    return StageWriter(speed_out, command=command, inputs=[src]) if speed_out is not None else nullcontext()


def _finish_speed(w, metadata, summary, track):
    """The speed MCAP's metadata: the input's (not its provenance or an older laps run), the
    summary and the track."""
    for name, val in metadata.items():
        if name not in ("provenance", "laps", "track"):
            w.add_metadata(name, val)
    w.add_metadata("laps", jsonable(summary))
    w.add_metadata("track", jsonable(track.to_dict()))


def _with_fuse_params(params, metadata):
    fp = params.fuse_params if params.fuse_params is not None else fuse_params_from_metadata(metadata)
    return dataclasses.replace(params, fuse_params=fp) if fp is not None else params


def _laps_file(src, dst, speed_out, compare_out, compare, track, params, command, window_s, overlap_s):
    from headmon.mcapio import StageFile

    f = StageFile(src)
    tr = f.time_range
    if tr is not None and (tr[1] - tr[0]) / 1e9 > window_s + 2 * overlap_s and "/imu" in f.topics:
        return _laps_windowed(src, f, dst, speed_out, compare_out, compare, track, params, command,
                              window_s, overlap_s)
    d = read_input(src, f=f)
    params = _with_fuse_params(params, d["metadata"])
    q, bias = first_pass_input(d)
    r = analyse(d["t_ns"], d["gyro"], d["accel"], d["mag"], orientation=q, gyro_bias=bias,
                sample_index=d["sample_index"], track=track, params=params)
    summary = _summary(src, params, n_samples=len(r.t_ns), rate_hz=r.rate_hz, n_half_laps=r.n_half_laps,
                       track=r.track, passes=r.passes, messages=r.messages, direction=r.boundaries.direction,
                       half_lap_period_s=r.boundaries.period_s, rejected_candidates=int(r.boundaries.rejected),
                       speeds=r.table["speed_mps"])
    # the half laps to compare are checked before anything is written
    cmp_cols = compare_traces(r, d["gyro"], which=compare) if compare_out is not None and r.n_half_laps else None
    _write_parquet(dst, r.table, HALF_LAP_UNITS, summary, _table_types())
    if speed_out is not None:
        with _speed_writer(speed_out, command, src) as w:
            _write_samples(w, r, d["sample_index"])
            _finish_speed(w, d["metadata"], summary, r.track)
        summary["speed_out"] = str(speed_out)
    if cmp_cols is not None:
        cols = cmp_cols
        sel = sorted(set(int(x) for x in cols["half_lap"]), key=list(cols["half_lap"]).index)
        _write_parquet(compare_out, cols, COMPARE_UNITS, {"half_laps": sel, "input": str(src)})
        summary["compare_out"] = str(compare_out)
        summary["compared"] = sel
    return summary


def _laps_windowed(src, f, dst, speed_out, compare_out, compare, track, params, command, window_s, overlap_s):
    """Windowed :func:`laps_file` (:class:`headmon.laps.windowed.WindowedLaps`): reads one
    window at a time and writes its samples before reading the next."""
    from headmon.laps.windowed import WindowedLaps

    from headmon.fuse.files import no_magnetometer

    t_first, t_last = f.time_range
    no_mag = no_magnetometer(f)   # decided once for the file, not per window
    d0 = read_input(src, f=f, start_ns=t_first, end_ns=t_first, no_mag=no_mag)
    params = _with_fuse_params(params, d0["metadata"])
    stitch = WindowedLaps(track, params, window_s, overlap_s)
    with _speed_writer(speed_out, command, src) as w:
        for c0, c1, lo, hi in stitch.windows(t_first, t_last):
            part = stitch.add(read_input(src, f=f, start_ns=lo, end_ns=hi, no_mag=no_mag), c0, c1)
            if w is not None and part is not None:
                _write_samples(w, part, part.sample_index)
        rows = stitch.table()
        messages = stitch.messages
        if not rows["half_lap"]:
            messages.insert(0, f"no skating found in {(t_last - t_first) / 1e9:.1f} s; the laps table is empty")
        summary = _summary(src, params, n_samples=stitch.n_samples, rate_hz=stitch.rate_hz,
                           n_half_laps=len(rows["half_lap"]), track=stitch.track_out, passes=stitch.passes,
                           messages=messages, direction=stitch.direction,
                           windows={"window_s": window_s, "overlap_s": overlap_s}, speeds=rows["speed_mps"])
        _write_parquet(dst, rows, HALF_LAP_UNITS, summary, _table_types())
        if w is not None:
            _finish_speed(w, d0["metadata"], summary, stitch.track_out)
    if speed_out is not None:
        summary["speed_out"] = str(speed_out)
    if compare_out is not None and rows["half_lap"]:
        _compare_windowed(src, f, compare_out, compare, rows, track, params, overlap_s, summary, no_mag)
    return summary


def _compare_windowed(src, f, compare_out, compare, rows, track, params, overlap_s, summary, no_mag):
    """The comparison of a windowed run: each chosen half lap analysed again with context."""
    from headmon.laps.core import pick_compare

    sel = pick_compare(rows, compare)
    parts = []
    O = int(overlap_s * 1e9)
    for h in sel:
        j = h - 1
        d = read_input(src, f=f, start_ns=rows["t_start_ns"][j] - O, end_ns=rows["t_end_ns"][j] + O, no_mag=no_mag)
        q, bias = first_pass_input(d)
        r = analyse(d["t_ns"], d["gyro"], d["accel"], d["mag"], orientation=q, gyro_bias=bias,
                    sample_index=d["sample_index"], track=track, params=params)
        ts = np.array(r.table["t_start_ns"], dtype=np.int64)
        if len(ts) == 0:
            continue
        loc = int(r.table["half_lap"][int(np.argmin(np.abs(ts - rows["t_start_ns"][j])))])
        c = compare_traces(r, d["gyro"], which=(loc, loc))
        m = len(c["half_lap"]) // 2
        c = {k: v[:m] for k, v in c.items()}
        c["half_lap"] = np.full(m, h)
        parts.append(c)
    if parts:
        cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        _write_parquet(compare_out, cols, COMPARE_UNITS, {"half_laps": list(sel), "input": str(src)})
        summary["compare_out"] = str(compare_out)
        summary["compared"] = list(sel)
