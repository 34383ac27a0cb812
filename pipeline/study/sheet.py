"""The study sheet: a CSV with one row per recording, checked whole before anything runs.

Columns: ``subject``, ``session``, ``source`` (required); ``condition``, ``date``, ``kind``,
``device_id``, ``calibration``, ``ingest_args``, ``head_frame`` (optional: ``none``, ``mount`` or
``auto``, passed to ``fuse --head-frame``; empty: fuse's default), ``timezone`` (optional: an IANA
name such as ``Europe/Zurich`` or a fixed offset ``+01:00``, the calendar days of the daily table,
passed to ``stats --tz``; empty: the recording's own zone, else UTC with a warning). Paths are
relative to the sheet.

The day of surgery inside one recording (issue 29): ``split_at`` (an ISO 8601 date and time) with
``condition_before`` and ``condition_after`` (both required with it, and ``condition`` then empty)
make the row two phases, ``before`` (the samples before split_at) and ``after`` (from split_at
on), each with its condition, in every table of the dataset, as two recordings would be. A
split_at with a UTC offset (``2026-01-06T08:00:00+01:00``, ``...Z``) is that instant; without one
it is the wall-clock time in the row's ``timezone``, else in the zone the recording records (the
stats step refuses it when there is neither). A split_at outside the recording is refused when
its stats step runs (the recording's span is known once it is ingested), naming split_at and
the line.
"""
from __future__ import annotations

import csv
import datetime
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

from headmon.errors import ConfigError
from headmon.fuse.headframe import MODES as HEAD_FRAMES  # fuse --head-frame's choices

REQUIRED = ("subject", "session", "source")
OPTIONAL = ("condition", "date", "kind", "device_id", "calibration", "ingest_args", "head_frame", "timezone",
            "split_at", "condition_before", "condition_after")
PHASES = ("before", "after")   # a split recording's phases, in time order
KINDS = ("activities", "skating")
# subject and session become folder names and hive partition values (subject=S/session=X):
# keep them to characters that need no escaping in a path, a URL or a shell
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*\Z")


class SheetError(ConfigError):
    "The study sheet is malformed (a column, a row or a path in it)"


@dataclass(frozen=True)
class Recording:
    """One row of the sheet. ``source`` and ``calibration`` are absolute paths."""
    subject: str
    session: str
    source: Path
    line: int
    condition: str = ""
    date: str = ""
    kind: str = ""          # "" = both analyses (laps finds nothing in a session without skating)
    device_id: str = ""
    calibration: Path | None = None
    ingest_args: tuple[str, ...] = field(default=())
    head_frame: str = ""    # fuse --head-frame (none, mount: a known ingest --mount, auto); "" = fuse's default
    timezone: str = ""      # stats --tz (the daily table's calendar days); "" = the stage's fallback
    split_at: str = ""      # ISO 8601: the recording's two phases meet here; "" = one phase
    condition_before: str = ""
    condition_after: str = ""

    @property
    def id(self) -> str:
        return f"{self.subject}/{self.session}"

    @property
    def phases(self) -> tuple[tuple[str, str], ...]:
        """``(phase, condition)`` of each phase of a split recording, in time order; () when the
        recording is one phase (its condition is ``condition``)."""
        if not self.split_at:
            return ()
        return tuple(zip(PHASES, (self.condition_before, self.condition_after)))

    @property
    def analyses(self) -> tuple[str, ...]:
        return {"activities": ("activities",), "skating": ("laps",)}.get(self.kind, ("activities", "laps"))

    def input_files(self) -> list[str]:
        """The files whose content the recording's ingest depends on: every file under a folder
        (whatever the case of its name: LOG0000.HMLOG too), else the source itself."""
        if self.source.is_dir():
            return sorted(str(p) for p in self.source.rglob("*") if p.is_file())
        return [str(self.source)]

    def source_bytes(self) -> int:
        return sum(Path(p).stat().st_size for p in self.input_files())


def _resolve(base: Path, value: str) -> Path:
    p = Path(value).expanduser()
    return p if p.is_absolute() else (base / p)


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, dict]]]:
    """The sheet's header (checked: the required columns, no unknown one) and its ``(line, row)``s."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in REQUIRED if c not in header]
            if missing:
                raise SheetError(f"{path}: line 1: missing column{'s' if len(missing) > 1 else ''} "
                                 f"{', '.join(missing)} (the sheet needs {', '.join(REQUIRED)}; "
                                 f"optional: {', '.join(OPTIONAL)})")
            unknown = [h for h in header if h not in REQUIRED + OPTIONAL]
            if unknown:
                raise SheetError(f"{path}: line 1: unknown column{'s' if len(unknown) > 1 else ''} "
                                 f"{', '.join(map(repr, unknown))} (known: {', '.join(REQUIRED + OPTIONAL)})")
            reader.fieldnames = header
            rows = [(reader.line_num, row) for row in reader]
    except UnicodeDecodeError as e:
        raise SheetError(f"{path}: not a UTF-8 CSV ({e})") from None
    except csv.Error as e:
        raise SheetError(f"{path}: not a readable CSV ({e})") from None
    return header, rows


def _check_names(where: str, v: dict) -> None:
    """The required values are there, and subject and session can be folder names."""
    for k in REQUIRED:
        if not v[k]:
            raise SheetError(f"{where}: empty {k} (every row needs {', '.join(REQUIRED)})")
    for k in ("subject", "session"):
        if not NAME.match(v[k]):
            raise SheetError(f"{where}: {k} {v[k]!r}: use letters, digits, '_', '.' and '-' only "
                             "(it becomes a folder name), starting with a letter or digit")


def _row_paths(base: Path, where: str, v: dict) -> tuple[Path, Path | None]:
    """(source, calibration or None), relative to the sheet's folder; each must exist."""
    source = _resolve(base, v["source"])
    if not source.exists():
        raise SheetError(f"{where}: source {v['source']!r} does not exist ({source}); paths are relative "
                         "to the sheet's folder")
    cal = None
    if v["calibration"]:
        cal = _resolve(base, v["calibration"])
        if not cal.is_file():
            raise SheetError(f"{where}: calibration {v['calibration']!r} does not exist ({cal})")
    return source, cal


def _check_choices(where: str, v: dict) -> None:
    """kind, date, head_frame and timezone, when given, are ones the steps take."""
    if v["kind"] and v["kind"] not in KINDS:
        raise SheetError(f"{where}: kind {v['kind']!r}: use {' or '.join(KINDS)}, or leave it empty "
                         "(both analyses)")
    if v["date"]:
        try:
            datetime.date.fromisoformat(v["date"])
        except ValueError:
            raise SheetError(f"{where}: date {v['date']!r}: write it as YYYY-MM-DD") from None
    if v["head_frame"] and v["head_frame"] not in HEAD_FRAMES:
        raise SheetError(f"{where}: head_frame {v['head_frame']!r}: use {', '.join(HEAD_FRAMES)} (fuse "
                         "--head-frame: mount for a known --mount in ingest_args, auto to estimate it), or leave "
                         "it empty")
    if v["timezone"]:
        from headmon.stats.daily import parse_tz
        try:
            parse_tz(v["timezone"])
        except ConfigError as e:
            raise SheetError(f"{where}: timezone {v['timezone']!r}: {e}") from None


def _ingest_args(where: str, v: dict) -> tuple[str, ...]:
    """ingest_args split as a shell would; naming the output is refused (the study places it)."""
    try:
        args = tuple(shlex.split(v["ingest_args"]))
    except ValueError as e:
        raise SheetError(f"{where}: ingest_args {v['ingest_args']!r}: {e} (quote it as in a shell)") from None
    if "-o" in args or "--output" in args:
        raise SheetError(f"{where}: ingest_args must not name the output (-o); the study places it")
    return args


def read_sheet(path) -> list[Recording]:
    """Read and check a study sheet; SheetError naming the line and what to fix on the first problem."""
    path = Path(path)
    if not path.is_file():
        raise SheetError(f"{path}: no such study sheet (a CSV with columns {', '.join(REQUIRED)})")
    base = path.resolve().parent
    header, rows = _read_rows(path)
    seen: dict[tuple[str, str], int] = {}
    out = []
    for line, row in rows:
        v = {k: (row.get(k) or "").strip() for k in REQUIRED + OPTIONAL}
        if not any(v.values()):
            continue  # a blank line
        where = f"{path}: line {line}"
        if row.get(None):   # csv.DictReader's home for fields beyond the header
            raise SheetError(f"{where}: {len(header) + len(row[None])} fields, the header has {len(header)} "
                             f"(an unquoted comma? quote a value that holds commas, e.g. \"--columns a,b\")")
        _check_names(where, v)
        key = (v["subject"], v["session"])
        if key in seen:
            raise SheetError(f"{where}: subject {key[0]!r} session {key[1]!r} is already on line {seen[key]} "
                             "(one row per recording: give the session another name)")
        seen[key] = line
        source, cal = _row_paths(base, where, v)
        _check_choices(where, v)
        _check_split(where, v)
        args = _ingest_args(where, v)
        out.append(Recording(subject=v["subject"], session=v["session"], source=source.resolve(), line=line,
                             condition=v["condition"], date=v["date"], kind=v["kind"], device_id=v["device_id"],
                             calibration=cal.resolve() if cal else None, ingest_args=args,
                             head_frame=v["head_frame"], timezone=v["timezone"], split_at=v["split_at"],
                             condition_before=v["condition_before"], condition_after=v["condition_after"]))
    if not out:
        raise SheetError(f"{path}: no recordings (one row per recording under the header "
                         f"{','.join(REQUIRED)})")
    return out


def _check_split(where: str, v: dict):
    """split_at and the two phases' conditions: all three or none, and condition then empty."""
    split, before, after = v["split_at"], v["condition_before"], v["condition_after"]
    if not split:
        if before or after:
            raise SheetError(f"{where}: condition_before/condition_after without split_at: give split_at (the time "
                             "inside the recording where the condition changes), or use condition for a recording "
                             "of one condition")
        return
    if not (before and after):
        raise SheetError(f"{where}: split_at {split!r} needs condition_before and condition_after (the conditions "
                         "of the recording before and after it, e.g. pre and post)")
    if before == after:
        raise SheetError(f"{where}: condition_before and condition_after are both {before!r}; the two phases "
                         "split_at makes need different conditions")
    if v["condition"]:
        raise SheetError(f"{where}: condition {v['condition']!r} with split_at: the recording's conditions are "
                         "condition_before and condition_after; leave condition empty")
    from headmon.stats.timerange import parse_bound
    try:
        b = parse_bound(split, "split_at")
    except ConfigError:
        b = None
    if b is None or b.kind == "offset":
        raise SheetError(f"{where}: split_at {split!r}: write an ISO 8601 date and time, with its UTC offset "
                         "(2026-01-06T08:00:00+01:00) or without it for the row's timezone (else the one the "
                         "recording records)") from None


# Bytes per sample of the device's SD log (18 data bytes plus block framing) and of a text
# export, to estimate a recording's length from its files before it is read.
_BYTES_PER_SAMPLE_SD = 19.0
_BYTES_PER_SAMPLE_TEXT = 80.0


def estimated_hours(rec: Recording, rate_hz: float = 100.0) -> float:
    """A recording's length, hours, guessed from its size (for the cluster's memory and time)."""
    n = rec.source_bytes()
    text = not rec.source.is_dir() and rec.source.suffix.lower() in (".csv", ".txt", ".tsv")
    return n / (_BYTES_PER_SAMPLE_TEXT if text else _BYTES_PER_SAMPLE_SD) / rate_hz / 3600.0


def resources(rec: Recording) -> dict:
    """Memory (MB) and run time (minutes) asked of a scheduler for one step of ``rec``: a
    fixed part for the interpreter and libraries, plus a part that grows with the length
    (the stages stream, so memory grows slowly; a day's recording takes minutes per step)."""
    h = estimated_hours(rec)
    return {"mem_mb": int(1500 + 150 * h), "runtime": int(10 + 3 * h)}
