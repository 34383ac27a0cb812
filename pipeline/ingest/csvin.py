"""CSV exports of other devices: x-io style headers with the unit in each column name.

``Time (s), Gyroscope X (deg/s), ..., Accelerometer X (g), ..., Magnetometer X (uT)`` is read as
it is. A column name is ``QUANTITY AXIS (UNIT)`` (brackets ``[...]`` work too); quantities and
units recognised:

============  ===============================================================
time          s, ms, us (µs), ns; ``samples`` (a sample counter, needs a rate)
accelerometer g, mg, m/s^2 (m/s², m/s2)
gyroscope     deg/s (°/s, dps), rad/s, mdps
magnetometer  uT (µT), nT, mT, T, gauss (G, Ga), mgauss (mG)
============  ===============================================================

Other headers are mapped with ``columns``: comma-separated ``FIELD=COLUMN[@UNIT]`` where
FIELD is ``time``, ``accel_x`` ... ``mag_z``, or ``accel``/``gyro``/``mag`` with three column
names separated by ``;`` (e.g. ``time=n_samples@samples,accel=acc_x;acc_y;acc_z@m/s^2``); a
leading ``-`` negates a column (``accel=acc_pa;acc_ml;-acc_si@m/s^2``: an axis that points the
other way).

Layout checks on the file's head, before anything is written (:meth:`CsvSource._prescan`):
rows of several sensors (repeated or backward time stamps, and a column of a few values that
changes where the time does, like eargait's ``side``) are refused naming that column unless
``where=(COLUMN, VALUE)`` selects one; the rate the time column implies must be plausible
(:mod:`headmon.ingest.plausible`). A clock that starts again later in the file is refused at
its line. A ``# headmon {...}`` first line (``headmon export``) gives back the device facts,
and a ``sample_index`` column the device's sample counter.

Times: ``t_ns = start_time_ns + time`` (the file's own times are kept, jitter included).
x-io exports count time from the start of the recording, so with no start time given the
recording starts at the Unix epoch (1970-01-01T00:00:00Z, ``DEFAULT_EPOCH_NS = 0``); an
absolute Unix-time column therefore comes through unchanged. The sample index is the data
row number (0 = first row). A missing magnetometer is written as NaN.

The file is read in blocks (pyarrow's streaming CSV reader), so its length does not matter.
"""
from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from headmon.errors import ConfigError, InputError

DEFAULT_EPOCH_NS = 0
SEGMENT_GAP_NS = 10_000_000_000   # a clock reset's new segment starts this long after the row before (> fuse --max-gap)
G = 9.80665

QUANTITIES = {
    "time": ("time", "timestamp", "t", "time stamp", "log time ns", "log time"),  # log_time_ns: `headmon export`
    "accel": ("accelerometer", "acceleration", "accel", "acc", "linear acceleration"),
    "gyro": ("gyroscope", "gyro", "gyr", "angular velocity", "angular rate", "rate of turn"),
    "mag": ("magnetometer", "magnetic field", "mag", "magnetic flux density"),
}
_Q_LOOKUP = {alias: q for q, aliases in QUANTITIES.items() for alias in aliases}

# unit -> factor to SI (ns for time, m/s^2, rad/s, uT)
UNITS: dict[str, dict[str, float | str | None]] = {
    "time": {"s": 1e9, "sec": 1e9, "seconds": 1e9, "ms": 1e6, "us": 1e3, "µs": 1e3, "μs": 1e3, "ns": 1.0,
             "samples": None, "iso": "iso", "iso8601": "iso", "iso-8601": "iso"},
    "accel": {"g": G, "mg": G / 1000, "m/s^2": 1.0, "m/s²": 1.0, "m/s2": 1.0, "ms^-2": 1.0, "m/sec^2": 1.0,
              "ms-2": 1.0, "m/s/s": 1.0, "m·s^-2": 1.0, "m*s^-2": 1.0},
    "gyro": {"deg/s": math.pi / 180, "°/s": math.pi / 180, "dps": math.pi / 180, "degrees/s": math.pi / 180,
             "rad/s": 1.0, "mdps": math.pi / 180 / 1000, "rads^-1": 1.0, "rads-1": 1.0, "rad/sec": 1.0,
             "rad·s^-1": 1.0, "degs^-1": math.pi / 180, "°s^-1": math.pi / 180, "deg/sec": math.pi / 180},
    "mag": {"ut": 1.0, "µt": 1.0, "μt": 1.0, "microtesla": 1.0, "nt": 1e-3, "mt": 1e3, "t": 1e6,
            "gauss": 100.0, "g": 100.0, "ga": 100.0, "mgauss": 0.1, "mg": 0.1},
}
_NAME_RE = re.compile(r"^\s*#?\s*(?P<name>.*?)\s*[\(\[](?P<unit>[^\)\]]*)[\)\]]\s*$")
#: one batch of a source: t_ns (int64), sample index (int64), accel, gyro, mag (n, 3) in SI
Batch = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class BadRow(NamedTuple):
    """A malformed row the parser skipped, stamped (:meth:`CsvSource._stamp_bad_rows`): its
    file line, the columns expected and got, and the time and sample index of its event."""
    line: int
    expected: int
    got: int
    t_ns: int
    sample_index: int


FIELDS = ["accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z", "mag_x", "mag_y", "mag_z"]


@dataclass
class ColumnSpec:
    column: str | None       # None: time from the row number (no time column, --rate)
    unit: str
    factor: float | None
    sign: float = 1.0        # -1: a leading '-' in --columns (an axis that points the other way)
    iso: bool = False        # time: ISO-8601 strings (absolute UTC times), read as text


def _column(spec: ColumnSpec) -> str:
    """A sensor's column (only time may have none: the row number at --rate)."""
    assert spec.column is not None, spec
    return spec.column


def _factor(spec: ColumnSpec) -> float:
    """A sensor column's factor to SI (a sensor's units all have one; only time's ``samples`` has none)."""
    assert spec.factor is not None, spec
    return spec.factor


def _norm_unit(q: str, unit: str) -> str:
    """``[rad s^-1]``, ``m s^-2``, ``m/s²``: spaces out, lower case, ``²`` as ``^2``."""
    return unit.strip().replace(" ", "").replace("²", "^2").replace("⁻¹", "^-1").replace("⁻²", "^-2").lower()


def _is_iso_unit(unit: str) -> bool:
    return UNITS["time"].get(_norm_unit("time", unit)) == "iso"


def _quantity_of_unit(unit: str) -> str | None:
    """The one quantity a unit belongs to (``rad s^-1``: gyro), None when it is several'
    (``g``: accelerometer or gauss) or none."""
    u = _norm_unit("", unit)
    qs = [q for q in ("accel", "gyro", "mag") if u in UNITS[q]]
    return qs[0] if len(qs) == 1 else None


def _unit_factor(q: str, unit: str, where: str) -> float | None:
    u = _norm_unit(q, unit)
    table = UNITS[q]
    if u in table and table[u] == "iso":
        return 1.0          # ns, the strings parsed (ColumnSpec.iso)
    if u not in table:
        known = ", ".join(k for k in table if k.isascii())
        raise InputError(f"{where}: unknown unit '{unit}' for {q}; known: {known} "
                         f"(or map the column with --columns FIELD=COLUMN@UNIT)")
    factor = table[u]
    assert not isinstance(factor, str), factor    # "iso" is the only text, handled above
    return factor


def parse_header(names: list[str], path) -> dict[str, ColumnSpec]:
    """Map x-io style column names to fields; raises InputError on unknown units."""
    out: dict[str, ColumnSpec] = {}
    if "sample_index" in names:   # `headmon export`'s device sample counter comes back as it was
        out["index"] = ColumnSpec("sample_index", "", 1.0)
    for col in names:
        m = _NAME_RE.match(col)
        if not m:
            continue
        name, unit = m.group("name").lower().replace("_", " ").replace("-", " ").split(), m.group("unit")
        if not name:
            continue
        axis = None
        if name[-1] in ("x", "y", "z") and len(name) > 1:
            axis, name = name[-1], name[:-1]
        q = _Q_LOOKUP.get(" ".join(name))
        if q is None and axis is not None:
            # a name we do not know with a unit only one quantity has: EuRoC's w_RS_S_x [rad s^-1]
            q = _quantity_of_unit(unit)
        if q is None:
            continue
        where = f"{path}: line 1: column '{col}'"
        if q == "time":
            if axis is None and "time" not in out:
                out["time"] = ColumnSpec(col, unit, _unit_factor("time", unit, where), iso=_is_iso_unit(unit))
            continue
        if axis is None:
            continue
        out[f"{q}_{axis}"] = ColumnSpec(col, unit, _unit_factor(q, unit, where))
    return out


def parse_columns_option(spec: str, names: list[str], path) -> dict[str, ColumnSpec]:
    """Parse ``--columns`` (see module docstring) against the file's column names."""
    out: dict[str, ColumnSpec] = {}
    for item in [s for s in spec.split(",") if s.strip()]:
        if "=" not in item:
            raise InputError(f"--columns: '{item}' is not FIELD=COLUMN[@UNIT]")
        field, rest = (s.strip() for s in item.split("=", 1))
        cols, _, unit = rest.rpartition("@") if "@" in rest else (rest, "", "")
        if field in ("accel", "gyro", "mag"):
            parts = [c.strip() for c in cols.split(";")]
            if len(parts) != 3:
                raise InputError(f"--columns: {field}= needs three columns separated by ';', got '{cols}'")
            targets = [(f"{field}_{a}", c) for a, c in zip("xyz", parts)]
        elif field == "time" or field in FIELDS:
            targets = [(field, cols.strip())]
        else:
            raise InputError(f"--columns: unknown field '{field}'; use time, accel, gyro, mag or {', '.join(FIELDS)}")
        for f, c in targets:
            sign = 1.0
            if c not in names and c[:1] in "-+" and c[1:].strip() in names:
                sign, c = (-1.0 if c[0] == "-" else 1.0), c[1:].strip()
            if c not in names:
                raise InputError(f"{path}: line 1: no column '{c}' (for {f}); columns are: {', '.join(names)}"
                                 + (" (a leading '-' negates a column: accel=ax;ay;-az)" if c[:1] in "-+" else ""))
            q = "time" if f == "time" else f.split("_")[0]
            if not unit:
                m = _NAME_RE.match(c)
                u = m.group("unit") if m else None
                if u is None:
                    raise InputError(f"--columns: give the unit of '{c}' as {f}={c}@UNIT")
            else:
                u = unit
            out[f] = ColumnSpec(c, u, _unit_factor(q, u, f"--columns {f}={c}"), sign,
                                iso=q == "time" and _is_iso_unit(u))
    return out


HEADMON_COMMENT = "# headmon "   # `headmon export`'s first line: the session facts as JSON


def _split(line: str) -> tuple[str, list[str]]:
    """The delimiter of one line (the most frequent of tab, comma, semicolon) and its fields."""
    import csv
    delim = max(["\t", ",", ";"], key=line.count)
    return delim, [f.strip() for f in next(csv.reader([line], delimiter=delim))] if line else []


def _numberish(v: str) -> bool:
    v = v.strip()
    if not v:
        return True          # an empty field is a missing value, not a name
    try:
        float(v)
        return True
    except ValueError:
        return bool(_ISO_RE.match(v))


_ISO_RE = re.compile(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(:\d{2}(\.\d+)?)?\s*(Z|[+-]\d{2}:?\d{2})?$")
HEADER_SEARCH_LINES = 200    # lines before the header (an export's preamble) searched for it


def _find_header(lines: list[str]) -> int | None:
    """Index of the header line: the first line of names (mostly not numbers, at least two
    fields) followed by rows with as many fields, mostly numbers; None if there is none."""
    for i in range(min(len(lines), HEADER_SEARCH_LINES)):
        cand = lines[i].lstrip("#").strip() if not lines[i].startswith(HEADMON_COMMENT) else ""
        delim, names = _split(cand)
        if len(names) < 2 or sum(not _numberish(n) for n in names) < 0.5 * len(names):
            continue
        rows = [_split(ln)[1] if _split(ln)[0] == delim else [] for ln in lines[i + 1:i + 6] if ln.strip()]
        if rows and all(len(r) == len(names) and sum(map(_numberish, r)) >= 0.5 * len(r) for r in rows):
            return i
    return None


HEADER_BYTES = 1 << 16    # the head of the file the header is looked for in


def head_bytes(path: Path) -> bytes:
    """The file's first bytes, all that the header search and the layout checks look at (the
    larger of ``HEADER_BYTES`` and :attr:`CsvSource.PRESCAN_BYTES`)."""
    with open(path, "rb") as fh:
        return fh.read(max(HEADER_BYTES, CsvSource.PRESCAN_BYTES))


def _read_header_line(path: Path, skip_rows: int | None = None,
                      head: bytes | None = None) -> tuple[list[str], str, int, dict | None]:
    """Column names, delimiter, the number of lines before the header, and the session facts
    of a ``# headmon {...}`` comment (``headmon export``), if any.

    The header is the first line of names (mostly not numbers) followed by data rows with as
    many fields (mostly numbers): a preamble before it (Xsens MT Manager's ``// ...`` lines,
    an app's title) is skipped, and a ``#`` before the names (EuRoC's ``#timestamp [ns],...``)
    is not part of the first name. ``skip_rows``: the header is that line (0-based) instead.
    ``head``: the file's first bytes (:func:`head_bytes`) when they are read already."""
    if head is None:
        with open(path, "rb") as fh:
            head = fh.read(HEADER_BYTES)
    text = head[:HEADER_BYTES].decode("utf-8-sig", errors="replace")
    lines = text.splitlines()
    facts = None
    if lines and lines[0].startswith(HEADMON_COMMENT):
        import json
        try:
            facts = json.loads(lines[0][len(HEADMON_COMMENT):])
        except ValueError:
            raise InputError(f"{path}: line 1: the '# headmon' comment is not valid JSON (an edited "
                             f"export? remove the line to read the file as a plain CSV)") from None
    if skip_rows is not None:
        if skip_rows >= len(lines):
            raise InputError(f"{path}: --skip-rows {skip_rows}: the file's first {len(lines)} lines hold no header there")
        skip = skip_rows
    else:
        found = _find_header(lines)
        skip = 0 if found is None else found
        if found is None:    # no data rows under any line (a header alone, a short file): as before
            while skip < len(lines) and lines[skip].startswith("#"):
                skip += 1
    first = lines[skip].lstrip("#").strip() if skip < len(lines) else ""
    delim, names = _split(first)
    return names, delim, skip, facts


RESET_LOOKAHEAD = 3      # rows after a backward step that tell a clock reset from a late row


def _resets(t) -> tuple[np.ndarray, int, int]:
    """``t`` with each clock reset (a backward step whose next ``RESET_LOOKAHEAD`` rows stay
    below the time before it) shifted to follow on: (times, resets, late rows). Late rows
    (the rows after them carry on from before) stay where they are."""
    t = np.asarray(t, float).copy()
    resets = late = 0
    for j in np.flatnonzero(np.diff(t) < 0) + 1:
        prev = t[j - 1]
        if t[j] >= prev:
            continue
        nxt = t[j + 1:j + 1 + RESET_LOOKAHEAD]
        if len(nxt) and np.all(nxt < prev):
            step = float(np.median(np.diff(t[max(0, j - 50):j]))) if j > 1 else 0.0
            t[j:] += prev - t[j] + max(step, 0.0)
            resets += 1
        else:
            late += 1
    return t, resets, late


def _iso_ns(v: str) -> float:
    """An ISO-8601 time as Unix ns (float; :func:`_iso_ns_int` exact); NaN if it is not one."""
    x = _iso_ns_int(v)
    return math.nan if x is None else float(x)


def _iso_ns_int(v: str) -> int | None:
    """An ISO-8601 time (UTC without a zone) as Unix ns; None if it is not one."""
    import datetime as _dt
    v = v.strip()
    if not v:
        return None
    v = re.sub(r"\s+([+-]\d{2}:?\d{2})$", r"\1", v).replace("Z", "+00:00")
    try:
        d = _dt.datetime.fromisoformat(v)
    except ValueError:
        return None
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    delta = d - _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
    return (delta.days * 86400 + delta.seconds) * 10**9 + delta.microseconds * 1000


def _text_time_ns(values, iso: bool) -> tuple[np.ndarray, np.ndarray]:
    """Times read as text: ISO-8601 strings, or integer ns in scientific notation
    (``1.403636579758555E+018``, exact through Decimal). (int64 ns, good mask)."""
    from decimal import Decimal, InvalidOperation
    out = np.zeros(len(values), np.int64)
    good = np.zeros(len(values), bool)
    for k, v in enumerate(values):
        if v is None:
            continue
        if iso:
            x = _iso_ns_int(v)
            if x is not None:
                out[k], good[k] = x, True
            continue
        try:
            out[k], good[k] = int(Decimal(v.strip()).to_integral_value()), True
        except (InvalidOperation, ValueError, OverflowError):
            pass
    return out, good


def _num(v: str) -> float:
    try:
        return float(v)
    except ValueError:
        return math.nan


def looks_like_csv(head: bytes) -> bool:
    """A file's first bytes (format detection's) are text whose header line (:func:`_find_header`)
    has a delimiter, by the first 4096 of them."""
    head = head[:4096]
    if not head or b"\0" in head:
        return False
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        return False
    all_lines = text.splitlines()
    at = _find_header(all_lines[:-1] if len(text) == 4096 else all_lines)   # (the last line may be cut)
    lines = [ln for ln in all_lines if not ln.startswith("#")] if at is None else [all_lines[at]]
    first = lines[0] if lines else ""
    return any(d in first for d in ",;\t") and sum(ch.isprintable() or ch in "\t\r\n" for ch in text) > 0.98 * len(text)


class CsvSource:
    """Iterate an x-io style CSV in batches: ``for t_ns, idx, accel, gyro, mag in src.batches(): ...``.

    ``head``: the file's first :func:`head_bytes`, when the caller has read them already (the
    sources of one file's values, ``--split-by``, share one read); else read here.
    ``split_by``: the template of :func:`split_batches` (the reading plan of the sources of the
    column's values): the column is read, no value selected, only the layout checked."""

    def __init__(self, path, columns: str | None = None, start_time_ns: int | None = None,
                 rate_hz: float | None = None, block_bytes: int = 16 << 20, strict: bool = False,
                 where: tuple[str, str] | None = None, trust_units: bool = False, skip_rows: int | None = None,
                 head: bytes | None = None, split_by: str | None = None):
        self.path = Path(path)
        self.strict = strict
        self.where = where
        self.split_by = split_by
        self.trust_units = trust_units
        self.findings: list = []       # plausibility warnings (headmon.ingest.plausible.Finding)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file")
        head = head_bytes(self.path) if head is None else head
        names, self.delimiter, self.comment_lines, self.facts = _read_header_line(self.path, skip_rows, head)
        self.line0 = 2 + self.comment_lines       # file line of data row 0
        if not names or not any(names):
            raise InputError(f"{self.path}: line 1: empty CSV header")
        self.names = names
        self.spec = self._column_spec(columns, rate_hz)
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"--rate {rate_hz}: the sample rate must be a positive number of Hz (e.g. --rate 100)")
        if self.spec["time"].factor is None and rate_hz is None:
            raise InputError(f"{self.path}: the time column '{self.spec['time'].column}' counts samples; "
                             f"give the sample rate with --rate HZ")
        self.rate_hz = rate_hz
        self.start_time_ns = DEFAULT_EPOCH_NS if start_time_ns is None else int(start_time_ns)
        self.start_time_source = "default epoch (1970-01-01T00:00:00Z)" if start_time_ns is None else "--start-time"
        if self.facts and start_time_ns is None:
            self.start_time_source = (self.facts.get("device") or {}).get("start_time_source") or \
                "the export's own Unix times (headmon export)"
        if where is not None and where[0] not in names:
            raise InputError(f"{self.path}: line {self.line0 - 1}: --where {where[0]}={where[1]}: no column "
                             f"'{where[0]}'; columns are: {', '.join(names)}")
        self._prescan(head)
        self.block_bytes = block_bytes
        self._init_counters()

    def _column_spec(self, columns: str | None, rate_hz: float | None) -> dict[str, ColumnSpec]:
        """The header's fields (:func:`parse_header`, then ``--columns``), refused without a time
        column (and no ``--rate``), with a sensor's axes half mapped, or with no accel or gyro."""
        names = self.names
        spec = parse_header(names, self.path)
        if columns:
            spec.update(parse_columns_option(columns, names, self.path))
        if "time" not in spec and rate_hz is not None:
            spec["time"] = ColumnSpec(None, "rows", None)     # no time column: rows evenly spaced at --rate
        if "time" not in spec:
            raise InputError(f"{self.path}: line {self.line0 - 1}: no time column (looked for a column like 'Time (s)' "
                             f"among: {', '.join(names[:12])}); map one with --columns time=COLUMN@s, or, if the "
                             f"rows are evenly spaced, give their rate with --rate HZ")
        for q in ("accel", "gyro", "mag"):
            have = [f"{q}_{a}" in spec for a in "xyz"]
            if any(have) and not all(have):
                missing = [f"{q}_{a}" for a, h in zip("xyz", have) if not h]
                raise InputError(f"{self.path}: line 1: {q} has some axes but not {', '.join(missing)}; "
                                 f"map them with --columns")
        if not any(f"{q}_x" in spec for q in ("accel", "gyro")):
            raise InputError(f"{self.path}: line 1: no accelerometer or gyroscope columns recognised "
                             f"(columns: {', '.join(names[:12])}); map them with --columns")
        return spec

    def _init_counters(self) -> None:
        """What reading counts and carries from one batch to the next, all at zero."""
        self.rows = 0
        self.dropped_backwards = 0
        self.sorted_rows = 0
        self.nan_rows = 0
        self.estimated_rate_hz: float | None = None
        self._first_back_line: int | None = None
        self.time_gaps: list[tuple[int, int, int]] = []   # (row, t_ns of the row before, estimated missing samples)
        self.time_gap_count = 0
        self.time_gap_samples = 0
        self.first_bad_row: tuple[int, int, int] | None = None   # (line, expected columns, got)
        self.new_bad_rows: list[BadRow] = []    # stamped (:meth:`_stamp_bad_rows`), since the caller last cleared it
        self._pending_bad: list[tuple[int, int, int]] = []      # noted, not stamped yet (no sample after them yet)
        self._bad_data_rows: list[int] = []                     # data row numbers of the bad rows (:attr:`bad_rows`)
        self.late_rows_dropped = 0        # rows earlier than the one before, the rows after carrying on
        self.clock_resets: list[dict] = []  # the clock went back and carried on: a new segment each
        self.new_segments: list[dict] = []  # since the caller last cleared it
        self._raw_last: int | None = None   # file time (ns) of the last row kept, before any segment shift
        self._shift = 0                     # time shift of the current segment
        self._last_shifted = 0
        self._last_sensor_vals: dict = {}
        self._row0 = 0                      # data rows of the file read so far (all values)
        self._last_t: int | None = None     # time of the last row yielded
        self._period_ns: float | None = None   # the median step of the first batch (the time gaps' unit)

    PRESCAN_BYTES = 4 << 20   # the head of the file that the layout checks look at

    def _prescan(self, head: bytes) -> None:
        """Look at the file's head (``PRESCAN_BYTES``) before anything is written: several
        sensors in one file (rows with repeated or backward time stamps, and a column with a few
        values that separates them, like eargait's ``side``), and the sample rate the time
        column implies (:func:`headmon.ingest.plausible.check_time`)."""
        self._where_rows = 0
        self._values_seen: list[str] = []
        self._sensor_cols: list[str] = []
        self._time_text = False
        col, complete = self._head_columns(head)
        if col is None:
            return
        used = {sp.column for sp in self.spec.values()}
        ts = self.spec["time"]
        if ts.column is not None:
            self._detect_text_times(col[ts.column], ts)
        self._sensor_cols = [c for c, v in col.items() if c not in used and c is not None and c != ts.column
                             and 1 <= len(set(v)) <= 16 and not all(map(_numberish, v[:50]))]
        if self.split_by is not None:
            return      # split_batches' template: the sources of the column's values check their own rows
        self._check_head_times(col, used, complete)

    def _head_columns(self, head: bytes) -> tuple[dict[str | None, list[str]] | None, bool]:
        """The head's complete rows as column -> values (stripped; None: the row numbers when
        there is no time column), None under 3 rows; and whether the head is the whole file."""
        import csv as _csv
        import io
        head = head[:self.PRESCAN_BYTES]
        complete = len(head) < self.PRESCAN_BYTES
        text = head.decode("utf-8-sig", errors="replace")
        if not complete:
            text = text[: text.rfind("\n") + 1]
        rows = list(_csv.reader(io.StringIO(text), delimiter=self.delimiter))[self.comment_lines + 1:]
        rows = [r for r in rows if len(r) == len(self.names)]
        if len(rows) < 3:
            return None, complete
        col: dict[str | None, list[str]] = {c: [r[i].strip() for r in rows] for i, c in enumerate(self.names)}
        if self.spec["time"].column is None:       # no time column: the rows are evenly spaced at --rate
            col[None] = [str(i) for i in range(len(rows))]
        return col, complete

    def _detect_text_times(self, head_values: list[str], ts: ColumnSpec) -> None:
        """A time column of ISO-8601 strings is absolute UTC times whatever unit the mapping
        gave; one of ns in scientific notation is read as text too (exact)."""
        head_t = [v for v in head_values[:200] if v]
        if head_t and sum(bool(_ISO_RE.match(v)) for v in head_t) >= 0.9 * len(head_t):
            ts.iso = True
            ts.factor = 1.0
        self._time_text = ts.iso or (ts.factor == 1.0 and any("e" in v.lower() for v in head_t))

    def _check_head_times(self, col: dict[str | None, list[str]], used: set, complete: bool) -> None:
        """The head's times of this source's rows (``where``): several sensors' rows refused
        (:meth:`_refuse_mixed`), a counter read as a clock refused (:meth:`_check_counter`), the
        rate they imply checked (:func:`headmon.ingest.plausible.check_time`)."""
        from headmon.ingest import plausible
        ts = self.spec["time"]

        def times(values):
            if ts.iso:
                return np.array([_iso_ns(v) for v in values], dtype=float)
            t = np.array([_num(v) for v in values])
            return t * (ts.factor if ts.factor is not None else 1e9 / self._rate())

        values = col[ts.column]
        if self.where:
            wc, wv = self.where
            self._values_seen = sorted(set(col[wc]))[:20]
            keep = [v == wv for v in col[wc]]
            if not any(keep) and complete:
                raise InputError(f"{self.path}: --where {wc}={wv}: no row has {wc}={wv}; its values are: "
                                 f"{', '.join(self._values_seen)}")
            values = [v for v, k in zip(values, keep) if k]
            t = times(values)
        else:
            t = times(values)
            d = np.diff(t[np.isfinite(t)])
            repeats, backs = int((d == 0).sum()), int((d < 0).sum())
            if repeats > max(2, 0.01 * len(d)) or backs:
                _, _, late = _resets(t[np.isfinite(t)])
                self._refuse_mixed(col, used, t, repeats, backs, len(d),
                                   heavy=repeats > max(2, 0.01 * len(d)) or late > max(2, 0.01 * len(d)))
        self._check_counter(values, ts)
        t = _resets(t[np.isfinite(t)])[0]       # a clock that starts again is a new segment (batches)
        unit_fix = lambda u: f"--columns time={ts.column}@{u}"  # noqa: E731
        # (no time column: its name in a message is None, as the f-string wrote it)
        f = plausible.check_time(t, str(ts.column), ts.unit, ts.factor, fix=unit_fix)
        if f is not None and self.trust_units:   # kept as claimed, but said, as for the sensors
            import warnings

            from headmon.errors import HeadmonWarning
            warnings.warn(f"{self.path}: {f.message} (--trust-units: kept)", HeadmonWarning, stacklevel=3)
        elif f is not None:
            raise InputError(f"{self.path}: {f.message}")

    def _check_counter(self, values, ts):
        """A time column that is a counter: whole-number steps declared as seconds (a packet or
        sample counter read as a 1 Hz clock), or a sample counter whose steps vary (a packet
        counter: x-IMU's ``Packet number`` steps by 1-3 while the rows are at 256 Hz)."""
        if ts.column is None or ts.iso:
            return
        v = np.array([_num(x) for x in values])
        v = v[np.isfinite(v)]
        if len(v) < 10:
            return
        d = np.diff(v)
        msg = None
        if ts.factor == 1e9 and np.all(v == np.round(v)) and np.median(d) >= 1 and np.median(d) == round(np.median(d)):
            msg = (f"time column '{ts.column}' claims {ts.unit}, but its values are whole numbers stepping by "
                   f"{np.median(d):g} per row ({v[0]:g}, {v[1]:g}, {v[2]:g} ...): a sample or packet counter, not a "
                   f"clock (a {1 / np.median(d):g} Hz recording?); give its rate: --columns time={ts.column}@samples "
                   f"--rate N, or --trust-units to keep {ts.unit}")
        elif ts.factor is None and len(d) and np.median(d) > 0:
            odd = int(np.sum(d != np.median(d)))
            if odd > 0.1 * len(d):
                steps = ", ".join(f"{x:g}" for x in sorted(set(d.tolist()))[:5])
                msg = (f"time column '{ts.column}' counts samples, but it steps by {steps} ({odd} of {len(d)} steps "
                       f"are not {np.median(d):g}): a packet counter, not the sample counter; if the rows are evenly "
                       f"spaced leave time out of --columns and give --rate N, or --trust-units to keep it")
        if msg is None:
            return
        if self.trust_units:
            import warnings

            from headmon.errors import HeadmonWarning
            warnings.warn(f"{self.path}: {msg} (--trust-units: kept)", HeadmonWarning, stacklevel=4)
            return
        raise InputError(f"{self.path}: {msg}")

    def _refuse_mixed(self, col, used, t, repeats, backs, n, heavy=True):
        """Time repeats or goes back: refuse, naming the column that tells the sensors apart
        (a column of a few values that changes where the time does); with no such column, only
        when it happens often (``heavy``); a few late rows are sorted or dropped and counted."""
        ts = self.spec["time"]
        what = (f"the time column '{ts.column}' repeats in {repeats} of {n} rows" if repeats else
                f"the time column '{ts.column}' goes back {backs} time(s)")
        for c, values in col.items():
            if c in used:
                continue
            distinct = sorted(set(values))
            if not 2 <= len(distinct) <= 16:
                continue
            changes = np.flatnonzero(np.array(values[1:]) != np.array(values[:-1]))
            d = np.diff(t)
            # the value changes where the time repeats or jumps back: the rows are several streams
            if len(changes) and np.any(d[changes] <= 0):
                vals = ", ".join(distinct[:6])
                raise InputError(f"{self.path}: rows of several sensors in one file: column '{c}' takes the values "
                                 f"{vals} in a repeating pattern and {what}; pick one with --where {c}={distinct[0]}, "
                                 f"or write one MCAP per value with --split-by {c} -o 'out_{{value}}.mcap'")
        if not heavy:
            return
        raise InputError(f"{self.path}: {what} (in the first {n + 1} rows): several sensors or recordings in one "
                         f"file? pick one with --where COLUMN=VALUE, or map another time column with --columns time=...")

    def describe(self) -> dict:
        # "negated": a leading '-' in --columns, so the mapping recorded is the one applied
        return {f: {"column": s.column, "unit": s.unit, **({"negated": True} if s.sign < 0 else {})}
                for f, s in self.spec.items()}

    def read_plan(self) -> tuple[list[str], dict]:
        """The columns to read (in file order) and their pyarrow types: times that need more
        than a float64 (Unix ns, ISO-8601, ns in scientific notation) as int64 or text, the
        ``where`` column and the columns of a few text values as text."""
        import pyarrow as pa
        ts = self.spec["time"]
        select = self._select_column()
        cols = sorted({s.column for s in self.spec.values() if s.column is not None} | ({select} if select else set())
                      | set(self.watched_columns), key=self.names.index)
        types = {c: pa.float64() for c in cols}
        for c in self.watched_columns:
            types[c] = pa.string()
        if select:
            types[select] = pa.string()
        if "index" in self.spec:
            types["sample_index"] = pa.int64()
        if ts.column is not None and (ts.iso or self._time_text):
            types[ts.column] = pa.string()      # ISO-8601, or integer ns in scientific notation: parsed here
        elif ts.factor == 1.0 and ts.column is not None:
            # Unix nanoseconds (e.g. `headmon export`'s log_time_ns) need 61 bits: as float64
            # they would be rounded to 256 ns, so read them as integers
            types[ts.column] = pa.int64()
        return cols, types

    def _select_column(self) -> str | None:
        """The column whose value picks the rows (``where``, or the template's ``split_by``)."""
        return self.where[0] if self.where else self.split_by

    @property
    def watched_columns(self) -> list[str]:
        """The columns of a few text values (a sensor's name) watched where the clock goes back
        (:meth:`_segments`), the one that selects the rows left out."""
        select = self._select_column()
        return [c for c in self._sensor_cols if c != select]

    def open_reader(self, stream, cols: list[str], types: dict, on_bad_row: Callable):
        """pyarrow's streaming CSV reader over ``stream`` (a binary file), past the header, the
        rows of the wrong length handed to ``on_bad_row`` (and skipped)."""
        import pyarrow as pa
        import pyarrow.csv as pacsv
        try:
            return pacsv.open_csv(
                stream,
                read_options=pacsv.ReadOptions(block_size=self.block_bytes, encoding="utf8",
                                               skip_rows=self.comment_lines + 1, column_names=self.names),
                parse_options=pacsv.ParseOptions(delimiter=self.delimiter, invalid_row_handler=on_bad_row),
                convert_options=pacsv.ConvertOptions(include_columns=cols, column_types=types))
        except (pa.ArrowInvalid, OSError) as e:
            raise InputError(f"{self.path}: cannot read as CSV ({str(e).splitlines()[0]})") from None

    def batches(self) -> Iterator[Batch]:
        """The file's rows in batches, read once: (t_ns, sample index, accel, gyro, mag), SI."""
        from headmon.ingest.hashing import open_input
        cols, types = self.read_plan()
        bad = _BadRows(self.path, self.line0)
        stream = open_input(self.path)   # hashed as it is read (ingest's source metadata)
        try:
            reader = self.open_reader(stream, cols, types, bad.handler)
            for get, n, row0 in _record_batches(self.path, reader, cols, bad, self.strict, self.note_bad_rows,
                                                self._select_column()):
                out = self.take(get, n, row0)
                if out is not None:
                    yield out
            self.finish()
        finally:
            stream.close()

    def take(self, get: dict[str, np.ndarray], n: int, row0: int) -> Batch | None:
        """This source's samples of one batch of the file (``get``: column -> values of its ``n``
        rows, the first the file's data row ``row0``), or None when it holds none: selected
        (``where``), timed, scaled to SI, late rows dropped, clock resets shifted into segments,
        time gaps counted."""
        frow = self._file_rows(row0, n) if self._pending_bad else None   # to stamp the bad rows by
        if self.where:
            # one sensor of several in the file: its rows only; the sample index counts its rows
            sel = get[self.where[0]] == self.where[1]
            get = {c: v[sel] for c, v in get.items()}
            frow = None if frow is None else frow[sel]
            n = int(sel.sum())
            if n == 0:
                return None
        idx = self._sample_index(get, n, row0)
        t, good_t = self._times(get, idx, n)
        vecs = self._vectors(get, n)
        self.nan_rows += int((~good_t).sum())
        if self.strict and not good_t.all():
            raise InputError(f"{self.path}: line {row0 + self.line0 + int(np.flatnonzero(~good_t)[0])}: no time value "
                             f"(rerun without --strict to skip and count such rows)")
        t, keep, seg_rows = self._segments(t, good_t, idx, {c: get[c] for c in self.watched_columns})
        if not keep.all():
            t, idx = t[keep], idx[keep]
            frow = None if frow is None else frow[keep]
            vecs = {k: v[keep] for k, v in vecs.items()}
        if self.where:
            self._where_rows += n
        if not len(t):
            return None
        if frow is not None:
            self._stamp_bad_rows(t, idx, frow)
        self._count_time_gaps(t, idx, seg_rows)
        self._last_t = int(t[-1])
        self.rows += len(t)
        return t, idx, vecs["accel"], vecs["gyro"], vecs["mag"]

    def _sample_index(self, get: dict[str, np.ndarray], n: int, row0: int) -> np.ndarray:
        """The rows' sample index: the file's ``sample_index`` column (``headmon export``), else the
        data row number (with ``where``: the selected rows' number), the skipped malformed rows
        counted in."""
        if "index" in self.spec:
            return get["sample_index"].astype(np.int64)
        if self.where:
            return np.arange(self._where_rows, self._where_rows + n, dtype=np.int64)
        return self._file_rows(row0, n)

    def _file_rows(self, row0: int, n: int) -> np.ndarray:
        """The file's data row numbers (the malformed rows counted in) of a batch's ``n`` rows,
        the first the ``row0``-th row the parser kept."""
        g = np.arange(row0, row0 + n, dtype=np.int64)
        if not self._bad_data_rows:
            return g
        b = np.asarray(self._bad_data_rows, dtype=np.int64)
        return g + np.searchsorted(b - np.arange(len(b)), g, side="right")

    def _stamp_bad_rows(self, t: np.ndarray, idx: np.ndarray, frow: np.ndarray) -> None:
        """Stamp the malformed rows noted so far that a sample of this batch follows (``t``,
        ``idx``: its samples, ``frow``: their file data rows) into ``new_bad_rows``.

        The rule (deterministic: not what the parser has read ahead when a batch comes): a
        malformed row takes the time of this source's next sample after it in file order; its
        sample index is its data row number (the sample index of a whole file counts the
        malformed rows in), or, with ``where`` (whose sample index counts the value's rows; the
        row's value is unknown), that next sample's index. A row that no sample of this batch
        follows waits for the next batch, or the end (:meth:`finish`)."""
        at = np.searchsorted(frow, [line - self.line0 for line, _, _ in self._pending_bad])
        still = []
        for (line, expected, got), j in zip(self._pending_bad, at.tolist()):
            if j == len(frow):
                still.append((line, expected, got))
                continue
            self.new_bad_rows.append(BadRow(line, expected, got, int(t[j]),
                                            int(idx[j]) if self.where else line - self.line0))
        self._pending_bad = still

    def _times(self, get: dict[str, np.ndarray], idx: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The rows' times (int64 Unix ns, ``start_time_ns`` added) and which rows have one; a
        time before 1970 is refused (an MCAP cannot hold it)."""
        ts = self.spec["time"]
        if ts.column is None:       # no time column: row number / --rate
            good_t = np.ones(n, bool)
            t = np.rint(idx * (1e9 / self._rate())).astype(np.int64) + self.start_time_ns
        else:
            tv = get[ts.column]
            if tv.dtype.kind in "OUS":   # text: ISO-8601 or integer ns in scientific notation
                t, good_t = _text_time_ns(tv.tolist(), ts.iso)
                t = t + (0 if ts.iso else self.start_time_ns)
            elif tv.dtype.kind == "i":   # integer nanoseconds, exact
                good_t = np.ones(n, bool)
                t = tv.astype(np.int64) + self.start_time_ns
            else:
                t_rel = np.rint(tv * (1e9 / self._rate())) if ts.factor is None else np.rint(tv * ts.factor)
                good_t = np.isfinite(t_rel)
                t = np.where(good_t, t_rel, 0).astype(np.int64) + self.start_time_ns
        if np.any(good_t & (t < 0)):
            k = int(np.flatnonzero(good_t & (t < 0))[0])
            raise InputError(f"{self.path}: line {int(idx[k]) + self.line0}: time {int(t[k])} ns is before "
                             f"1970-01-01T00:00:00Z, which an MCAP cannot hold; pass --start-time with a later "
                             f"time (the file's times are added to it)")
        return t, good_t

    def _rate(self) -> float:
        """``--rate``: a time column that counts samples has one (the constructor refuses it without)."""
        assert self.rate_hz is not None
        return self.rate_hz

    def _vectors(self, get: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
        """accel, gyro, mag (n, 3) in SI (the unit's factor and ``--columns``' sign applied); NaN
        for a sensor the file does not have."""
        vecs = {}
        for q in ("accel", "gyro", "mag"):
            if f"{q}_x" in self.spec:
                axes = [self.spec[f"{q}_{a}"] for a in "xyz"]
                vecs[q] = np.stack([get[_column(c)] * (_factor(c) * c.sign) for c in axes], axis=1)
            else:
                vecs[q] = np.full((n, 3), np.nan)
        return vecs

    def _count_time_gaps(self, t: np.ndarray, idx: np.ndarray, seg_rows: set[int]) -> None:
        """Steps over 1.5 sample periods (the median step of the first batch, also the rate
        estimate) are time gaps: counted, with their estimated missing samples, and listed in
        ``time_gaps``; a clock reset's shift (``seg_rows``) is no gap."""
        if self._period_ns is None and len(t) > 2:
            self._period_ns = float(np.median(np.diff(t)))
            if self._period_ns > 0:
                self.estimated_rate_hz = 1e9 / self._period_ns
        period_ns = self._period_ns
        if not period_ns or period_ns <= 0:
            return
        dt = np.diff(t, prepend=t[0] if self._last_t is None else self._last_t)
        where = np.flatnonzero(dt > 1.5 * period_ns)
        if seg_rows:        # a clock reset's shift is no gap
            where = where[~np.isin(idx[where], list(seg_rows))]
        if len(where):
            miss = np.rint(dt[where] / period_ns).astype(np.int64) - 1
            self.time_gap_count += len(where)
            self.time_gap_samples += int(miss.sum())
            prev_t = t[where] - dt[where]
            self.time_gaps.extend(zip(idx[where].tolist(), prev_t.tolist(), miss.tolist()))

    def finish(self) -> None:
        """After the last batch: a source that gave no rows is refused, naming why."""
        if self.rows == 0 and self.where:
            raise InputError(f"{self.path}: no rows with {self.where[0]}={self.where[1]} (--where); values seen "
                             f"near the start: {', '.join(self._values_seen) or 'none'}")
        if self.rows == 0:
            bad = (f" ({self.bad_rows} malformed rows skipped, first at line {self.first_bad_row[0]})"
                   if self.first_bad_row is not None else "")
            raise InputError(f"{self.path}: no data rows after the header{bad}")
        assert self._last_t is not None    # rows were kept
        for line, expected, got in self._pending_bad:   # after the last sample: stamped like the end
            self.new_bad_rows.append(BadRow(line, expected, got, self._last_t,
                                            self._where_rows if self.where else line - self.line0))
        self._pending_bad = []

    def _segments(self, t, keep, idx, sensor_vals):
        """Time going back, in file order, never sorted: a row earlier than the one before it
        whose next ``RESET_LOOKAHEAD`` rows carry on from before is late (dropped and counted);
        one whose next rows stay below is a clock that starts again (a device reset, sessions
        appended): a new segment, shifted to start ``SEGMENT_GAP_NS`` after the row before it.
        Where a column of a few text values (a sensor's name, a side) changes at that row, the
        rows are several sensors: refused naming it. Returns (times, keep, first indices of the
        new segments)."""
        kept = np.flatnonzero(keep)
        if not len(kept):
            return t, keep, set()
        rt = t[kept]
        prev0 = self._raw_last
        prev = np.r_[prev0 if prev0 is not None else rt[0], rt[:-1]]
        cand = np.flatnonzero(rt < prev)
        shift = np.full(len(rt), self._shift, np.int64)
        dropped: list[int] = []
        starts = set()
        for j in cand:
            pj = j - 1
            while pj >= 0 and kept[pj] in dropped:
                pj -= 1
            p_raw = rt[pj] if pj >= 0 else prev0
            if p_raw is None or rt[j] >= p_raw:
                continue
            nxt = rt[j + 1:j + 1 + RESET_LOOKAHEAD]
            reset = bool(np.all(nxt < p_raw)) if len(nxt) else (p_raw - rt[j]) > 1_000_000_000
            line = int(idx[kept[j]]) + self.line0
            if not reset:
                if self.strict:
                    raise InputError(f"{self.path}: line {line}: time goes backwards (a late row; rerun without "
                                     f"--strict to drop such rows)")
                dropped.append(int(kept[j]))
                if self._first_back_line is None:
                    self._first_back_line = line
                continue
            for c, v in sensor_vals.items():
                before = v[kept[pj]] if pj >= 0 else self._last_sensor_vals.get(c)
                if before is not None and v[kept[j]] != before:
                    raise InputError(f"{self.path}: line {line}: the time column '{self.spec['time'].column}' goes "
                                     f"back where column '{c}' changes from {before} to {v[kept[j]]}: rows of several "
                                     f"sensors in one file; pick one with --where {c}={before}, or write one MCAP "
                                     f"per value with --split-by {c} -o 'out_{{value}}.mcap'")
            before_t = int(rt[pj] + shift[pj]) if pj >= 0 else self._last_shifted
            new = before_t + SEGMENT_GAP_NS - int(rt[j])
            shift[j:] = new
            starts.add(int(idx[kept[j]]))
            seg = {"line": line, "first_index": int(idx[kept[j]]), "t_start_ns": int(rt[j]) + new,
                   "time_shift_ns": new, "went_back_ns": int(p_raw - rt[j])}
            self.clock_resets.append(seg)
            self.new_segments.append(seg)
        keep = keep.copy()
        if dropped:
            keep[dropped] = False
            self.late_rows_dropped += len(dropped)
            self.dropped_backwards += len(dropped)
        t = t.copy()
        t[kept] = rt + shift
        k2 = np.flatnonzero(keep)
        if len(k2):
            self._raw_last = int(rt[np.searchsorted(kept, k2[-1])])
            self._last_shifted = int(t[k2[-1]])
            self._shift = int(shift[-1])
            for c, v in sensor_vals.items():
                self._last_sensor_vals[c] = v[k2[-1]]
        return t, keep, starts

    def note_bad_rows(self, found: list[tuple[int, int, int]]) -> None:
        """Count the malformed rows the parser skipped (``found``: line, expected columns, got)."""
        if not found:
            return
        self._bad_data_rows.extend(line - self.line0 for line, _, _ in found)
        if self.first_bad_row is None:
            self.first_bad_row = found[0]
        self._pending_bad.extend(found)     # stamped when a sample follows them (:meth:`_stamp_bad_rows`)

    @property
    def bad_rows(self) -> int:
        """Malformed rows (the wrong number of columns) skipped and counted so far."""
        return len(self._bad_data_rows)

    def stats_dict(self) -> dict:
        return {"rows_written": self.rows, "rows_without_time": self.nan_rows,
                "rows_sorted_by_time": self.sorted_rows, "rows_dropped_time_backwards": self.dropped_backwards,
                "time_gaps": self.time_gap_count, "time_gap_estimated_missing_samples": self.time_gap_samples,
                "estimated_rate_hz": self.estimated_rate_hz, "rows_malformed_skipped": self.bad_rows,
                "first_malformed_line": self.first_bad_row[0] if self.first_bad_row else None,
                "clock_resets": len(self.clock_resets), "clock_reset_list": self.clock_resets[:100]}


class _BadRows:
    """The rows pyarrow's parser skipped (the wrong number of fields), located: its streaming
    reader gives their text, not their line, so the file is searched for them, forward from
    the last one found (bad rows come in file order). The parser calls :meth:`handler` from its
    own thread too (reading ahead) while :meth:`locate` runs: ``_texts`` is a deque, appended
    there and popped here, so a row handed over meanwhile waits for the next call, never lost."""

    def __init__(self, path: Path, line0: int):
        from collections import deque
        self.path = path
        self._texts: deque[tuple[str, int, int]] = deque()   # from the parser, lines not located yet
        self._pos = 0                                  # the file's bytes searched so far
        self._line = line0 - 1                         # the line at _pos

    def handler(self, row) -> str:
        """pyarrow's invalid_row_handler: remember the row (its line is found later), skip it."""
        self._texts.append((row.text, row.expected_columns, row.actual_columns))
        return "skip"

    def locate(self) -> list[tuple[int, int, int]]:
        """(line, expected columns, got) of the rows skipped since the last call."""
        if not self._texts:
            return []
        import mmap
        out = []
        with open(self.path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            for _ in range(len(self._texts)):     # those handed over by now (popleft: thread-safe)
                text, expected, got = self._texts.popleft()
                out.append((self._find(mm, text), expected, got))
        return out

    def _find(self, mm, text: str) -> int:
        """The line of the first whole line ``text`` at or after the last one found (that line
        itself when it is not found, e.g. a quoted field with a newline)."""
        needle = b"\n" + text.rstrip("\r").encode("utf-8")
        at = self._pos
        while True:
            k = mm.find(needle, at)
            if k < 0:
                return self._line
            end = k + len(needle)
            if end >= len(mm) or mm[end:end + 1] in (b"\n", b"\r"):
                self._line += mm[self._pos:k + 1].count(b"\n")
                self._pos = k + 1
                return self._line
            at = k + 1


def _record_batches(path: Path, reader, cols: list[str], bad: _BadRows, strict: bool,
                    on_bad: Callable[[list[tuple[int, int, int]]], None],
                    select: str | None = None) -> Iterator[tuple[dict, int, int]]:
    """The reader's non-empty batches as (column -> values, rows, the file's data row of the
    first); the malformed rows skipped in each are located and handed to ``on_bad`` (``strict``:
    the first is refused). ``select``: the text column whose value picks the rows (``--where``,
    ``--split-by``), its values stripped as the layout checks and ``--where``'s value are
    (``t, left`` is the value ``left``)."""
    import pyarrow as pa
    import pyarrow.compute as pc
    row0 = 0
    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            break
        except pa.ArrowInvalid as e:
            raise InputError(f"{path}: after data row {row0}: {str(e).splitlines()[0]} "
                             f"(fix the file or map other columns with --columns)") from None
        new_bad = bad.locate()
        on_bad(new_bad)
        if new_bad and strict:
            line, expected, got = new_bad[0]
            raise InputError(f"{path}: line {line}: malformed row: expected {expected} columns, got {got} "
                             f"(fix the line, or rerun without --strict to skip and count bad rows)")
        n = batch.num_rows
        if n == 0:
            continue
        yield {c: (pc.utf8_trim_whitespace(batch.column(c)) if c == select else batch.column(c))
               .to_numpy(zero_copy_only=False) for c in cols}, n, row0
        row0 += n
    on_bad(bad.locate())


SPLIT_LIMIT = 64    # distinct values of a --split-by column: more do not tell sensors apart


def split_batches(path, column: str, options: dict, values: Sequence[str] | None = None,
                  on_source: Callable[[str, CsvSource], None] = lambda v, s: None,
                  limit: int = SPLIT_LIMIT) -> Iterator[tuple[str, Batch]]:
    """``--split-by COLUMN``: read the CSV at ``path`` once for the sources of its values of the
    column, each a :class:`CsvSource` with ``where=(column, value)`` and ``options`` (the other
    keyword arguments), and yield (value, batch of its source), as each source's
    :meth:`~CsvSource.batches` would. ``values``: the values to read (a later file of a
    several-file ingest; the rows of others are left out, as ``--where`` does); None: every
    value, in order of appearance, at most ``limit``. ``on_source(value, source)`` is called as
    each source is made, before any of its batches."""
    from headmon.ingest.hashing import open_input
    path = Path(path)
    head = head_bytes(path)
    names = _read_header_line(path, options.get("skip_rows"), head)[0]
    if column not in names:
        raise InputError(f"{path}: --split-by {column}: no column '{column}'; columns are: {', '.join(names)}")
    template = CsvSource(path, split_by=column, head=head, **options)
    cols, types = template.read_plan()
    bad = _BadRows(path, template.line0)
    seen_bad: list[tuple[int, int, int]] = []
    sources: dict[str, CsvSource] = {}

    def add(value: str) -> None:
        src = CsvSource(path, where=(column, value), head=head, **options)
        src.note_bad_rows(list(seen_bad))    # the malformed rows before its first row, as its own read finds
        sources[value] = src
        on_source(value, src)

    def note_bad(found: list[tuple[int, int, int]]) -> None:
        seen_bad.extend(found)
        for src in sources.values():
            src.note_bad_rows(found)

    for v in values or ():
        add(v)
    stream = open_input(path)   # hashed as it is read (ingest's source metadata)
    try:
        reader = template.open_reader(stream, cols, types, bad.handler)
        for get, n, row0 in _record_batches(path, reader, cols, bad, template.strict, note_bad, column):
            if values is None:
                for v in _new_values(get[column], sources, limit, path, column):
                    add(v)
            for v, src in sources.items():
                out = src.take(get, n, row0)
                if out is not None:
                    yield v, out
        if values is None and not sources:   # no row had a value: nothing to split (a file alone refuses it too)
            raise InputError(f"{path}: --split-by {column}: no data rows after the header, so no value to split by"
                             + (f" ({len(seen_bad)} malformed rows skipped, first at line {seen_bad[0][0]})"
                                if seen_bad else ""))
        for src in sources.values():
            src.finish()
    finally:
        stream.close()


def _new_values(column_values: np.ndarray, known: dict, limit: int, path: Path, column: str) -> list[str]:
    """The values of a batch's column not in ``known`` (stripped, in order of appearance);
    InputError when there would be more than ``limit`` in all."""
    first: dict[str, None] = {}
    for v in dict.fromkeys(column_values.tolist()):
        if v is not None and v.strip() not in known:
            first.setdefault(v.strip(), None)
    if len(known) + len(first) > limit:
        raise InputError(f"{path}: --split-by {column}: more than {limit} distinct values; that column does "
                         f"not tell sensors apart")
    return list(first)
