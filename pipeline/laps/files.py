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

A skating session is minutes long, so the stage reads the whole input into memory (a
day-long recording of 8.64 M samples needs about 1.5 GB here; the heavy parts are
vectorised, and the Kalman filter steps at 5 Hz).
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from headmon.errors import InputError
from headmon.laps.core import COMPARE_UNITS, HALF_LAP_UNITS, LapsParams, analyse, compare_traces
from headmon.laps.track import Track


def _jsonable(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        return _jsonable(o.item())
    return o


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
    if isinstance(par.get("kalman_noise"), dict):
        kn = {f.name for f in dataclasses.fields(KalmanNoise)}
        kw["kalman_noise"] = KalmanNoise(**{k: v for k, v in par["kalman_noise"].items() if k in kn})
    try:
        return FuseParams(**kw)
    except (TypeError, ValueError):
        return None


def read_input(src) -> dict:
    """Arrays of a fused (or ingest/calibrate) MCAP: t_ns, sample_index, accel, gyro, mag and,
    when present, orientation and gyro_bias aligned to the /imu samples; plus metadata."""
    from headmon.mcapio import StageFile

    f = StageFile(src)
    topics = f.topics
    if "/imu" not in topics:
        have = ", ".join(sorted(topics)) or "no topics"
        raise InputError(f"{src}: no /imu channel ({have}); laps needs the output of `headmon fuse` "
                         "(or of `headmon ingest` / `calibrate apply`)")
    imu = f.read("/imu")
    n = len(imu["log_time"])
    if n == 0:
        raise InputError(f"{src}: /imu has no samples")
    out = {"t_ns": imu["log_time"], "sample_index": imu["sample_index"], "accel": imu["accel"],
           "gyro": imu["gyro"], "mag": imu.get("mag"), "orientation": None, "gyro_bias": None,
           "metadata": f.metadata, "topics": topics}
    if out["mag"] is not None and not np.isfinite(out["mag"]).any():
        out["mag"] = None
    if "/orientation" in topics and topics["/orientation"][1]:
        o = f.read("/orientation")
        # align on log time (fuse writes one orientation per /imu sample)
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


def _write_parquet(path, cols: dict, units: dict, extra_meta: dict, types=None):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from headmon.mcapio import atomic_path

    arrays = {}
    for k, v in cols.items():
        t = (types or {}).get(k)
        if t is not None:
            arrays[k] = pa.array(list(v) if not isinstance(v, np.ndarray) else v, type=t)
        else:
            arrays[k] = pa.array(v if isinstance(v, np.ndarray) else list(v))
    table = pa.table(arrays)
    meta = {b"units": json.dumps({k: units[k] for k in cols}).encode(),
            b"headmon": json.dumps(_jsonable(extra_meta), sort_keys=True).encode()}
    if isinstance(extra_meta.get("track"), dict):
        meta[b"track"] = json.dumps(_jsonable(extra_meta["track"]), sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_path(path, suffix=".parquet.tmp") as tmp:
        pq.write_table(table, tmp, compression="zstd")


def _table_types():
    import pyarrow as pa
    types = {k: pa.float64() for k in HALF_LAP_UNITS}
    types.update({"half_lap": pa.int32(), "lap": pa.int32(), "bout": pa.int32(), "t_start_ns": pa.int64(),
                  "t_end_ns": pa.int64(), "start_source": pa.string(), "end_source": pa.string()})
    return types


def laps_file(src, dst, speed_out=None, compare_out=None, compare=None, track: Track = Track(),
              params: LapsParams = LapsParams(), command=None) -> dict:
    """Run :func:`headmon.laps.core.analyse` on ``src`` and write the outputs; returns a
    summary dict (``n_half_laps``, ``messages``, ``passes``, per-half-lap speeds ...)."""
    from headmon.mcapio import StageWriter

    d = read_input(src)
    fp = params.fuse_params if params.fuse_params is not None else fuse_params_from_metadata(d["metadata"])
    if fp is not None:
        params = dataclasses.replace(params, fuse_params=fp)
    r = analyse(d["t_ns"], d["gyro"], d["accel"], d["mag"], orientation=d["orientation"],
                gyro_bias=d["gyro_bias"], sample_index=d["sample_index"], track=track, params=params)
    summary = {
        "input": str(src), "n_samples": int(len(r.t_ns)), "rate_hz": r.rate_hz, "n_half_laps": r.n_half_laps,
        "track": r.track.to_dict(), "passes": r.passes, "messages": r.messages,
        "direction": "counter-clockwise" if r.boundaries.direction >= 0 else "clockwise",
        "half_lap_period_s": r.boundaries.period_s, "rejected_candidates": int(r.boundaries.rejected),
        "speeds_mps": [round(float(v), 4) for v in r.table["speed_mps"]],
        "params": {"centripetal": params.centripetal, "passes": params.passes,
                   "detect": dataclasses.asdict(params.detect), "speed": dataclasses.asdict(params.speed)},
    }
    _write_parquet(dst, r.table, HALF_LAP_UNITS, summary, _table_types())
    if speed_out is not None:
        with StageWriter(speed_out, command=command, inputs=[src]) as w:
            t = r.t_ns
            idx = d["sample_index"]
            tp = np.nan_to_num(r.track_position, nan=0.0)
            w.write("/speed", "Speed", t, sample_index=idx, speed=r.speed,
                    speed_variance=np.nan_to_num(r.speed_variance, nan=0.0), track_position=tp,
                    forward_accel=r.forward_accel, half_lap=r.half_lap.astype(np.int32))
            w.write("/orientation", "Orientation", t, sample_index=idx, orientation=r.orientation, rpy=r.rpy,
                    gyro_bias=np.nan_to_num(r.gyro_bias), flags=np.asarray(r.flags, np.uint8))
            w.write("/accel_world", "AccelWorld", t, sample_index=idx, accel=r.accel_world)
            for name, val in d["metadata"].items():
                if name in ("provenance", "laps", "track"):
                    continue
                w.add_metadata(name, val)
            w.add_metadata("laps", _jsonable(summary))
            w.add_metadata("track", _jsonable(r.track.to_dict()))
        summary["speed_out"] = str(speed_out)
    if compare_out is not None and r.n_half_laps:
        cols = compare_traces(r, d["gyro"], which=compare)
        sel = sorted(set(int(x) for x in cols["half_lap"]), key=list(cols["half_lap"]).index)
        _write_parquet(compare_out, cols, COMPARE_UNITS, {"half_laps": sel, "input": str(src)})
        summary["compare_out"] = str(compare_out)
        summary["compared"] = sel
    return summary
