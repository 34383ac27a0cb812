"""The study dataset: per-recording partitions of five long-format tables, and failures.csv.

``OUT/tables/<table>/subject=S/session=X/part-0.parquet`` for ``activities`` (one row per
window), ``laps`` (one row per half lap), ``stats`` (one row per scope and signal), ``daily``
(one row per calendar day and activity, see :data:`DAILY_COLUMNS`) and ``recordings`` (one row
per recording). Every row carries subject, session, condition, phase and
recording (``subject/session``). Class-dependent columns (``loglik_<class>``) are reduced to
the winning class's value, so a query never unions columns by name.

A recording the sheet splits (``split_at``, issue 29) has two phases, ``before`` and ``after``:
its partition of every table holds the rows of both, each with its ``phase`` and that phase's
condition; ``phase`` is empty for a recording that is not split. Its stats step runs once per
phase on the one fused file and activities table (``stats --end/--start split_at``: the files
``stats.before.parquet``, ``stats.after.parquet`` and the daily tables beside them); a window
(activities) or half lap (laps) belongs to the phase that holds its midpoint; a calendar day
split_at falls in has a row in each phase, with that phase's hours; the recordings table has a
row per phase (``phase_start_ns``, ``phase_end_ns``, ``phase_duration_s``: the phase's span;
worn and non-wear hours, warnings of its own stats step: the phase's).
"""
from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from headmon.ingest.accounting import gap_summary
from headmon.mcapio import atomic_path
from headmon.mcapio.tables import read_table
from headmon.rate import rate_from_metadata
from headmon.study.choices import OPTION_STEPS  # noqa: F401 (the steps that take extra options)
from headmon.study.sheet import PHASES, Recording

TABLES = ("activities", "laps", "stats", "daily", "recordings")
ID_COLUMNS = ("subject", "session", "condition", "phase", "recording")
# A gap longer than this (s, total of missing samples) puts a recording on the report's list.
LARGE_GAP_S = 1.0


# The chain of one recording, in order: each step and the file it writes in
# OUT/recordings/<subject>/<session>/; the last step, tables, writes the dataset's partitions
# (its declared output: the recordings partition). The Snakefile's rules are these steps.
STEP_FILES = {"ingest": "raw.mcap", "calibrate": "imu.mcap", "fuse": "fused.mcap", "classify": "activities.parquet",
              "laps": "laps.parquet", "stats": "stats.parquet", "report": "report.html"}
SPEED_FILE = "speed.mcap"   # the laps step's second output
DAILY_FILE = "daily.parquet"   # the stats step's second output (stats --daily), for a recording with activities
STEPS = (*STEP_FILES, "tables")
# the Snakefile's rules: the steps, plus stats_daily, the stats step of a recording with activities
# (it writes the daily table as well; its log, files and failures are the stats step's), and
# stats_phase / stats_phase_daily, the stats step of each phase of a split recording (steps
# stats.before and stats.after: their own files and logs, see phase_file)
RULES = (*STEPS, "stats_daily", "stats_phase", "stats_phase_daily")


def recording_dir(out, rec: Recording) -> Path:
    return Path(out) / "recordings" / rec.subject / rec.session


def tables_root(out) -> Path:
    """The dataset's folder: OUT/tables."""
    return Path(out) / "tables"


def partition(out, table: str, rec: Recording, tables_dir=None) -> Path:
    """A recording's partition of ``table``, under OUT/tables/ (or ``tables_dir``)."""
    root = Path(tables_dir) if tables_dir is not None else tables_root(out)
    return root / table / f"subject={rec.subject}" / f"session={rec.session}" / "part-0.parquet"


def phase_file(name: str, phase: str) -> str:
    """A stage file's name for one phase of a split recording: stats.parquet -> stats.before.parquet."""
    stem, dot, ext = name.partition(".")
    return f"{stem}.{phase}{dot}{ext}" if phase else name


def phase_step(phase: str) -> str:
    """The stats step of one phase (its log: log/stats.PHASE.log)."""
    return f"stats.{phase}"


def step_output(out, rec: Recording, step: str) -> Path:
    """The file ``step`` writes for ``rec`` (``stats.before``/``stats.after``: a phase's stats)."""
    if step == "tables":
        return partition(out, "recordings", rec)
    if step.startswith("stats."):
        return recording_dir(out, rec) / phase_file(STEP_FILES["stats"], step[len("stats."):])
    return recording_dir(out, rec) / STEP_FILES[step]


def step_log(out, rec: Recording, step: str) -> Path:
    """Where ``step``'s output and errors go (its last error line is the failure's)."""
    return recording_dir(out, rec) / "log" / f"{step}.log"


def step_outputs(out, rec: Recording) -> dict[str, Path]:
    """The file each step of ``rec``'s chain writes (only the steps the recording has)."""
    skip = {"calibrate": not rec.calibration, "classify": "activities" not in rec.analyses,
            "laps": "laps" not in rec.analyses}
    got = {}
    for step in STEPS:
        if skip.get(step):
            continue
        if step == "stats" and rec.phases:   # a split recording: a stats step per phase
            for phase, _ in rec.phases:
                got[phase_step(phase)] = step_output(out, rec, phase_step(phase))
        else:
            got[step] = step_output(out, rec, step)
    return got


def daily_files(out, rec: Recording) -> list[Path]:
    """The daily table(s) of ``rec``'s stats step (one per phase of a split recording); [] for a
    recording without activities."""
    if "activities" not in rec.analyses:
        return []
    return [recording_dir(out, rec) / phase_file(DAILY_FILE, p) for p in ([p for p, _ in rec.phases] or [""])]


def _write_bytes_if_changed(data: bytes, path: Path):
    """Write through the project's atomic output (headmon.mcapio.atomic_path); leave the file
    (and its time) alone when the bytes would be the same, so a rerun that changes nothing
    rewrites nothing."""
    if path.is_file() and path.read_bytes() == data:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _write_if_changed(table: pa.Table, path: Path):
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    _write_bytes_if_changed(buf.getvalue(), path)


def _with_ids(table: pa.Table, rec: Recording, phase: str = "", condition: str | None = None) -> pa.Table:
    n = table.num_rows
    ids = {"subject": rec.subject, "session": rec.session, "condition": rec.condition if condition is None else condition,
           "phase": phase, "recording": rec.id}
    for i, (k, v) in enumerate(ids.items()):
        if k in table.column_names:
            table = table.drop_columns([k])
        table = table.add_column(i, k, pa.array([v] * n, pa.string()))
    return table


# The columns each table keeps from its stage file, in order; a stage file lacking one
# (an older version) gets nulls, so every partition of a table has the same schema.
# (window features whose names do not depend on the model, for per-window comparisons:
# cadence 1/min, acc_rms_* m/s^2 world frame, gyro_rms_h rad/s, turn_rate_dps deg/s, jerk_rms m/s^3)
ACTIVITY_COLUMNS = {"window": pa.int64(), "t_start_ns": pa.int64(), "t_end_ns": pa.int64(),
                    "duration_s": pa.float64(), "label": pa.string(), "loglik": pa.float64(),
                    "posterior": pa.float64(), "cadence_spm": pa.float64(), "acc_rms_u": pa.float64(),
                    "acc_rms_h": pa.float64(), "gyro_rms_h": pa.float64(), "turn_rate_dps": pa.float64(),
                    "jerk_rms": pa.float64(),
                    # false: the window is unlike anything the model was trained on (classify, issue 25)
                    "in_model": pa.bool_()}
LAP_COLUMNS = {"half_lap": pa.int64(), "lap": pa.int64(), "bout": pa.int64(), "t_start_ns": pa.int64(),
               "t_end_ns": pa.int64(), "duration_s": pa.float64(), "distance_m": pa.float64(),
               "speed_mps": pa.float64(), "start_source": pa.string()}
STATS_KEY_COLUMNS = {"scope": pa.string(), "signal": pa.string(), "unit": pa.string()}
# the stats stage's contract columns (docs/design.md, "Topics and tables"), present even in a partition without statistics
# frame: the axes of the figures (sensor, head (mount), head (auto)); null from a stats table older than it
STATS_COLUMNS = {**STATS_KEY_COLUMNS, "frame": pa.string(), **{c: pa.float64() for c in (
    "n_samples", "duration_s", "mean", "sd", "rms", "p05", "p50", "p95", "skewness", "kurtosis",
    "psd_low_slope", "psd_high_slope", "psd_transition_hz")},
    # why a row's figures are NaN (too little data; not measured: an accelerometer-only device's angvel rows)
    "note": pa.string()}


def _conform(table: pa.Table | None, columns: dict) -> pa.Table:
    arrays = []
    for name, typ in columns.items():
        if table is not None and name in table.column_names:
            arrays.append(table[name].cast(typ))
        else:
            arrays.append(pa.nulls(0 if table is None else table.num_rows, typ))
    return pa.table(dict(zip(columns, arrays)))


def activities_table(path: Path | None) -> pa.Table:
    """Windows in long form: label, its log-likelihood and posterior (not one column per class)."""
    if path is None or not path.is_file():
        return _conform(None, ACTIVITY_COLUMNS)
    t = read_table(path)
    labels = t["label"].to_pylist() if "label" in t.column_names else [None] * t.num_rows
    labs = np.asarray(labels, dtype=object)
    masks = {cls: labs == cls for cls in set(labels) - {None}}   # once, for both kinds
    picked = {}
    for kind in ("loglik", "posterior"):
        vals = np.full(t.num_rows, np.nan)
        for cls, mask in masks.items():
            col = f"{kind}_{cls}"
            if col in t.column_names:
                vals[mask] = t[col].to_numpy(zero_copy_only=False)[mask]
        picked[kind] = pa.array(vals, pa.float64(), mask=np.isnan(vals))
    dur = (t["t_end_ns"].to_numpy().astype(np.int64) - t["t_start_ns"].to_numpy().astype(np.int64)) / 1e9
    t = t.append_column("duration_s", pa.array(dur)).append_column("loglik", picked["loglik"]) \
         .append_column("posterior", picked["posterior"])
    return _conform(t, ACTIVITY_COLUMNS)


def laps_table(path: Path | None) -> pa.Table:
    return _conform(read_table(path) if path is not None and path.is_file() else None, LAP_COLUMNS)


def stats_table(path: Path | None) -> pa.Table:
    """The stats stage's table is long already (one row per scope and signal); its numeric
    columns are kept as float64 whatever they are called."""
    if path is None or not path.is_file():
        return _conform(None, STATS_COLUMNS)
    t = read_table(path)
    cols = dict(STATS_COLUMNS)
    for f in t.schema:
        if f.name not in cols and (pa.types.is_floating(f.type) or pa.types.is_integer(f.type)):
            cols[f.name] = pa.float64()
    return _conform(t, cols)


# The daily table, long: one row per (recording, calendar day, activity). The day's own columns
# (the same on each of its rows) first, then ``activity``, ``time_h`` (worn hours in that
# activity's windows) and ``angvel_sd_dps`` (the head's angular-rate SD over them, the three axes
# together). ``activity = 'all'`` is the day's whole worn time (time_h = wear_h): sum time_h over
# the other rows, or take the day's columns from the 'all' row only (one per day).
# (headmon.stats.daily's wide table has time_h_<label> / angvel_sd_dps_<label> per model label.)
DAILY_DAY_COLUMNS = {"date": pa.string(), "timezone": pa.string(), "day_start_ns": pa.int64(),
                     "recorded_h": pa.float64(), "wear_h": pa.float64(), "non_wear_h": pa.float64(),
                     "partial_day": pa.bool_(), "valid_day": pa.bool_(), "turns_n": pa.int64(),
                     "turns_per_worn_h": pa.float64(), "turn_peak_p50_dps": pa.float64(),
                     "turn_peak_p95_dps": pa.float64(), "turn_amp_p50_deg": pa.float64(),
                     "turn_amp_p95_deg": pa.float64(), "walk_bouts_n": pa.int64(), "walk_bout_h": pa.float64(),
                     "steps_n": pa.int64(), "cadence_spm": pa.float64(), "step_time_ms": pa.float64(),
                     "step_time_cv_pct": pa.float64()}
DAILY_COLUMNS = {**DAILY_DAY_COLUMNS, "activity": pa.string(), "time_h": pa.float64(), "angvel_sd_dps": pa.float64()}
DAILY_ALL = "all"


def daily_table(path: Path | None) -> pa.Table:
    """stats --daily's wide table (a column pair per activity label) in long form: a row per day
    and activity, ``all`` (the worn time) first, then the labels in name order."""
    if path is None or not path.is_file():
        return _conform(None, DAILY_COLUMNS)
    t = read_table(path)
    labels = sorted(c[len("time_h_"):] for c in t.column_names if c.startswith("time_h_"))
    rows = []
    for day in t.to_pylist():
        base = {k: day.get(k) for k in DAILY_DAY_COLUMNS}
        rows.append({**base, "activity": DAILY_ALL, "time_h": day.get("wear_h"),
                     "angvel_sd_dps": day.get("angvel_sd_dps")})
        for lab in labels:
            rows.append({**base, "activity": lab, "time_h": day.get(f"time_h_{lab}"),
                         "angvel_sd_dps": day.get(f"angvel_sd_dps_{lab}")})
    if not rows:
        return _conform(None, DAILY_COLUMNS)
    return _conform(pa.Table.from_pylist(rows), DAILY_COLUMNS)


def wear_columns(stats: Path | None) -> dict:
    """``worn_h`` and ``non_wear_h`` of a recording from its stats table's ``headmon`` metadata
    (``worn_s``, ``non_wear_s``: the activities' non-wear windows, left out of every statistic);
    None without a stats table, or from one older than non-wear."""
    out: dict[str, float | None] = {"worn_h": None, "non_wear_h": None}
    if stats is None or not Path(stats).is_file():
        return out
    import json
    md = pq.read_schema(stats).metadata or {}
    try:
        summary = json.loads(md.get(b"headmon", b"{}"))
    except ValueError:
        return out
    for col, key in (("worn_h", "worn_s"), ("non_wear_h", "non_wear_s")):
        v = summary.get(key) if isinstance(summary, dict) else None
        out[col] = float(v) / 3600 if isinstance(v, (int, float)) else None
    return out


RECORDING_COLUMNS = {"date": pa.string(), "kind": pa.string(), "source": pa.string(), "device_id": pa.string(),
                     "firmware": pa.string(), "calibration": pa.string(), "start_ns": pa.int64(),
                     "duration_s": pa.float64(), "n_samples": pa.int64(), "rate_hz": pa.float64(),
                     "gap_count": pa.int64(), "missing_samples": pa.int64(), "missing_s": pa.float64(),
                     "status": pa.string(), "failed_step": pa.string(), "error": pa.string(),
                     "warnings": pa.int64(), "warning_text": pa.string(), "headmon_version": pa.string(),
                     # hours on the head and off it (non-wear windows: left out of the stats and daily tables)
                     "worn_h": pa.float64(), "non_wear_h": pa.float64()}
# the fused file's self-check (headmon.fuse.quality): figures, and the warnings fuse gave
QUALITY_COLUMNS = {"rest_share": pa.float64(), "gravity_residual_median_deg": pa.float64(),
                   "gravity_residual_p95_deg": pa.float64(), "gyro_bias_estimated": pa.bool_(),
                   "gyro_bias_dps": pa.float64(), "gyro_bias_drift_dps": pa.float64(),
                   "mag_trusted_share": pa.float64(), "fusion_warnings": pa.int64(), "fusion_warning_text": pa.string()}
RECORDING_COLUMNS.update(QUALITY_COLUMNS)
# the span the row's statistics cover: a phase of a split recording (split_at as the sheet gives it),
# else the whole recording
RECORDING_COLUMNS.update({"split_at": pa.string(), "phase_start_ns": pa.int64(), "phase_end_ns": pa.int64(),
                          "phase_duration_s": pa.float64()})


def fusion_quality_columns(fused: Path | None) -> dict:
    """The fused file's self-check (``fusion.quality``, :mod:`headmon.fuse.quality`) as the
    recordings table's columns; None where the file or its figures are absent (an older
    headmon, or a recording that failed before fuse)."""
    out = dict.fromkeys(QUALITY_COLUMNS)
    if fused is None or not Path(fused).is_file():
        return out
    from headmon.mcapio import StageFile
    q = (StageFile(fused).metadata.get("fusion") or {}).get("quality")
    if not isinstance(q, dict):
        return out
    g, b = q.get("gravity_residual_deg") or {}, q.get("gyro_bias") or {}
    w = q.get("warnings") or []
    out.update({"rest_share": q.get("rest_share"), "gravity_residual_median_deg": g.get("median"),
                "gravity_residual_p95_deg": g.get("p95"), "gyro_bias_estimated": b.get("estimated"),
                "gyro_bias_dps": b.get("bias_norm_dps"), "gyro_bias_drift_dps": b.get("drift_dps"),
                "mag_trusted_share": q.get("mag_trusted_share"), "fusion_warnings": len(w),
                "fusion_warning_text": "\n".join(w)})
    return out


WARNING_PREFIX = "Warning: "


def step_warnings(logs: dict[str, Path]) -> list[str]:
    """The warnings the steps printed ("Warning: ..." lines of their logs: headmon's CLI prints
    every HeadmonWarning so, and the study runs its stages without -q), each as "step: text",
    in chain order, a repeated line once."""
    got = []
    for step, log in logs.items():
        if not log.is_file():
            continue
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith(WARNING_PREFIX):
                w = f"{step}: {line[len(WARNING_PREFIX):].strip()}"
                if w not in got:
                    got.append(w)
    return got


def chain_logs(stage_dir, rec: Recording, upto: str | None = None) -> dict[str, Path]:
    """The step logs of ``rec``'s chain (in ``stage_dir``/log/), in order; with ``upto`` only
    the steps up to and including it (a failed chain: later logs are an earlier run's)."""
    steps = [s for s in step_outputs(Path("."), rec) if s != "tables"]
    if upto is not None and upto in steps:
        steps = steps[:steps.index(upto) + 1]
    return {s: Path(stage_dir) / "log" / f"{s}.log" for s in steps}


def recording_row(rec: Recording, raw: Path | None, status="ok", failed_step="", error="",
                  fused: Path | None = None, warnings: Sequence[str] = (), stats: Path | None = None,
                  span: tuple | None = None) -> pa.Table:
    """One row: the device, length and gaps (what ingest recorded in raw.mcap's ``device`` and
    ``link_stats`` metadata and its summary; no topic is read, so a day-long file costs the
    same as a short one), the fused file's quality figures, the steps' warnings and how the
    chain went (status ``ok``; ``warning`` when a step warned; ``failed``). ``span``: (start,
    end) ns of the phase the row is (None: the whole recording; (None, None): not known)."""
    from headmon import __version__
    from headmon.mcapio import StageFile
    if status == "ok" and warnings:
        status = "warning"
    row = {"date": rec.date, "kind": rec.kind, "source": str(rec.source), "device_id": rec.device_id,
           "calibration": str(rec.calibration) if rec.calibration else "", "status": status,
           "failed_step": failed_step, "error": error, "warnings": len(warnings),
           "warning_text": "\n".join(warnings), "headmon_version": __version__}
    if raw is not None and raw.is_file():
        f = StageFile(raw)
        md = f.metadata
        dev, ls = md.get("device", {}), md.get("link_stats", {})
        n = f.topics.get("/imu", ("", 0))[1]
        t0, t1 = f.time_range or (None, None)
        duration = (t1 - t0) / 1e9 if t0 is not None and t1 is not None else None   # both or neither
        rate = rate_from_metadata(md, records=("device",)) or ((n - 1) / duration if n > 1 and duration else None)
        gaps, missing = gap_summary(ls)
        row.update({"device_id": rec.device_id or str(dev.get("device_id", "") or ""),
                    "firmware": str(dev.get("firmware_version", "") or ""), "start_ns": t0,
                    "duration_s": duration, "n_samples": n, "rate_hz": float(rate) if rate else None,
                    "gap_count": gaps, "missing_samples": missing,
                    "missing_s": missing / float(rate) if rate and missing is not None else None})
        whole = (t0, t1)
    else:
        whole = (None, None)
    a, b = span if span is not None else whole
    row.update({"split_at": rec.split_at, "phase_start_ns": a, "phase_end_ns": b,
                "phase_duration_s": (b - a) / 1e9 if a is not None and b is not None else None})
    row.update(fusion_quality_columns(fused))
    row.update(wear_columns(stats))
    return _conform(pa.Table.from_pylist([row]), RECORDING_COLUMNS)


def split_ns(rec: Recording, fused: Path) -> int:
    """The instant of ``rec.split_at`` (ns), read as its stats steps read it: with an offset, that
    instant; without one, in the row's timezone, else the zone the fused file records."""
    from headmon.mcapio import StageFile
    from headmon.stats.timerange import resolve
    f = StageFile(fused)
    tr = f.time_range
    # not reachable from user input: the fuse step succeeded, and fuse refuses an /imu without samples
    assert tr is not None, f"{fused}: no samples"
    t0, t1 = tr
    end = resolve(None, rec.split_at, f.metadata, t0, t1, rec.timezone or None, str(fused),
                  "split_at of the study sheet" + (f", line {rec.line}" if rec.line else "")).end_ns
    # not reachable from user input: only a recording with split_at (stripped, non-empty) has phases, and
    # resolve gives a set split_at a closed end
    assert end is not None
    return end


def _in_phase(table: pa.Table, lo: int | None, hi: int | None) -> pa.Table:
    """The rows (windows, half laps: t_start_ns, t_end_ns) whose midpoint is in [lo, hi)."""
    if table.num_rows == 0:
        return table
    mid = (table["t_start_ns"].to_numpy(zero_copy_only=False).astype(np.int64) // 2
           + table["t_end_ns"].to_numpy(zero_copy_only=False).astype(np.int64) // 2)
    keep = np.ones(len(mid), bool)
    if lo is not None:
        keep &= mid >= lo
    if hi is not None:
        keep &= mid < hi
    return table.filter(pa.array(keep))


def _phase_logs(logs: dict[str, Path], phase: str) -> dict[str, Path]:
    """A phase's chain logs: every step's but the other phases' stats steps."""
    others = {phase_step(p) for p in PHASES if p != phase}
    return {k: v for k, v in logs.items() if k not in others}


def write_recording_tables(rec: Recording, stage_dir, tables_dir):
    """All five partitions of one recording whose chain succeeded (the ``tables`` step), from
    its stage files in ``stage_dir`` (and the warnings of its step logs), under ``tables_dir``.
    A split recording's partitions hold a block of rows per phase (see the module's docstring)."""
    d = Path(stage_dir)
    logs = chain_logs(d, rec)
    acts = activities_table(d / STEP_FILES["classify"])
    laps = laps_table(d / STEP_FILES["laps"])
    if not rec.phases:
        built = {"activities": [acts], "laps": [laps], "stats": [stats_table(d / STEP_FILES["stats"])],
                 "daily": [daily_table(d / DAILY_FILE if "activities" in rec.analyses else None)],
                 "recordings": [recording_row(rec, d / STEP_FILES["ingest"], fused=d / STEP_FILES["fuse"],
                                              stats=d / STEP_FILES["stats"], warnings=step_warnings(logs))]}
        ids = [("", rec.condition)]
    else:
        from headmon.mcapio import StageFile
        cut = split_ns(rec, d / STEP_FILES["fuse"])
        tr = StageFile(d / STEP_FILES["ingest"]).time_range
        # not reachable from user input: the chain succeeded, and its fuse step refuses an /imu without samples
        assert tr is not None, f"{d / STEP_FILES['ingest']}: no samples"
        t0, t1 = tr
        built = {name: [] for name in TABLES}
        ids = []
        for phase, condition in rec.phases:
            lo, hi = (None, cut) if phase == PHASES[0] else (cut, None)
            st = d / phase_file(STEP_FILES["stats"], phase)
            built["activities"].append(_in_phase(acts, lo, hi))
            built["laps"].append(_in_phase(laps, lo, hi))
            built["stats"].append(stats_table(st))
            built["daily"].append(daily_table(d / phase_file(DAILY_FILE, phase)
                                              if "activities" in rec.analyses else None))
            built["recordings"].append(recording_row(rec, d / STEP_FILES["ingest"], fused=d / STEP_FILES["fuse"],
                                                     stats=st, warnings=step_warnings(_phase_logs(logs, phase)),
                                                     span=(t0 if lo is None else lo, t1 if hi is None else hi)))
            ids.append((phase, condition))
    # the recordings partition last: it is the step's declared output, so its presence means all five
    for name in TABLES:
        parts = [_with_ids(t, rec, phase, cond) for t, (phase, cond) in zip(built[name], ids)]
        _write_if_changed(pa.concat_tables(parts) if len(parts) > 1 else parts[0],
                          partition(None, name, rec, tables_dir))


def _one_line_error(log: Path) -> str:
    """The error a step's log ends with: its last 'Error: ...' line, else its last line."""
    if not log.is_file():
        return ("did not run (an earlier step or the scheduler failed; see the run's output, which a quiet run "
                "keeps in .snakemake/headmon-snakemake.log)")
    lines = [ln.strip() for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("Error:")]
    line = (errors or lines or ["failed with no message"])[-1]
    line = line[len("Error:"):].strip() if line.startswith("Error:") else line
    # headmon's error lines say what, where and what to do: keep them whole (a runaway line, e.g.
    # a traceback's repr, is cut, visibly)
    return line if len(line) <= 2000 else line[:1999] + "…"


def _fused_before(steps: dict, failed: str) -> Path | None:
    """The fused file of a recording that failed after its fuse step (None otherwise: an
    earlier step's failure leaves nothing of this run's to report)."""
    order = list(steps)
    if "fuse" in order and failed in order and order.index(failed) > order.index("fuse"):
        return steps["fuse"]
    return None


def drop_partitions(out, rec: Recording, tables=TABLES) -> list[Path]:
    """Remove ``rec``'s partitions of ``tables``; returns the files removed."""
    gone = []
    for name in tables:
        p = partition(out, name, rec)
        if p.is_file():
            p.unlink()
            gone.append(p)
    return gone


def _partition_keys(out) -> set[tuple[str, str]]:
    root = tables_root(out)
    return {(p.parent.parent.name[len("subject="):], p.parent.name[len("session="):])
            for p in root.glob("*/subject=*/session=*/part-0.parquet")}


def remove_temporaries(out) -> list[Path]:
    """The temporary files a killed step left beside its outputs (``.NAME.XXXX.*``, see
    headmon.mcapio.temporary_beside) under OUT/recordings/ and OUT/tables/: removed. Call only
    when no run is under way on ``out``."""
    out = Path(out)
    names = (*STEP_FILES.values(), SPEED_FILE, DAILY_FILE, "part-0.parquet",
             *(phase_file(n, p) for n in (STEP_FILES["stats"], DAILY_FILE) for p in PHASES))
    gone = []
    for sub in ("recordings", "tables"):
        for p in (out / sub).rglob(".*"):
            if p.is_file() and any(p.name.startswith(f".{n}.") for n in names):
                p.unlink()
                gone.append(p)
    return gone


def statuses(recordings: list[Recording], out) -> dict[str, str]:
    """recording id -> its status in the dataset (``missing`` without a recordings row)."""
    got = {}
    for rec in recordings:
        p = partition(out, "recordings", rec)
        got[rec.id] = pq.read_table(p, columns=["status"])["status"][0].as_py() if p.is_file() else "missing"
    return got


def collect(recordings: list[Recording], out) -> list[dict]:
    """After a run: the failed recordings (first step whose output is missing, with its log's
    error line) into OUT/failures.csv, and their ``recordings`` rows with status ``failed``
    (and the warnings of the steps that ran); a failed recording keeps no other partition, and
    a recording no longer on the sheet none at all (its stage files stay). Returns the
    failures. Files are rewritten only when their content changes."""
    out = Path(out)
    failures = []
    on_sheet = {(r.subject, r.session) for r in recordings}
    for subject, session in sorted(_partition_keys(out) - on_sheet):
        drop_partitions(out, Recording(subject, session, Path(), 0))
    for rec in recordings:
        steps = step_outputs(out, rec)
        missing = [s for s, p in steps.items() if not p.is_file()]
        if not missing:
            continue
        step = missing[0]
        log = step_log(out, rec, step)
        failures.append({"subject": rec.subject, "session": rec.session, "recording": rec.id, "step": step,
                         "error": _one_line_error(log), "log": str(log.relative_to(out)) if log.is_file() else ""})
        drop_partitions(out, rec, [t for t in TABLES if t != "recordings"])
        raw = steps["ingest"]
        logs = chain_logs(recording_dir(out, rec), rec, upto=step)
        rows = [_with_ids(recording_row(rec, raw if raw.is_file() else None, "failed", step, failures[-1]["error"],
                                        fused=_fused_before(steps, step),
                                        warnings=step_warnings(_phase_logs(logs, phase) if phase else logs),
                                        span=(None, None) if phase else None), rec, phase, cond)
                for phase, cond in (rec.phases or [("", rec.condition)])]
        _write_if_changed(pa.concat_tables(rows) if len(rows) > 1 else rows[0], partition(out, "recordings", rec))
    buf = io.StringIO()
    w = csv.DictWriter(buf, ["subject", "session", "recording", "step", "error", "log"], lineterminator="\n")
    w.writeheader()
    w.writerows(failures)
    _write_bytes_if_changed(buf.getvalue().encode(), out / "failures.csv")
    return failures
