"""``csv``: x-io style CSV exports (units in the column names, or ``--columns``), and
``headmon export``'s CSV (:mod:`headmon.ingest.csvin`)."""
from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from headmon.errors import InputError
from headmon.ingest import core, csvin
from headmon.ingest.accounting import EventLog
from headmon.ingest.formats.base import SI_UNITS, InputFormat

if TYPE_CHECKING:
    from headmon.mcapio import StageWriter


def detect(path: Path, head: bytes) -> bool:
    return bool(head) and csvin.looks_like_csv(head)


def prepare(sources, params) -> list[Path]:
    for s in sources:
        if Path(s).is_dir():
            raise InputError(f"{s}: is a directory; give the CSV file(s) themselves (e.g. {s}/*.csv)")
    return [Path(s) for s in sources]


SEGMENT_GAP_NS = 10_000_000_000   # between the files of one ingest whose times overlap (> fuse --max-gap)


def _csv_claims(src: csvin.CsvSource) -> dict:
    """What a CSV header claims for each sensor: (columns, unit, factor, how to fix it)."""
    out = {}
    for q in ("accel", "gyro", "mag"):
        if f"{q}_x" not in src.spec:
            continue
        sp = [src.spec[f"{q}_{a}"] for a in "xyz"]
        cols = ";".join(("-" if c.sign < 0 else "") + str(c.column) for c in sp)

        def fix_signs(signs, q=q, sp=sp):
            flipped = ";".join(("-" if c.sign * s < 0 else "") + str(c.column) for c, s in zip(sp, signs))
            return f"--columns {q}={flipped}@{sp[0].unit}"
        out[q] = (" / ".join(str(c.column) for c in sp), sp[0].unit, sp[0].factor,
                  (lambda u, q=q, cols=cols: f"--columns {q}={cols}@{u}"), fix_signs)
    return out


def _source_options(params: core.IngestParams) -> dict:
    """The :class:`~headmon.ingest.csvin.CsvSource` options of ``params`` (all but ``where``)."""
    return dict(columns=params.columns, start_time_ns=params.start_time_ns, rate_hz=params.csv_rate_hz,
                strict=params.strict, block_bytes=params.csv_block_bytes, trust_units=params.trust_units,
                skip_rows=params.skip_rows)


class _Output:
    """One output's ingest of the CSV files, a file at a time: :meth:`open_file` with its
    source, :meth:`feed` each batch, :meth:`close_file`; then :meth:`finish` fills the report.

    Each file is its own segment: a file whose times start before the previous one ended
    (per-pose files that each count from 0) is shifted to start ``SEGMENT_GAP_NS`` after it, so
    the segments follow each other in time with a gap that every later stage sees (fuse
    restarts; calibrate finds each pose on its own); the sample index runs on across files.
    Each segment is a ``segment`` event and a ``segments`` record of the device metadata (file,
    first index, rows, time shift)."""

    def __init__(self, paths, w: StageWriter, params: core.IngestParams, events: EventLog, report: core._Report,
                 mount: np.ndarray | None):
        self.paths, self.w, self.params, self.events, self.report, self.mount = paths, w, params, events, report, mount
        self.segments: list[dict] = []
        self.per_file: list[dict] = []
        self.mag_dropped: str | None = None
        self.last_t: int | None = None       # time of the last sample written
        self.first_src: csvin.CsvSource | None = None
        self.index0 = 0                      # the sample index of the file's first row

    def open_file(self, k: int, path: Path, src: csvin.CsvSource) -> None:
        """Start file ``k`` of ``paths``, read by ``src``; its samples are held back until the
        unit checks have decided (a dead magnetometer is dropped)."""
        self.k, self.path, self.src = k, path, src
        self.first_src = self.first_src or src
        self.check = core.UnitCheck(str(path), _csv_claims(src), lambda: src.estimated_rate_hz,
                                    self.params.trust_units, self.report.messages, can_drop=True) \
            if not src.facts else None
        # (a `headmon export` CSV carries its units by construction: SI, as our MCAP holds them)
        self.pending: list[csvin.Batch] = []
        self.shift = 0
        self.seg_first_t: int | None = None
        self.n_last = self.index0

    def feed(self, t: np.ndarray, idx: np.ndarray, accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray) -> None:
        """One batch of the file: shifted into its segment, checked, written, and the source's
        new gaps, bad rows and clock resets written as events."""
        if self.seg_first_t is None:
            if self.last_t is not None and int(t[0]) <= self.last_t:
                self.shift = self.last_t + SEGMENT_GAP_NS - int(t[0])
            self.seg_first_t = int(t[0]) + self.shift
            if len(self.paths) > 1:
                self.events.add("segment", self.seg_first_t, self.index0, file=str(self.path), segment=self.k,
                                time_shift_ns=self.shift, note="start of a file of a several-file CSV ingest")
        t = t + self.shift
        idx = idx + self.index0
        if self.check is not None:
            self.check.feed(accel, gyro, mag)
        self._emit((t, idx, accel, gyro, mag))
        self._source_events()
        self.last_t = int(t[-1])
        self.n_last = int(idx[-1]) + 1

    def _emit(self, batch: csvin.Batch) -> None:
        """Write ``batch`` (and those held back) once the unit checks are done, else hold it."""
        from headmon.ingest.mount import apply as apply_mount
        if self.check is not None and not self.check.done:
            self.pending.append(batch)
            return
        for tb, ib, ab, gb, mb in [*self.pending, batch]:
            if self.check is not None and "mag" in self.check.dropped:
                mb = np.full_like(mb, np.nan)
            ab, gb, mb = apply_mount(self.mount, ab, gb, mb)
            self.w.write("/imu", "Imu", tb, sample_index=(ib & 0xFFFFFFFF).astype(np.uint32), accel=ab, gyro=gb,
                         mag=mb)
        self.pending.clear()

    def _source_events(self) -> None:
        """The source's time gaps, malformed rows and clock resets since the last batch, as events
        (a malformed row's time and sample index: :meth:`headmon.ingest.csvin.CsvSource._stamp_bad_rows`)."""
        src, events, shift, index0 = self.src, self.events, self.shift, self.index0
        for row, t_prev, miss in src.time_gaps:
            events.add("gap", t_prev + shift, row + index0, row=row, estimated_missing_samples=miss,
                       note="from the time column (a CSV has no sample counter)")
        src.time_gaps.clear()
        for bad in src.new_bad_rows:   # stamped by the source: like its next sample after the row
            events.add("bad_row", bad.t_ns + shift, bad.sample_index + index0, line=bad.line,
                       expected_columns=bad.expected, columns=bad.got, file=str(self.path),
                       note="malformed CSV row skipped")
        src.new_bad_rows.clear()
        for seg in src.new_segments:
            events.add("segment", seg["t_start_ns"] + shift, seg["first_index"] + index0, file=str(self.path),
                       line=seg["line"], time_shift_ns=seg["time_shift_ns"], went_back_ns=seg["went_back_ns"],
                       note="the clock went back and carried on: a new segment in file order")
        src.new_segments.clear()

    def close_file(self) -> None:
        """The file's end: the unit checks decided and what was held back written, its segment
        recorded, and what it skipped or shifted said."""
        if self.check is not None:
            self.check.finish()
            if "mag" in self.check.dropped:
                self.mag_dropped = self.check.dropped["mag"]
        if self.pending:
            self._emit(self.pending.pop())
        self._source_events()    # the malformed rows after the file's last sample
        src, path = self.src, self.path
        self.segments.append({"file": str(path), "first_index": self.index0, "rows": src.rows,
                              "time_shift_ns": self.shift, "t_start_ns": self.seg_first_t, "t_end_ns": self.last_t})
        self.index0 = self.n_last
        self.report.messages.extend(_file_messages(path, src))
        self.per_file.append(dict(src.stats_dict(), path=str(path)))

    def finish(self) -> None:
        """The report's samples, link statistics and device record, all files read."""
        rows = sum(f["rows_written"] for f in self.per_file)
        self.report.link_stats = _link_stats(self.paths, self.per_file, rows)
        self.report.samples = rows
        assert self.first_src is not None    # every file gave rows (a source refuses one without)
        self.report.device = _device(self.paths, self.first_src, self.params, self.last_t, self.mag_dropped,
                                     self.per_file, self.segments)


def _file_messages(path: Path, src: csvin.CsvSource) -> list[str]:
    """What reading one file shifted, dropped or skipped, in a line each."""
    out = []
    if src.clock_resets:
        r = src.clock_resets
        out.append(f"{path}: the time column '{src.spec['time'].column}' goes back {len(r)} time(s) "
                   f"(first at line {r[0]['line']}, by {r[0]['went_back_ns'] / 1e9:.6g} s) and carries "
                   f"on from there: {len(r) + 1} segments in file order, each "
                   f"{SEGMENT_GAP_NS / 1e9:g} s after the one before (not sorted)")
    if src.late_rows_dropped:
        out.append(f"{path}: {src.late_rows_dropped} row(s) earlier than the row before them were "
                   f"dropped (first at line {src._first_back_line}; --strict refuses them)")
    if src.first_bad_row is not None:
        line, expected, got = src.first_bad_row
        out.append(f"{path}: skipped {src.bad_rows} malformed row(s) (first at line {line}: expected "
                   f"{expected} columns, got {got}); the other {src.rows:,} rows were kept "
                   f"(--strict fails instead)")
    return out


def _link_stats(paths, per_file: list[dict], rows: int) -> dict:
    """The ``link_stats`` record: one file's statistics, or several files' summed (each in ``per_file``)."""
    ls: dict = {"source_format": "csv", "files": len(paths), "samples_written": rows}
    if len(per_file) == 1:
        ls.update(per_file[0])
        ls.pop("path")
    else:
        for key in ("rows_without_time", "rows_sorted_by_time", "rows_dropped_time_backwards", "time_gaps",
                    "time_gap_estimated_missing_samples", "rows_malformed_skipped"):
            ls[key] = sum(f[key] for f in per_file)
        ls["rows_written"] = rows
        ls["estimated_rate_hz"] = per_file[0]["estimated_rate_hz"]
        ls["per_file"] = per_file
    return ls


def _device(paths, src: csvin.CsvSource, params: core.IngestParams, last_t: int | None, mag_dropped: str | None,
            per_file: list[dict], segments: list[dict]) -> dict:
    """The ``device`` record of a CSV ingest (``src``: the first file's source); a `headmon
    export` CSV's own device facts come back."""
    name = Path(paths[0]).name if len(paths) == 1 else f"{Path(paths[0]).name} (+{len(paths) - 1} files)"
    device: dict = {"device_id": f"csv:{name}", "descriptor_source": "none (CSV export)",
                    "sample_rate_hz": src.estimated_rate_hz, "units": dict(SI_UNITS),
                    "columns": src.describe(), "start_time_ns": src.start_time_ns,
                    "start_time_source": src.start_time_source, "end_time_ns": last_t,
                    "has_mag": "mag_x" in src.spec and mag_dropped is None, "has_gyro": "gyro_x" in src.spec,
                    "calibrated": "unknown (CSV export)"}
    if mag_dropped is not None:
        device["mag_dropped"] = mag_dropped
    resets = [dict(r, file=f["path"]) for f in per_file for r in f.get("clock_reset_list", [])]
    if resets:
        device["clock_resets"] = resets
    if src.spec["time"].column is None:
        device["time_source"] = f"row number / --rate {params.csv_rate_hz:g} Hz (no time column)"
    elif src.spec["time"].iso:
        device["start_time_source"] = "the file's ISO-8601 times"
    facts = (src.facts or {}).get("device")
    if isinstance(facts, dict):
        # `headmon export`'s CSV: the recording's own device facts come back (export -> ingest lossless)
        keep = {k: device[k] for k in ("columns", "end_time_ns", "has_mag", "has_gyro")}
        device = dict(facts, **keep, descriptor_source=facts.get("descriptor_source", "headmon export"))
        device["exported_as"] = "CSV (headmon export)"
    if params.where is not None:
        device["where"] = {"column": params.where[0], "value": params.where[1]}
    if len(paths) > 1:
        device["segments"] = segments
    return device


def ingest(paths, w, params, events, report, mount) -> None:
    """One or more CSV files into one output (:class:`_Output`: each file its own segment)."""
    out = _Output(paths, w, params, events, report, mount)
    for k, path in enumerate(paths):
        src = csvin.CsvSource(path, where=params.where, **_source_options(params))
        out.open_file(k, path, src)
        for batch in src.batches():
            out.feed(*batch)
        out.close_file()
    out.finish()


class OutputTarget(NamedTuple):
    """What :func:`ingest_split` asks ``open_output`` for, per value: its output's writer,
    parameters (``where`` set), event log, report and mount rotation."""
    w: StageWriter
    params: core.IngestParams
    events: EventLog
    report: core._Report
    mount: np.ndarray | None


#: what :func:`ingest_split` asks for each value as it first appears: its output
OpenOutput = Callable[[str], OutputTarget]


def ingest_split(paths, column: str, params: core.IngestParams, open_output: OpenOutput) -> None:
    """``--split-by COLUMN``: the CSV files read once each, their rows demultiplexed by the
    column's value into one output per value, each as :func:`ingest` with ``where=(column,
    value)`` writes it. The values are the first file's, in order of appearance
    (:func:`headmon.ingest.csvin.split_batches`); ``open_output(value)`` gives the output of a
    value as it first appears."""
    options = _source_options(params)
    outs: dict[str, _Output] = {}

    def attach(k: int, path: Path) -> Callable[[str, csvin.CsvSource], None]:
        def on_source(value: str, src: csvin.CsvSource) -> None:
            if value not in outs:
                outs[value] = _Output(paths, *open_output(value))
            outs[value].open_file(k, path, src)
        return on_source

    for k, path in enumerate(paths):
        values = list(outs) if k else None
        batches: Iterator[tuple[str, csvin.Batch]] = csvin.split_batches(path, column, options, values,
                                                                          attach(k, path))
        for value, batch in batches:
            outs[value].feed(*batch)
        for out in outs.values():
            out.close_file()
    for out in outs.values():
        out.finish()


FORMAT = InputFormat(
    name="csv", title="a CSV export (x-io style: units in the column names, or --columns; headmon export's CSV)",
    sensors="accel, gyro, mag (those it has)", suffixes=(".csv", ".txt", ".tsv"), detect=detect, prepare=prepare,
    ingest=ingest, summary=None,
    options=("columns", "csv_rate_hz", "start_time_ns", "where", "skip_rows", "strict", "device_id", "mount",
             "trust_units"), priority=50)
