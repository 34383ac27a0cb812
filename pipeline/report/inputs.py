"""What a report is made of: detect each input's kind and gather one session's files.

Kinds (the stage outputs of docs/design.md, "Stages and their command-line contract"):

===============  ===========================================================================
``raw``          MCAP from ``headmon ingest``: ``/imu`` and/or ``/imu_raw``, ``/events``;
                 metadata ``device``, ``link_stats``, ``source``
``imu``          MCAP from ``headmon calibrate apply``: ``/imu`` with a ``calibration`` metadata
``fused``        MCAP from ``headmon fuse``: ``/orientation``, ``/accel_world``, ``/imu_filtered``
``speed``        MCAP from ``headmon laps``: ``/speed``
``laps``         table with ``half_lap`` (one row per half lap)
``activities``   table with ``window`` and ``label`` (one row per window)
``stats``        table from ``headmon stats``: ``scope``, ``signal``, ``sd``, ``psd_transition_hz``
                 (one row per scope and signal)
``spectra``      table from ``headmon stats --spectra``: ``scope``, ``signal``, ``freq_hz``, ``psd``
``daily``        table from ``headmon stats --daily``: ``date``, ``wear_h``, ``valid_day`` (one row per day)
``cal``          JSON ``format: "headmon-calibration"``
``noise``        JSON noise figures (``headmon calibrate noise``)
``model``        JSON ``format: "headmon-activity-model"``
===============  ===========================================================================

A table is Parquet or the CSV its command writes for a ``.csv`` name (units in the header), read
by :func:`headmon.mcapio.tables.read_table`; a CSV table carries no provenance, so it joins its
session by time overlap (laps, activities) or by its scopes (stats).

A folder given as input stands for the recognised files in it (a pipeline output folder
such as ``out/NAME/``); files in a folder that are not stage outputs are skipped, while a
file named explicitly must be recognised.

Inputs from several recordings (``make demo`` passes a skating and an activity session
together) are split into sessions by :func:`split_sessions`, from the provenance every stage
stamps: an MCAP's ``provenance`` metadata lists its inputs with their sha256, and
``laps.parquet`` / ``activities.parquet`` name their input MCAP. Files linked that way form one
session, and so do MCAPs of one device's one recording (the same device and session id in their
``device`` metadata, overlapping in time: a raw.mcap with the fused.mcap made from it through an
imu.mcap not among the inputs); a file with no link joins the session whose time range overlaps its own most (and
lacks its kinds: several headsets recording one training session stay apart), and one that
overlaps another session lacking its kind as much is refused, not placed by a guess; a stats or
spectra table (which has no time columns) with no link joins the session whose activities name
its scopes, else the only session with a fused file, and a spectra table the session holding
its stats. Several fused files of one recording (fusion methods side by side, as the thesis's
Figures 5.8 and 5.9 compare the complementary and the Kalman filter) are kept: the first is the
session's, the others are overlaid on its orientation figures. Calibration and noise files join
every session with IMU data, a model every session with activities.

A folder's files that form a group of their own with no name of their own (not named
``NAME.kind.ext``, no provenance link to, and no time overlap with, the folder's session) are
not a session the report can name: a stray ``poses.mcap`` beside a session's outputs is
skipped with a warning, not shown as "session 2". Files named on the command line are always
shown.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from headmon.errors import HeadmonWarning, InputError

KINDS = ("raw", "imu", "fused", "speed", "laps", "activities", "stats", "spectra", "daily", "cal", "noise", "model")
MCAP_KINDS = ("raw", "imu", "fused", "speed")
TABLE_KINDS = ("laps", "activities", "stats", "spectra", "daily")
SHARED_KINDS = ("cal", "noise", "model")   # join every session that has the data they describe
SUFFIXES = (".mcap", ".parquet", ".csv", ".json")
TABLE_HINT = ("a report takes the laps, activities, stats, spectra or daily table of headmon's commands (.parquet or "
              ".csv)")


def _columns(path) -> set:
    """The column names of a table file (its header: the rows are not read)."""
    from headmon.mcapio.tables import read_table
    return set(read_table(path, rows=0, hint=TABLE_HINT).column_names)


def _stage_file(path, readers=None):
    """The :class:`~headmon.mcapio.StageFile` of ``path``, opened once per report: ``readers``
    (a dict the caller keeps, path -> StageFile) holds it for the next question (kind, time
    range, provenance) and for the Session's sections; None opens it anew."""
    from headmon.mcapio import StageFile
    if readers is None:
        return StageFile(path)
    key = Path(path).resolve()
    if key not in readers:
        readers[key] = StageFile(path)
    return readers[key]


class TableColumns(NamedTuple):
    """The columns a table of a kind has, and the one that marks a table meant to be of it."""

    kind: str
    need: tuple[str, ...]    # the columns a report reads
    mark: str                # a table with this column and not all of ``need`` is told what it lacks


# the columns a table of each kind has (the ones a report reads, not one telltale column: a laps
# --compare-out table also has half_lap, and `classify predict --features` output or a truth table
# also has label); the first kind whose columns a table has is its kind
TABLE_COLUMNS = (TableColumns("laps", ("half_lap", "t_start_ns", "t_end_ns", "speed_mps"), "half_lap"),
                 TableColumns("activities", ("window", "label", "t_start_ns", "t_end_ns"), "label"),
                 TableColumns("spectra", ("scope", "signal", "freq_hz", "psd"), "freq_hz"),
                 TableColumns("stats", ("scope", "signal", "sd", "psd_transition_hz"), "scope"),
                 TableColumns("daily", ("date", "wear_h", "valid_day"), "wear_h"))
JSON_FORMATS = {"headmon-calibration": "cal", "headmon-activity-model": "model"}


def _mcap_kind(path, readers=None) -> str | None:
    """The kind of an MCAP by its topics (and a calibration metadata for imu)."""
    f = _stage_file(path, readers)
    topics = f.topics
    if "/speed" in topics:
        return "speed"
    if "/orientation" in topics or "/accel_world" in topics:
        return "fused"
    if "/imu" in topics or "/imu_raw" in topics:
        return "imu" if "calibration" in f.metadata else "raw"
    return None


def _table_kind(path) -> str | None:
    """The kind of a Parquet or CSV table by its columns (:data:`TABLE_COLUMNS`)."""
    cols = _columns(path)
    return next((t.kind for t in TABLE_COLUMNS if set(t.need) <= cols), None)


def _json_kind(path: Path) -> str | None:
    """The kind of a JSON file by its ``format`` (a noise file: "noise" in it, or in the file name)."""
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: not a JSON file ({e})") from e
    if not isinstance(d, dict):
        return None
    fmt = str(d.get("format", ""))
    if fmt in JSON_FORMATS:
        return JSON_FORMATS[fmt]
    if "noise" in fmt or (not fmt and "noise" in path.stem.lower()):
        return "noise"
    return None


def detect_kind(path, readers=None) -> str | None:
    """The kind of one input file (see the module doc), or None when it is none of them;
    ``readers``: see :func:`_stage_file`."""
    path = Path(path)
    suf = path.suffix.lower()
    if suf == ".mcap":
        return _mcap_kind(path, readers)
    if suf in (".parquet", ".csv"):
        return _table_kind(path)
    if suf == ".json":
        return _json_kind(path)
    return None


@dataclass
class Session:
    """The inputs of one session (one recording's stage outputs)."""

    name: str
    paths: dict = field(default_factory=dict)  # kind -> Path
    extra: dict = field(default_factory=dict)  # kind -> [Path]: more fused files (other methods) of the recording
    #: path -> StageFile of the MCAP inputs opened so far (shared by the sessions of one report:
    #: each file is opened once, from detecting its kind to the last section)
    readers: dict = field(default_factory=dict, repr=False)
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
        return _stage_file(self.paths[kind], self.readers)

    def extra_stages(self, kind):
        """StageFiles of the further inputs of a kind (other fusion methods of one recording)."""
        return [_stage_file(p, self.readers) for p in self.extra.get(kind, [])]

    def table(self, kind):
        """The pyarrow Table of a Parquet kind (cached)."""
        if kind not in self.paths:
            return None
        key = ("table", kind)
        if key not in self._cache:
            from headmon.mcapio.tables import read_table
            self._cache[key] = read_table(self.paths[kind], hint=TABLE_HINT)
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

    def no_gyroscope(self) -> bool:
        """The recording has no gyroscope (:func:`headmon.fuse.tilt.no_gyroscope` of its fused, else
        its calibrated or raw file), asked once per session (a read of /imu's first samples)."""
        if "no_gyro" not in self._cache:
            from headmon.fuse.tilt import no_gyroscope
            f = self.stage("fused")
            if f is None:
                _, f = self.imu_source()
            self._cache["no_gyro"] = f is not None and no_gyroscope(f)
        return self._cache["no_gyro"]

    def t0_ns(self) -> int:
        """The session's time origin: the earliest start of its MCAP inputs (or of its tables)."""
        if "t0" not in self._cache:
            starts = []
            for k in MCAP_KINDS:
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


def _expand(inputs) -> list[tuple[Path, bool]]:
    """``(path, explicit)`` of every input: a folder's stage outputs (not explicit), a file as named (explicit)."""
    out: list[tuple[Path, bool]] = []
    for p in inputs:
        p = Path(p)
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.is_file() and q.suffix.lower() in SUFFIXES
                           and not q.name.startswith("."))
            # a table exported beside its Parquet (`headmon export laps.parquet -o laps.csv`) is the
            # same table: the Parquet (with its provenance) stands for both
            files = [q for q in files if not (q.suffix.lower() == ".csv" and q.with_suffix(".parquet") in files)]
            if not files:
                raise InputError(f"{p}: folder holds no stage outputs (.mcap, .parquet, .csv, .json)")
            out.extend((q, False) for q in files)
        elif p.exists():
            out.append((p, True))
        else:
            raise InputError(f"{p}: no such file or folder")
    return out


def _stage_inputs(inputs, readers=None):
    """``(path, kind)`` for every stage output among ``inputs`` (files, and folders expanded).

    A file named on the command line must be a stage output (else a clear error); a
    folder's other files are passed over, so a recordings folder can hold anything else.
    Yields ``(path, kind, explicit)``: explicit when named on the command line.
    """
    for p, explicit in _expand(inputs):
        try:
            kind = detect_kind(p, readers)
        except InputError:
            if explicit:
                raise
            continue
        if kind is None:
            if explicit:
                raise InputError(f"{p}: not a headmon stage output that a report can show{_what_it_is(p)} (expected "
                                 "raw/imu/fused/speed MCAP, laps, activities, stats, spectra or daily table "
                                 "(Parquet or CSV), or a calibration, noise or model JSON)")
            continue
        yield p, kind, explicit


def _what_it_is(path) -> str:
    """A hint naming a known non-report table, or the columns a table of a report's kind lacks
    ('' when unknown)."""
    if Path(path).suffix.lower() not in (".parquet", ".csv"):
        return ""
    try:
        cols = _columns(path)
    except InputError:  # only a hint
        return ""
    if {"half_lap", "phase", "distance_m"} <= cols:
        return ": it is a `laps --compare-out` table; give laps.parquet"
    if {"window", "label"} <= cols:
        return (": it is a `classify predict --features` table (no window times); give the activities.parquet of "
                "`classify predict FUSED.mcap`")
    if {"t_ns", "quat_w"} <= cols:
        return ": it is a simulator truth table; give the session's stage outputs"
    for kind, need, mark in TABLE_COLUMNS:
        if mark in cols:
            return (f": a {kind} table needs columns {', '.join(need)} and it has no "
                    f"{', '.join(c for c in need if c not in cols)}")
    return ""


def _time_range(kind, path, readers=None):
    if kind in MCAP_KINDS:
        return _stage_file(path, readers).time_range
    if kind in ("laps", "activities"):
        from headmon.mcapio.tables import read_table
        tb = read_table(path, columns=["t_start_ns", "t_end_ns"], hint=TABLE_HINT)
        if tb.num_rows == 0:
            return None
        import pyarrow.compute as pc
        return int(pc.min(tb.column("t_start_ns")).as_py()), int(pc.max(tb.column("t_end_ns")).as_py())
    if kind in ("stats", "spectra", "daily"):
        # `headmon stats` stamps the time range it covered in its "headmon" metadata (Parquet only)
        from headmon.mcapio.tables import read_table
        try:
            v = json.loads((read_table(path, rows=0).schema.metadata or {}).get(b"headmon", b"{}"))
            a, b = int(v["t_start_ns"]), int(v["t_end_ns"])
        except (ValueError, KeyError, TypeError, AttributeError):
            return None
        return (a, b) if b >= a else None
    return None


def _mcap_parents(path, readers=None) -> tuple[set[str], list[str]]:
    """(sha256s, paths) of the inputs an MCAP's ``provenance`` metadata lists."""
    shas: set[str] = set()
    paths: list[str] = []
    prov = _stage_file(path, readers).metadata.get("provenance") or {}
    for i in prov.get("inputs", []) if isinstance(prov, dict) else []:
        if isinstance(i, dict):
            if i.get("sha256"):
                shas.add(i["sha256"])
            if i.get("path"):
                paths.append(str(i["path"]))
    return shas, paths


def _add_named_inputs(v: dict, shas: set[str], paths: list[str]) -> None:
    """Add the inputs a table's JSON metadata record names (``input``, ``inputs`` or ``source``: a
    path, or a dict with a path and maybe a sha256, or a list of them) to ``shas`` and ``paths``."""
    for k in ("input", "inputs", "source"):   # stats names its fused input "source"
        x = v.get(k)
        for y in (x if isinstance(x, list) else [x]):
            if isinstance(y, str):
                paths.append(y)
            elif isinstance(y, dict) and y.get("path"):
                paths.append(str(y["path"]))
                if y.get("sha256"):
                    shas.add(y["sha256"])


def _table_parents(path) -> tuple[set[str], list[str]]:
    """(sha256s, paths) of the inputs a table's schema metadata names (``headmon``, ``input`` or
    ``provenance``: a path, or a JSON record of them)."""
    from headmon.mcapio.tables import read_table
    shas: set[str] = set()
    paths: list[str] = []
    meta = read_table(path, rows=0).schema.metadata or {}   # a CSV table has none: no links
    for key in (b"headmon", b"input", b"provenance"):
        raw = meta.get(key)
        if not raw:
            continue
        try:
            v = json.loads(raw)
        except ValueError:
            v = raw.decode(errors="replace")
        if isinstance(v, str):
            paths.append(v)
        elif isinstance(v, dict):
            _add_named_inputs(v, shas, paths)
    return shas, paths


def _parents(kind, path, readers=None) -> tuple[set[str], list[str]]:
    """(sha256s, paths) of the inputs a stage output says it was made from."""
    if kind in MCAP_KINDS:
        return _mcap_parents(path, readers)
    if kind in TABLE_KINDS:
        return _table_parents(path)
    return set(), []


def _common_name(paths):
    """NAME of files named NAME.kind.ext (``skate.fused.mcap``), else their common folder's name."""
    names = {Path(p).name.split(".")[0] for p in paths if len(Path(p).name.split(".")) >= 3}
    if len(names) == 1:
        return names.pop()
    parents = {Path(p).parent.name for p in paths}
    if len(parents) == 1 and parents != {""}:
        return parents.pop()
    return None



@dataclass
class _Input:
    """One stage output among a report's inputs: what :func:`split_sessions` groups by."""

    path: Path
    kind: str
    sha: str                                # its sha256 (what a later stage's provenance names)
    range: tuple[int, int] | None           # its time range, ns (None: untimed or empty)
    links: tuple[set[str], list[str]]       # (sha256s, paths) of the inputs it was made from
    explicit: bool                          # named on the command line (not found in a folder)
    recording: tuple[str, int] | None = None   # (device id, its session id): one device's one recording


class _Groups:
    """Union-find over the timed inputs (by index): the inputs that form one session."""

    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, a: int) -> int:
        """The representative of ``a``'s group (halving the path on the way)."""
        parent = self.parent
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    def join(self, a: int, b: int) -> None:
        """Put ``a``'s group into ``b``'s."""
        self.parent[self.find(a)] = self.find(b)

    def groups(self) -> list[list[int]]:
        """The groups, each in index order, ordered by their first index."""
        g: dict[int, list[int]] = {}
        for k in range(len(self.parent)):
            g.setdefault(self.find(k), []).append(k)
        return sorted(g.values(), key=lambda ks: min(ks))


def _read_inputs(inputs: list[Path], readers: dict) -> list[_Input]:
    """Every stage output among ``inputs`` with its sha256, time range and provenance links; an
    input given twice, or inputs holding none, are refused."""
    from headmon.mcapio import file_sha256
    items = []
    seen = set()
    for p, kind, explicit in _stage_inputs(inputs, readers):
        key = p.resolve()
        if key in seen:
            raise InputError(f"{p}: given twice")
        seen.add(key)
        items.append(_Input(path=p, kind=kind, sha=file_sha256(p), range=_time_range(kind, p, readers),
                            links=_parents(kind, p, readers), explicit=explicit,
                            recording=_recording(kind, p, readers)))
    if not items:
        raise InputError(f"no stage outputs among {', '.join(map(str, inputs))}")
    return items


def _recording(kind: str, path: Path, readers: dict) -> tuple[str, int] | None:
    """(device id, session id) of an MCAP whose ``device`` metadata has both (a device's own
    recording: the SD log's session, kept by every stage after ingest); None otherwise."""
    if kind not in MCAP_KINDS:
        return None
    dev = _stage_file(path, readers).metadata.get("device")
    if not isinstance(dev, dict):
        return None
    device_id, session_id = dev.get("device_id"), dev.get("session_id")
    if not isinstance(device_id, str) or not device_id or isinstance(session_id, bool) or not isinstance(session_id, int):
        return None
    return device_id, session_id


def _link_by_recording(timed: list[_Input], uf: _Groups, linked: set[int]) -> None:
    """Join the MCAPs of one device's one recording (the same device and session id), though no
    provenance links them: a raw.mcap given with the fused.mcap made from it through an imu.mcap
    that is not among the inputs. Two recordings at the same time (a skating session and an
    activity session simulated on one clock, two headsets) then stay apart without a guess.
    The files must also overlap in time: some devices reuse a session id (an Axivity's is set by
    whoever configures it, often the same for every recording of a study)."""
    seen: dict[tuple[str, int], list[int]] = {}
    for k, it in enumerate(timed):
        if it.recording is None:
            continue
        for j in seen.setdefault(it.recording, []):
            if _overlap_ns(timed[j], it) > 0:
                uf.join(j, k)
                linked.update((j, k))
        seen[it.recording].append(k)


def _link_by_provenance(timed: list[_Input], uf: _Groups) -> set[int]:
    """Join the files one names as its input (by sha256 or path), and the outputs of one parent
    that is not among the inputs (laps and stats of one fused.mcap); returns the linked indexes."""
    by_sha = {it.sha: k for k, it in enumerate(timed)}
    by_path: dict[str, int] = {}
    for k, it in enumerate(timed):
        by_path[str(it.path)] = k
        by_path[str(it.path.resolve())] = k
    linked: set[int] = set()
    shared_parent: dict[tuple[str, str], int] = {}   # outputs of one parent not among the inputs
    for k, it in enumerate(timed):
        shas, paths = it.links
        for j in [by_sha.get(h) for h in shas] + [by_path.get(q, by_path.get(str(Path(q).resolve()))) for q in paths]:
            if j is not None and j != k:
                uf.join(j, k)
                linked.update((j, k))
        for key in [("sha", h) for h in shas] + [("path", str(Path(q).resolve())) for q in paths]:
            j = shared_parent.setdefault(key, k)
            if j != k and timed[j].kind != it.kind:
                uf.join(j, k)
                linked.update((j, k))
    return linked


def _overlap_ns(a: _Input, b: _Input) -> int:
    """How long (ns) the time ranges of two files overlap (0 when one is untimed or they do not)."""
    if a.range is None or b.range is None:
        return 0
    return max(0, min(a.range[1], b.range[1]) - max(a.range[0], b.range[0]))


def _group_overlap(k: int, g: list[int], timed: list[_Input]) -> tuple[int, int | None]:
    """(overlap in ns, index) of the file of group ``g`` (not ``k``) that overlaps file ``k`` most."""
    best, best_ov = None, 0
    for j in g:
        ov = _overlap_ns(timed[k], timed[j]) if j != k else 0
        if ov > best_ov:
            best, best_ov = j, ov
    return best_ov, best


def _most_overlapping(timed: list[_Input], linked: set[int], groups: list[list[int]]) -> tuple[int, int] | None:
    """(unlinked file, first index of the group it joins) of the largest time overlap between an
    unlinked file and a group that shares no kind with the file's own group (one of each kind per
    session: the join moves the file's whole group); None when no such pair overlaps."""
    best, best_ov = None, 0
    for k in range(len(timed)):
        if k in linked or timed[k].range is None:
            continue
        own = next(g for g in groups if k in g)
        kinds = {timed[j].kind for j in own}
        for g in groups:
            if g is own or any(timed[j].kind in kinds for j in g):
                continue
            ov, _j = _group_overlap(k, g, timed)
            if ov > best_ov:
                best, best_ov = (k, g[0]), ov
    return best


def _join_by_overlap(timed: list[_Input], linked: set[int], uf: _Groups) -> None:
    """Unlinked files join the group they overlap most in time (one of each kind per session), the
    largest overlap first (so the result does not depend on the order of the inputs); then
    :func:`_refuse_guesses`."""
    while (pair := _most_overlapping(timed, linked, uf.groups())) is not None:
        uf.join(*pair)
    _refuse_guesses(timed, linked, uf.groups())


def _refuse_guesses(timed: list[_Input], linked: set[int], groups: list[list[int]]) -> None:
    """An unlinked file that overlaps another session (one without a file of its kind) as much as
    its own is not placed by a guess: one clear error naming both (several headsets recording one
    training session start and end together)."""
    for g in groups:
        for k in g:
            if k in linked or timed[k].range is None or len(g) == 1:
                continue
            own_ov, own_j = _group_overlap(k, g, timed)
            for h in groups:
                if h is g or any(timed[j].kind == timed[k].kind for j in h):
                    continue
                ov, j = _group_overlap(k, h, timed)
                if j is not None and ov >= own_ov:
                    from headmon.report.util import duration
                    raise InputError(
                        f"{timed[k].path}: overlaps {timed[own_j].path if own_j is not None else 'its session'} and "
                        f"{timed[j].path} alike in time ({duration(own_ov / 1e9)} and {duration(ov / 1e9)}) and no "
                        "provenance links it to either, so which recording it belongs to would be a guess; give it "
                        "with its own recording's files only, or use the Parquet its command wrote (which names "
                        "its input)")


def _kept_groups(timed: list[_Input], uf: _Groups) -> list[list[int]]:
    """The groups that are sessions: a folder's stray files are skipped with a warning (see
    :func:`_unnamed_stray`), unless that would leave none."""
    import warnings
    kept = []
    for g in uf.groups():
        reason = _unnamed_stray(g, timed, uf.groups())
        if reason:
            warnings.warn(reason, HeadmonWarning, stacklevel=3)   # at split_sessions' caller
            continue
        kept.append(g)
    if not kept and timed:
        kept = uf.groups()
    return kept


def _sessions_of(kept: list[list[int]], timed: list[_Input], readers: dict) -> list[Session]:
    """A Session per group (unnamed yet): a further fused file is another fusion method, a
    further file of another kind an error; one empty Session when there is no group."""
    sessions = []
    for g in kept:
        s = Session(name="", readers=readers)
        for j in g:
            it = timed[j]
            if it.kind == "fused" and "fused" in s.paths:
                s.extra.setdefault("fused", []).append(it.path)   # another fusion method, overlaid
                continue
            if it.kind in s.paths:
                raise InputError(f"{it.path}: a second {it.kind} input of one recording (first: "
                                 f"{s.paths[it.kind]}); a report shows each recording once — use --compare A B "
                                 "for two sessions")
            s.paths[it.kind] = it.path
        sessions.append(s)
    return sessions or [Session(name="", readers=readers)]


def _add_shared(items: list[_Input], sessions: list[Session]) -> None:
    """Calibration and noise files join every session with IMU data, a model every session with
    activities (else the first session)."""
    for it in items:
        if it.kind not in SHARED_KINDS:
            continue
        want = ("activities",) if it.kind == "model" else ("raw", "imu", "fused")
        targets = [s for s in sessions if any(k in s.paths for k in want)] or sessions[:1]
        for s in targets:
            if it.kind in s.paths:
                raise InputError(f"{it.path}: a second {it.kind} input (first: {s.paths[it.kind]})")
            s.paths[it.kind] = it.path


def _name_sessions(sessions: list[Session], inputs: list[Path]) -> None:
    """Name each session: its files' common name (:func:`_common_name`), the one input's name, else
    "session K"; a repeated name gets the session's number."""
    names: list[str] = []
    for k, s in enumerate(sessions):
        n = _common_name([s.paths[x] for x in s.kinds if x not in SHARED_KINDS] or list(s.paths.values()))
        if n is None and len(inputs) == 1:
            n = inputs[0].name if inputs[0].is_dir() else (inputs[0].parent.name or inputs[0].stem)
        n = n or f"session {k + 1}"
        while n in names:
            n = f"{n} ({k + 1})"
        names.append(n)
        s.name = n


def split_sessions(inputs) -> list[Session]:
    """Sessions of a mixed set of inputs (see the module doc); one Session when all belong together."""
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise InputError("no inputs given; pass stage outputs (raw.mcap, fused.mcap, laps.parquet, ...) or a folder")
    readers: dict = {}   # each MCAP opened once: its kind, time range, provenance, then the sections
    items = _read_inputs(inputs, readers)
    timed = [i for i in items if i.kind not in SHARED_KINDS]
    uf = _Groups(len(timed))
    linked = _link_by_provenance(timed, uf)
    _link_by_recording(timed, uf, linked)
    _join_by_overlap(timed, linked, uf)
    _join_untimed_tables(timed, linked, uf)
    sessions = _sessions_of(_kept_groups(timed, uf), timed, readers)
    _add_shared(items, sessions)
    _name_sessions(sessions, inputs)
    return sessions


def _labels_of(path):
    from headmon.mcapio.tables import read_table
    tb = read_table(path, columns=["label"], hint=TABLE_HINT)
    return {str(x) for x in tb.column("label").to_pylist()}


def _scopes_of(path):
    from headmon.mcapio.tables import read_table
    tb = read_table(path, columns=["scope"], hint=TABLE_HINT)
    return {str(x) for x in tb.column("scope").to_pylist()}


def _join_untimed_tables(timed: list[_Input], linked: set[int], uf: _Groups) -> None:
    """Unlinked stats join the session whose activities name their scopes (else the only one with
    a fused file); unlinked spectra join the session holding stats (see the module doc)."""
    for kind in ("stats", "spectra"):
        for k, it in enumerate(timed):
            if it.kind != kind or k in linked:
                continue
            gs = [g for g in uf.groups() if k not in g and not any(timed[j].kind == kind for j in g)]
            best = None
            if kind == "spectra":
                with_stats = [g for g in gs if any(timed[j].kind == "stats" for j in g)]
                best = with_stats[0] if len(with_stats) == 1 else None
            if best is None:
                scopes = _scopes_of(it.path) - {"all"}
                if scopes:
                    hits = [g for g in gs for j in g if timed[j].kind == "activities"
                            and scopes <= _labels_of(timed[j].path)]
                    best = hits[0] if len(hits) == 1 else None
            if best is None:
                fused = [g for g in gs if any(timed[j].kind == "fused" for j in g)]
                best = fused[0] if len(fused) == 1 else (gs[0] if len(gs) == 1 else None)
            if best is not None:
                uf.join(k, best[0])


def _unnamed_stray(g: list[int], timed: list[_Input], all_groups: list[list[int]]) -> str:
    """Why group ``g`` is not a session the report can name ('' when it is): all of its files
    come from a folder, none is named NAME.kind.ext, and another group of that folder is its
    session."""
    files = [timed[j] for j in g]
    if any(f.explicit for f in files) or _stem_name([f.path for f in files]):
        return ""
    folders = {f.path.parent for f in files}
    others = [h for h in all_groups if h != g and any(timed[j].path.parent in folders for j in h)]
    if not others:
        return ""
    size = (len(g), -min(g))
    if all((len(h), -min(h)) < size for h in others):
        return ""      # the largest group of the folder is the folder's session
    return (f"skipped {', '.join(str(f.path) for f in files)}: not part of a session the report can name (no "
            "provenance link to, and no time overlap with, the other files of its folder); name it on the command "
            "line to show it")


def _stem_name(paths):
    names = {Path(p).name.split(".")[0] for p in paths if len(Path(p).name.split(".")) >= 3}
    return names.pop() if len(names) == 1 else None


def gather(inputs, name=None) -> Session:
    """A :class:`Session` from files and folders; each kind at most once."""
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise InputError("no inputs given; pass stage outputs (raw.mcap, fused.mcap, laps.parquet, ...) or a folder")
    if name is None:
        first = inputs[0]
        name = first.name if first.is_dir() else (first.parent.name or first.stem)
    s = Session(name=name)
    for p, kind, _explicit in _stage_inputs(inputs, s.readers):
        if kind in s.paths:
            raise InputError(f"{p}: a second {kind} input (first: {s.paths[kind]}); a report shows one session — "
                             "use --compare A B for two sessions")
        s.paths[kind] = p
    if not s.paths:
        raise InputError(f"no stage outputs among {', '.join(map(str, inputs))}")
    return s
