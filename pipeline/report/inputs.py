"""What a report is made of: detect each input's kind and gather one session's files.

Kinds (the stage outputs of DESIGN.md):

===============  ===========================================================================
``raw``          MCAP from ``headmon ingest``: ``/imu`` and/or ``/imu_raw``, ``/events``;
                 metadata ``device``, ``link_stats``, ``source``
``imu``          MCAP from ``headmon calibrate apply``: ``/imu`` with a ``calibration`` metadata
``fused``        MCAP from ``headmon fuse``: ``/orientation``, ``/accel_world``, ``/imu_filtered``
``speed``        MCAP from ``headmon laps``: ``/speed``
``laps``         Parquet with ``half_lap`` (one row per half lap)
``activities``   Parquet with ``window`` and ``label`` (one row per window)
``cal``          JSON ``format: "headmon-calibration"``
``noise``        JSON noise figures (``headmon calibrate noise``)
``model``        JSON ``format: "headmon-activity-model"``
===============  ===========================================================================

A folder given as input stands for the recognised files in it (a pipeline output folder
such as ``out/NAME/``); files in a folder that are not stage outputs are skipped, while a
file named explicitly must be recognised.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from headmon.errors import InputError

KINDS = ("raw", "imu", "fused", "speed", "laps", "activities", "cal", "noise", "model")
SUFFIXES = (".mcap", ".parquet", ".json")


def detect_kind(path) -> str | None:
    """The kind of one input file (see the module doc), or None when it is none of them."""
    path = Path(path)
    suf = path.suffix.lower()
    if suf == ".mcap":
        from headmon.mcapio import StageFile
        f = StageFile(path)
        topics = f.topics
        if "/speed" in topics:
            return "speed"
        if "/orientation" in topics or "/accel_world" in topics:
            return "fused"
        if "/imu" in topics or "/imu_raw" in topics:
            md = f.metadata
            if "calibration" in md:
                return "imu"
            return "raw"
        return None
    if suf == ".parquet":
        import pyarrow.parquet as pq
        try:
            names = pq.read_schema(path).names
        except Exception as e:  # pyarrow raises several kinds
            raise InputError(f"{path}: not a readable Parquet file ({e})") from e
        if "half_lap" in names:
            return "laps"
        if "window" in names and "label" in names:
            return "activities"
        return None
    if suf == ".json":
        try:
            d = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise InputError(f"{path}: not a JSON file ({e})") from e
        if not isinstance(d, dict):
            return None
        fmt = str(d.get("format", ""))
        if fmt == "headmon-calibration":
            return "cal"
        if fmt == "headmon-activity-model":
            return "model"
        if "noise" in fmt or (not fmt and "noise" in path.stem.lower()):
            return "noise"
        return None
    return None


@dataclass
class Session:
    """The inputs of one session (one recording's stage outputs)."""

    name: str
    paths: dict = field(default_factory=dict)  # kind -> Path
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def kinds(self):
        return [k for k in KINDS if k in self.paths]

    def has(self, *kinds) -> bool:
        return all(k in self.paths for k in kinds)

    def stage(self, kind):
        """The :class:`~headmon.mcapio.StageFile` of an MCAP kind (cached)."""
        if kind not in self.paths:
            return None
        key = ("stage", kind)
        if key not in self._cache:
            from headmon.mcapio import StageFile
            self._cache[key] = StageFile(self.paths[kind])
        return self._cache[key]

    def table(self, kind):
        """The pyarrow Table of a Parquet kind (cached)."""
        if kind not in self.paths:
            return None
        key = ("table", kind)
        if key not in self._cache:
            import pyarrow.parquet as pq
            try:
                self._cache[key] = pq.read_table(self.paths[kind])
            except Exception as e:
                raise InputError(f"{self.paths[kind]}: not a readable Parquet file ({e})") from e
        return self._cache[key]

    def json(self, kind):
        if kind not in self.paths:
            return None
        key = ("json", kind)
        if key not in self._cache:
            self._cache[key] = json.loads(Path(self.paths[kind]).read_text())
        return self._cache[key]

    def imu_source(self):
        """The best MCAP holding ``/imu`` for the motion plots: calibrated, else fused, else raw."""
        for k in ("imu", "fused", "raw"):
            f = self.stage(k)
            if f is not None and "/imu" in f.topics:
                return k, f
        return None, None

    def t0_ns(self) -> int:
        """The session's time origin: the earliest start of its MCAP inputs (or of its tables)."""
        if "t0" not in self._cache:
            starts = []
            for k in ("raw", "imu", "fused", "speed"):
                f = self.stage(k)
                if f is not None and f.time_range:
                    starts.append(f.time_range[0])
            for k in ("laps", "activities"):
                tb = self.table(k)
                if tb is not None and "t_start_ns" in tb.column_names and tb.num_rows:
                    import pyarrow.compute as pc
                    starts.append(int(pc.min(tb.column("t_start_ns")).as_py()))
            self._cache["t0"] = min(starts) if starts else 0
        return self._cache["t0"]


def _expand(inputs):
    out = []
    for p in inputs:
        p = Path(p)
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in SUFFIXES
                           and not q.name.startswith("."))
            if not files:
                raise InputError(f"{p}: folder holds no stage outputs (.mcap, .parquet, .json)")
            out.extend((q, False) for q in files)
        elif p.exists():
            out.append((p, True))
        else:
            raise InputError(f"{p}: no such file or folder")
    return out


def gather(inputs, name=None) -> Session:
    """A :class:`Session` from files and folders; each kind at most once."""
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise InputError("no inputs given; pass stage outputs (raw.mcap, fused.mcap, laps.parquet, ...) or a folder")
    if name is None:
        first = inputs[0]
        name = first.name if first.is_dir() else (first.parent.name or first.stem)
    s = Session(name=name)
    for p, explicit in _expand(inputs):
        try:
            kind = detect_kind(p)
        except InputError:
            if explicit:
                raise
            continue
        if kind is None:
            if explicit:
                raise InputError(f"{p}: not a headmon stage output that a report can show (expected raw/imu/fused/"
                                 "speed MCAP, laps or activities Parquet, or a calibration, noise or model JSON)")
            continue
        if kind in s.paths:
            raise InputError(f"{p}: a second {kind} input (first: {s.paths[kind]}); a report shows one session — "
                             "use --compare A B for two sessions")
        s.paths[kind] = p
    if not s.paths:
        raise InputError(f"no stage outputs among {', '.join(map(str, inputs))}")
    return s
