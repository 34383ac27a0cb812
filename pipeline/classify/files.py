"""File wrappers of headmon.classify: fused MCAP in, labels in, activities.parquet out.

Readers return the plain array dicts that :mod:`headmon.classify.features` and
:mod:`headmon.classify.train` take:

- :func:`read_fused`: ``/accel_world`` (gravity-free ENU acceleration, m/s^2), ``/imu``
  gyro (rad/s, body FLU) and, when present, ``/orientation`` (sensor-to-ENU) of a fused
  MCAP, aligned on the ``/accel_world`` time stamps.
- :func:`read_truth`: a simulator session's ``truth.parquet`` (labels, subjects and the true
  signals).
- :func:`read_labels_csv`: a labels file mapping time spans to activities.
- :func:`read_features_csv`: a table of events (or windows) to classify directly.

:func:`write_activities` writes ``activities.parquet`` (pyarrow, zstd, units in the schema
metadata) through a temporary file that is renamed into place only when complete.
"""
from __future__ import annotations

import csv
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from headmon.fuse.headframe import frame_name, head_frame_meta, head_orientation, head_rates, sensor_to_head

from headmon.errors import DegenerateInput, HeadmonWarning, InputError


def _gyro_topic(f, path) -> str:
    """The topic a fused file's gyroscope comes from; a clear error when it is not a fused file.

    ``/imu_filtered`` (the IMU that ``headmon fuse`` wrote beside the orientation; its gyro is
    unfiltered, as in the thesis, unless fused with ``--fir-gyro``) when present, else ``/imu``.
    """
    if "/accel_world" not in f.topics:
        raise InputError(f"{path}: no /accel_world topic (topics: {', '.join(f.topics) or 'none'}); "
                         "run `headmon fuse` on it first")
    gtopic = "/imu_filtered" if "/imu_filtered" in f.topics else "/imu"
    if gtopic not in f.topics:
        raise InputError(f"{path}: no /imu topic with the gyroscope; use the output of `headmon fuse`")
    return gtopic


def read_fused(path):
    """Arrays of a fused MCAP: ``t_ns``, ``accel_world`` (N,3), ``gyro`` (N,3), ``quat`` (N,4) or None.

    The gyro comes from ``/imu_filtered`` (the IMU that ``headmon fuse`` wrote beside the
    orientation; FIR-filtered only with ``fuse --fir-gyro``) when present, else ``/imu``.
    """
    from headmon.mcapio import StageFile

    f = StageFile(path)
    gtopic = _gyro_topic(f, path)
    aw = f.read("/accel_world")
    t = np.asarray(aw["log_time"], dtype=np.int64)
    if t.size == 0:
        raise InputError(f"{path}: /accel_world is empty")
    imu = f.read(gtopic)
    meta = f.metadata
    q_s2h = sensor_to_head(meta)   # the head frame fuse recorded, if any: features in head axes
    out = {"t_ns": t, "accel_world": np.asarray(aw["accel"], float),
           "gyro": head_rates(_align(t, imu["log_time"], imu["gyro"]), q_s2h), "quat": None,
           "metadata": meta, "path": str(path), "frame": frame_name(meta)}
    if "/orientation" in f.topics:
        o = f.read("/orientation")
        out["quat"] = head_orientation(_align(t, o["log_time"], o["orientation"]), q_s2h)
    return out


def _align(t, ts, x):
    ts = np.asarray(ts, dtype=np.int64)
    x = np.asarray(x, float)
    if ts.size == t.size and np.array_equal(ts, t):
        return x
    if ts.size == 0:
        raise InputError("a topic needed for classification is empty")
    i = np.clip(np.searchsorted(ts, t), 0, ts.size - 1)
    j = np.clip(i - 1, 0, ts.size - 1)
    i = np.where(np.abs(ts[j] - t) < np.abs(ts[i] - t), j, i)
    return x[i]


def _vec(table, names, base, n=3):
    """A (N, n) array from columns ``base_x..`` / ``base_w..`` or a list column ``base``."""
    for sfx in ([["x", "y", "z"], ["e", "n", "u"]] if n == 3 else [["w", "x", "y", "z"]]):
        for pattern in ("{b}_{s}", "{b}.{s}", "{b}{s}"):
            cols = [pattern.format(b=base, s=s) for s in sfx]
            if all(c in names for c in cols):
                return np.column_stack([table.column(c).to_numpy() for c in cols]).astype(float)
    if base in names:
        col = table.column(base).combine_chunks()
        return np.asarray(col.flatten().to_numpy(zero_copy_only=False), float).reshape(-1, n)
    return None


def read_truth(path):
    """A simulator ``truth.parquet`` (or a truth table as CSV): ``t_ns``, ``label``, ``subject`` and, when present, the
    true ``accel_world`` (gravity-free ENU, m/s^2), ``gyro`` (rad/s) and ``quat``.

    Session folders written by ``headmon simulate`` are read with the simulator's own
    reader (``headmon.simulate.read_truth``); other tables need ``t_ns`` and ``label``
    columns and may hold vectors as ``<name>_x/_y/_z`` (or ``_e/_n/_u``, ``_w..``) columns.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such truth table")
    if (path.parent / "truth.json").exists():
        try:
            from headmon.simulate import read_truth as sim_read
        except ImportError:  # pragma: no cover - simulator not installed
            sim_read = None
        if sim_read is not None:
            try:
                tr, _ = sim_read(path.parent)
            except Exception as e:  # noqa: BLE001 - report any reader failure as bad input
                raise InputError(f"{path}: cannot read the simulator's truth ({type(e).__name__}: {e})") from e
            if "label" not in tr:
                raise InputError(f"{path}: the truth has no `label` column; simulate an `activities` session "
                                 "or pass --labels")
            subj = tr.get("subject")
            return {"t_ns": np.asarray(tr["t_ns"], dtype=np.int64), "label": np.asarray(tr["label"]).astype(str),
                    "subject": np.asarray(subj).astype(str) if subj is not None else path.parent.name,
                    "accel_world": tr.get("accel_world"), "gyro": tr.get("gyro"), "quat": tr.get("quat"),
                    "path": str(path)}
    from headmon.mcapio.tables import read_table

    tb = read_table(path, hint="give a truth table (Parquet or CSV) with t_ns and label columns, or a labels CSV")
    names = tb.column_names
    tcol = next((c for c in ("t_ns", "log_time", "time_ns", "timestamp_ns") if c in names), None)
    if tcol is None or "label" not in names:
        raise InputError(f"{path}: a truth table needs a time column (t_ns) and a `label` column; has {names}")
    t = np.asarray(tb.column(tcol).to_numpy(), dtype=np.int64)
    return {"t_ns": t, "label": np.asarray(tb.column("label").to_pylist(), dtype=object).astype(str),
            "subject": (np.asarray(tb.column("subject").to_pylist()).astype(str) if "subject" in names
                        else path.parent.name),
            "accel_world": _vec(tb, names, "accel_world"), "gyro": _vec(tb, names, "gyro"),
            "quat": _vec(tb, names, "quat", 4), "path": str(path)}


def _csv_rows(path: Path, what: str, give: str, reader) -> list:
    """Every row of a CSV file (``reader``: csv.reader or csv.DictReader), or one InputError
    naming the file and what to give instead."""
    try:
        with open(path, newline="") as f:
            return list(reader(f))
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e})") from e
    except (UnicodeDecodeError, csv.Error) as e:
        name = {"labels": "labels file", "features": "feature table"}.get(what, what)
        raise InputError(f"{path}: not a text CSV {name} ({type(e).__name__}); give {give}") from None


def read_labels_csv(path):
    """Time spans and their activities: columns ``label`` and ``t_start_ns``/``t_end_ns``
    (Unix ns) or ``start_s``/``end_s`` (seconds from the recording's first sample); optional
    ``subject`` and ``file`` (the input file name the row applies to; blank = every input)."""
    path = Path(path)
    rows = _csv_rows(path, "labels", "a CSV with columns label and t_start_ns,t_end_ns (or start_s,end_s)",
                     csv.DictReader)
    if not rows:
        raise InputError(f"{path}: no label rows")
    cols = set(rows[0])
    if "label" not in cols or not ({"t_start_ns", "t_end_ns"} <= cols or {"start_s", "end_s"} <= cols):
        raise InputError(f"{path}: a labels file needs columns label and t_start_ns,t_end_ns (or start_s,end_s); "
                         f"has {sorted(cols)}")
    spans: list[tuple[str, float, float, str, str, str]] = []   # rel: seconds; abs: ns (int)
    for i, r in enumerate(rows, start=2):
        try:
            if "t_start_ns" in r and r["t_start_ns"] not in (None, ""):
                spans.append(("abs", int(r["t_start_ns"]), int(r["t_end_ns"]), r["label"], r.get("subject") or "",
                              r.get("file") or ""))
            else:
                spans.append(("rel", float(r["start_s"]), float(r["end_s"]), r["label"], r.get("subject") or "",
                              r.get("file") or ""))
        except (TypeError, ValueError) as e:
            raise InputError(f"{path}: line {i}: bad time span ({e})") from e
    return spans


def apply_labels(t_ns, spans, file_name=""):
    """Per-sample labels (``unknown`` outside every span) and subject from label spans."""
    from headmon.classify.model import UNKNOWN

    t_ns = np.asarray(t_ns, dtype=np.int64)
    lab = np.full(t_ns.size, UNKNOWN, dtype=object)
    subject = ""
    for kind, a, b, label, subj, fname in spans:
        if fname and Path(fname).name != Path(file_name).name:
            continue
        if kind == "rel":
            a, b = t_ns[0] + int(round(a * 1e9)), t_ns[0] + int(round(b * 1e9))
        lab[(t_ns >= a) & (t_ns < b)] = label
        subject = subject or subj
    return lab.astype(str), subject


def read_features_csv(path):
    """A feature table (one row per event, or per window): dict of columns; ``window`` as int."""
    path = Path(path)
    rows = _csv_rows(path, "features", "a CSV with a `window` column and the model's features", csv.reader)
    if len(rows) < 2:
        raise InputError(f"{path}: the feature table has no data rows")
    head = [h.strip() for h in rows[0]]
    out = {}
    for j, h in enumerate(head):
        vals = []
        for i, r in enumerate(rows[1:], start=2):
            try:
                vals.append(float(r[j]) if r[j].strip() != "" else np.nan)
            except (ValueError, IndexError) as e:
                raise InputError(f"{path}: line {i}, column {h!r}: not a number ({r[j] if j < len(r) else ''!r})") from e
        out[h] = np.asarray(vals)
    if "window" in out:
        if not np.all(np.isfinite(out["window"])):
            raise InputError(f"{path}: column `window` has blanks")
        out["window"] = out["window"].astype(np.int64)
    return out


def activity_units(classes) -> dict:
    """The units of every column an activities table may hold, for a model of ``classes`` (the
    one list: ``classify predict`` on a fused file and on ``--features``; write_activities
    keeps those of the columns present)."""
    from headmon.classify.features import EVENT_UNITS, WINDOW_UNITS
    return {"window": "1", "t_start_ns": "ns", "t_end_ns": "ns", "label": "", "label_raw": "",
            **{f"loglik_{c}": "ln(p(E|class)) in the features' units" for c in classes},
            **{f"posterior_{c}": "1" for c in classes}, **WINDOW_UNITS,
            **{f"{k}_mean": u for k, u in EVENT_UNITS.items()}, "label_model": "", "non_wear": "1", "in_model": ""}


def write_activities(path, table: dict, units: dict, metadata: dict | None = None):
    """Write ``activities.parquet`` atomically (zstd; ``units`` and ``metadata`` in the schema)."""
    from headmon.mcapio import write_table
    if not table or len(next(iter(table.values()))) == 0:
        raise DegenerateInput("no windows to write")
    write_table(path, table, {k: u for k, u in units.items() if k in table}, metadata)


def _labels_at(t_ns, truth):
    """Truth labels (and subjects) at the times ``t_ns`` (nearest earlier truth sample)."""
    tt = truth["t_ns"]
    if t_ns[-1] < tt[0] or t_ns[0] > tt[-1]:
        raise InputError(f"{truth['path']}: the truth labels ({tt[0]}..{tt[-1]} ns) do not overlap the recording "
                         f"({t_ns[0]}..{t_ns[-1]} ns); pass the matching truth file or --labels")
    i = np.clip(np.searchsorted(tt, t_ns, side="right") - 1, 0, tt.size - 1)
    subj = truth["subject"]
    return truth["label"][i], (subj[i] if np.ndim(subj) else subj)


def _find_truth(path: Path):
    for d in (path.parent, path.parent.parent):
        if (d / "truth.parquet").exists():
            return d / "truth.parquet"
    return None


def load_labelled(path, spans=None, subject=None, truth=None):
    """One labelled recording (a dict for :func:`headmon.classify.train.build_dataset`).

    path: a fused ``.mcap`` (labels from ``spans`` of a labels file, else from ``truth``, a
    :func:`read_truth` table, else from a ``truth.parquet`` beside it or one folder up); a
    simulator session folder (its ``fused.mcap`` if present, else the true signals of its
    ``truth.parquet``); or a ``truth.parquet`` itself. subject: overrides the subject name.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if path.is_dir():
        fused = path / "fused.mcap"
        own_truth = path / "truth.parquet"
        if fused.exists():
            return load_labelled(fused, spans, subject, truth)
        if not own_truth.exists():
            raise InputError(f"{path}: a session folder needs truth.parquet (or fused.mcap with --labels)")
        path = own_truth
    if path.suffix == ".parquet":
        tr = read_truth(path)
        if tr["accel_world"] is None or tr["gyro"] is None:
            raise InputError(f"{path}: the truth table has no accel_world/gyro columns to compute features from; "
                             "fuse the session and pass the fused .mcap instead")
        # the simulator's ideal signals carry none of a device's noise, bias, FIR delay or fusion
        # error: a model fitted on them scored 0.56 on the same session's fused recording
        warnings.warn(f"{path}: features from the simulator's ideal signals, not a device's; a model trained "
                      "on them does not transfer to recordings: ingest and fuse the session and give the fused "
                      ".mcap with --labels truth.parquet", HeadmonWarning, stacklevel=2)
        rec = {"t_ns": tr["t_ns"], "accel_world": tr["accel_world"], "gyro": tr["gyro"], "quat": tr["quat"],
               "label": tr["label"], "subject": tr["subject"], "session": str(path.parent.name)}
        if spans:
            rec["label"], s = apply_labels(tr["t_ns"], spans, path.name)
            rec["subject"] = s or rec["subject"]
        elif truth is not None:
            rec["label"], rec["subject"] = _labels_at(tr["t_ns"], truth)
    else:
        rec = read_fused(path)
        rec["session"] = path.stem
        if spans:
            rec["label"], s = apply_labels(rec["t_ns"], spans, path.name)
            rec["subject"] = s or path.stem
        elif truth is not None:
            rec["label"], rec["subject"] = _labels_at(rec["t_ns"], truth)
        else:
            tp = _find_truth(path)
            if tp is None:
                raise InputError(f"{path}: no labels: pass --labels labels.csv, or keep the simulator's truth.parquet "
                                 "beside the fused file")
            rec["label"], rec["subject"] = _labels_at(rec["t_ns"], read_truth(tp))
    if subject:
        rec["subject"] = subject
    return rec


def _read_span(f, topics, a, b):
    """The fused topics between a and b (ns, inclusive), aligned on /accel_world's times."""
    aw = f.read("/accel_world", a, b)
    t = np.asarray(aw["log_time"], dtype=np.int64)
    if t.size == 0:
        return None
    imu = f.read(topics["gyro"], a, b)
    q_s2h = topics.get("sensor_to_head")
    d = {"t_ns": t, "accel_world": np.asarray(aw["accel"], float),
         "gyro": head_rates(_align(t, imu["log_time"], imu["gyro"]), q_s2h), "quat": None}
    if topics["quat"]:
        o = f.read("/orientation", a, b)
        if len(o["log_time"]):
            d["quat"] = head_orientation(_align(t, o["log_time"], o["orientation"]), q_s2h)
    return d


@dataclass(frozen=True)
class ClassifyResult:
    """What :func:`classify_file` did: the activities table it wrote (or would write) and the
    counts its metadata holds."""

    table: dict            # the table's columns by name (window, t_start_ns, t_end_ns, label, ...), arrays
    windows: dict          # grid, classified, dropped, out_of_model: the table metadata's ``windows``; and
    #                        sensors: the features used and dropped (headmon.classify.model.Model.marginal)
    non_wear: dict | None  # the non-wear record (spans, parameters) of its metadata; None with nonwear=None

    @property
    def labels(self) -> np.ndarray:
        """The label per window (``non-wear`` inside a span off the head)."""
        return np.asarray(self.table["label"])

    def as_dict(self) -> dict:
        """The table's columns, as classify_file returned them before (a new dict, the same arrays)."""
        return dict(self.table)


def classify_file(src, model, dst=None, params=None, smooth=0, chunk_s=3600.0, margin_s=20.0, command=None,
                  window_counts: dict | None = None, nonwear="default") -> ClassifyResult:
    """fused.mcap -> activities table (:class:`ClassifyResult`), written to ``dst`` if given.

    ``nonwear``: :class:`headmon.classify.nonwear.NonWearParams` (``"default"``: its defaults;
    None: off): windows inside a span where the device is not on a head are labelled ``non-wear``
    whatever the model says (``label_model`` keeps the model's label, ``non_wear`` flags them).

    Streams the recording in chunks of about ``chunk_s`` seconds (aligned to the window
    grid, with ``margin_s`` of context either side for the filters and the period of a
    chunk's first event), so memory stays bounded on day-long recordings; the result
    equals classifying the whole recording at once. ``window_counts``: a dict filled with the
    windows of the grid, classified, dropped (gaps, incomplete at the end) and out of the model
    (as the table's metadata ``windows`` holds them).
    """
    from headmon import __version__
    from headmon.classify.features import GYRO_FEATURES
    from headmon.classify.model import load_model, smooth_labels, warn_if_thesis_features
    from headmon.fuse.tilt import no_gyroscope
    from headmon.mcapio import StageFile
    from headmon.mcapio.outputs import command_line

    model = load_model(model)
    warn_if_thesis_features(model, str(src))
    params = params or model.params
    f = StageFile(src)
    gtopic = _gyro_topic(f, src)
    meta = f.metadata
    # an accelerometer-only recording (headmon.fuse.tilt): the gyroscope's features are NaN and the
    # model is its exact marginal over the others (Model.marginal)
    no_gyro = no_gyroscope(f, meta)
    features_given = list(model.features)
    if no_gyro:
        model = model.marginal([k for k in model.features if k not in GYRO_FEATURES])
    # the head frame fuse recorded (None: sensor axes, as a file fused without one or before there was one)
    topics = {"gyro": gtopic, "quat": "/orientation" in f.topics, "sensor_to_head": sensor_to_head(meta)}
    first = next(f.iter_batches("/accel_world", batch_size=1), None)
    if first is None or len(first["log_time"]) == 0:
        raise InputError(f"{src}: /accel_world is empty")
    origin = int(first["log_time"][0])
    t_end = int(f.time_range[1]) if f.time_range else origin
    grid = _Grid(origin, t_end, int(round(params.hop * 1e9)), int(round(params.window_s * 1e9)))
    rate = model.training.get("rate_hz") if isinstance(model.training, dict) else None
    parts, nwin = _classify_chunks(f, topics, model, params, grid, chunk_s, margin_s, rate, no_gyro)
    if not parts:
        span = (t_end - origin) / 1e9 + (1.0 / rate if rate else 0.01)
        if span < params.window_s:
            raise DegenerateInput(f"{src}: recording is {span:.2f} s long, shorter than one {params.window_s:g} s "
                                  "window; record longer or pass a shorter --window")
        raise DegenerateInput(f"{src}: no {params.window_s:g} s window without gaps; pass a shorter --window")
    table = _join(parts)
    counts = _window_counts(grid, nwin, table)
    if smooth and smooth > 0:
        table["label_raw"] = table["label"].copy()
        table["label"] = smooth_labels(table["label"], int(smooth), table["t_start_ns"], table["t_end_ns"])
    nonwear_meta = None if nonwear is None else _mark_non_wear(f, table, nonwear, origin, no_gyro)
    sensors = {"gyroscope": not no_gyro, "features_used": list(model.features),
               "features_dropped": [k for k in features_given if k not in model.features],
               "note": None if not no_gyro else
               "accelerometer only (no gyroscope): the model's gyroscope features are left out by exact "
               "marginalisation of its Gaussians; non-wear by the accelerometer rule alone"}
    if dst is not None:
        units = activity_units(model.classes)
        meta = {"headmon_version": __version__, "command": command or command_line("classify predict"),
                "input": str(src), "model": model.to_dict(), "smooth": int(smooth or 0), "non_wear": nonwear_meta,
                # the axes of the body-frame features (gyro_rms_x/y/z): sensor, head (mount), head (auto)
                "frame": frame_name(meta), "head_frame": head_frame_meta(meta), "windows": counts,
                "sensors": sensors}
        units["in_model"] = ""
        write_activities(dst, table, units, meta)
    if window_counts is not None:
        window_counts.update(counts, sensors=sensors)
    # the windows record and, for the command line, the features the model used (accelerometer-only: a marginal)
    return ClassifyResult(table=table, windows=dict(counts, sensors=sensors), non_wear=nonwear_meta)


@dataclass(frozen=True)
class _Grid:
    """The window grid of a recording: its first and last log time, hop and window length (ns)."""

    origin: int
    t_end: int
    hop: int
    window: int


def _classify_chunks(f, topics: dict, model, params, grid: _Grid, chunk_s: float, margin_s: float, rate,
                     no_gyro: bool) -> tuple[list[dict], int]:
    """The model's table of each chunk of about ``chunk_s`` (aligned to the grid, ``margin_s``
    of context either side), the window numbers running on; and the windows classified. Each
    chunk's samples and features go when the next is read (the peak holds one chunk)."""
    from headmon.classify.features import GYRO_FEATURES, extract, resample_to
    from headmon.classify.model import predict

    step = max(1, int(chunk_s * 1e9) // grid.hop) * grid.hop
    M = int(margin_s * 1e9) + grid.window
    parts: list[dict] = []
    nwin = 0
    a = grid.origin
    while a <= grid.t_end:
        d = _read_span(f, topics, a - M, a + step + M)
        if d is not None and d["t_ns"].size > 8:
            t, acc, gyr, q = d["t_ns"], d["accel_world"], d["gyro"], d["quat"]
            if no_gyro:   # zeros through the filters, the features made from them NaN below
                gyr = np.zeros_like(acc)
            if rate:
                t, acc, gyr, q = resample_to(rate, t, acc, gyr, q)
            w, e = extract(t, acc, gyr, q, params, origin_ns=grid.origin, keep=(a, a + step))
            if no_gyro:
                for k in GYRO_FEATURES:
                    w[k] = np.full(len(w["window"]), np.nan)
            if len(w["window"]):
                out = predict(model, w, e)
                out["window"] = np.asarray(out["window"]) + nwin
                parts.append(out)
                nwin += len(w["window"])
        a += step
    return parts, nwin


def _join(parts: list[dict]) -> dict[str, np.ndarray]:
    """The chunks' tables joined column by column, each let go as it is copied: the peak holds
    the table once, not twice, beside the non-wear pass that follows."""
    table = {}
    for k in list(parts[0]):
        table[k] = np.concatenate([np.asarray(p.pop(k)) for p in parts])
    parts.clear()
    return table


def _window_counts(grid: _Grid, nwin: int, table: dict[str, np.ndarray]) -> dict[str, int]:
    """Windows of the grid, classified, not classified (a gap, incomplete at the end) and unlike
    anything the model knows (label unknown, in_model false): counted (issue 25)."""
    n_grid = max(0, (grid.t_end - grid.origin - grid.window) // grid.hop + 1)
    return {"grid": int(max(n_grid, nwin)), "classified": int(nwin), "dropped": int(max(n_grid - nwin, 0)),
            "out_of_model": int(np.sum(~np.asarray(table["in_model"], bool)))}


def _mark_non_wear(f, table: dict[str, np.ndarray], nonwear, origin: int, no_gyro: bool) -> dict:
    """Issue 29: the device off the head, after (and whatever) the model: its windows marked in
    ``table``; the non-wear record of the metadata. ``nonwear``: ``"default"`` or
    :class:`~headmon.classify.nonwear.NonWearParams`."""
    from headmon.classify.nonwear import NonWearParams, detect_file, mark_windows, nonwear_meta

    nonwear = NonWearParams() if nonwear == "default" else nonwear
    nw_spans, nw_blocks = detect_file(f, nonwear, origin_ns=origin, gyro=not no_gyro)
    mark_windows(table, nw_spans)
    return nonwear_meta(nw_spans, nw_blocks, nonwear, gyro=not no_gyro)
