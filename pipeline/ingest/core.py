"""``headmon ingest``: device recordings and CSV exports -> raw.mcap.

Sources (``schemas/device-protocol.md`` for the device bytes):

- ``sdlog``: SD-card log files of one session (any order, any names: ordered by block
  sequence), or a directory holding them;
- ``image``: a raw card image or block device, scanned for log headers;
- ``serial``: capture files of the UART/radio link (garbage, partial frames, bad CRCs and
  dropped packets between good frames); several files are decoded one after the other, each
  as its own byte stream (offsets per file), into one sample sequence;
- ``csv``: x-io style exports (:mod:`headmon.ingest.csvin`);
- a live port: :mod:`headmon.ingest.livecap`.

Output (through :class:`headmon.mcapio.StageWriter`, atomic):

- ``/imu`` (Imu): nominal SI values (:func:`headmon.device.counts_to_si`), time
  ``start_time_ns + sample_index * 1e9 / rate`` (CSV: the file's own times);
- ``/imu_raw`` (RawImu): the int16 counts as the device logged them (device sources only);
- ``/device_orientation`` (DeviceOrientation): a serial capture's ORIENTATION packets (the
  device in COMPUTE_ORIENTATION mode, ``schemas/kalman.md``), Q14 / 16384, timed like ``/imu``;
- ``/events``: gaps (first missing index, how many), CRC errors, resyncs and bad blocks at
  byte offsets, duplicates, out-of-order samples; at most ``max_events_per_kind`` per kind,
  the rest summarised (an ``events_truncated`` event) and counted in ``link_stats``;
- metadata ``device`` (descriptor, start time and where it came from), ``link_stats``
  (flat counters: frames, skipped bytes, CRC failures, gaps, duplicates, blocks ...; per-file
  details in ``files``), ``source`` (format, files, sizes, sha256).

Gaps are never filled. Every source is read in chunks; memory does not grow with length.
"""
from __future__ import annotations

import datetime as _dt
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headmon.device import DEFAULT_DESCRIPTOR, DeviceDescriptor, counts_to_si
from headmon.errors import ConfigError, InputError
from headmon.ingest import sdcard
from headmon.ingest.accounting import EventLog, SequenceTracker, sample_times_ns, unwrap_u32
from headmon.ingest import formats as _formats  # the registry (its modules use core at call time)
from headmon.ingest.formats.base import InputFormat, si_claims
from headmon.mcapio import AsyncWriter  # noqa: F401  (moved beside StageWriter; still imported from here)
from headmon.params import check, param

FORMATS = ("auto", *_formats.names())   # --format's choices: auto + the registry's names, in detection order
SUPPORTED_TEXT = _formats.supported_text()
DETECT_BYTES = _formats.DETECT_BYTES
EMIT_BATCH = 1 << 16   # samples converted and written per StageWriter.write call


def parse_time(text) -> int | None:
    """Unix time in ns from an integer (ns), a float with a unit suffix, or ISO 8601 (UTC if no zone)."""
    if text is None:
        return None
    if isinstance(text, (int, np.integer)):
        return int(text)
    s = str(text).strip()
    if re.fullmatch(r"-?\d+", s):
        return int(s)
    m = re.fullmatch(r"(-?\d+(?:\.\d*)?)\s*(ns|us|ms|s)", s)
    if m:
        return int(round(float(m.group(1)) * {"ns": 1, "us": 1e3, "ms": 1e6, "s": 1e9}[m.group(2)]))
    try:
        d = _dt.datetime.fromisoformat(s.replace("Z", "+00:00"))
    except ValueError:
        raise InputError(f"--start-time: cannot read '{s}'; give ISO 8601 (2026-12-12T10:00:00Z) "
                         f"or an integer of ns since the Unix epoch") from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    delta = d - _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
    return (delta.days * 86400 + delta.seconds) * 10**9 + delta.microseconds * 1000


def parse_where(text):
    """``COLUMN=VALUE`` (``--where``) as ``(column, value)``."""
    if text is None or isinstance(text, tuple):
        return text
    col, eq, val = str(text).partition("=")
    if not eq or not col.strip():
        raise ConfigError(f"'{text}' is not COLUMN=VALUE (e.g. side=left)")
    return col.strip(), val.strip()


@dataclass(frozen=True)
class IngestParams:
    """What ``headmon ingest`` does with its sources: the one place its defaults live (the
    command's options are generated from the :func:`headmon.params.param` fields).

    format: ``auto`` detects; else a name of :data:`headmon.ingest.formats.REGISTRY`.
    strict: any corrupt byte (bad block, truncated block, CRC failure, skipped bytes,
        unknown packet, malformed payload) raises :class:`CorruptInput` with the file and
        byte offset of the first problem, instead of being skipped and counted.
    start_time_ns: Unix time (ns) of sample index 0 (device sources) or of time 0 (CSV).
        None: the SD header's time, the capture's TIME_SYNC_REPLY, else the epoch (0).
    session_id: which session when SD logs of several sessions are given.
    blocks_per_chunk: SD blocks decoded per step (65536 = 32 MiB, 1.77 M samples); bounds memory.
    reorder_window: samples a late sample may trail the newest one and still be sorted in.
    max_events_per_kind: bound of /events per kind (a bad day-long link would give millions).
    columns, csv_rate_hz: CSV column mapping and sample rate (see :mod:`headmon.ingest.csvin`);
        the rate is also the time base of ``--format thesis`` (default 100 Hz).
    write_raw: also write /imu_raw (device sources).
    device_id: the device's id for every source (a CSV's default is ``csv:FILENAME``), so that
        a calibration fitted on one device's files applies to its other recordings.
    where: ``(column, value)``: a CSV's rows of one sensor when the file holds several.
    trust_units: the unit plausibility checks (:mod:`headmon.ingest.plausible`) warn instead
        of refusing.
    sensor: the sensor of a several-sensor file (APDM) to read, by label or case id.
    mount: ``--mount`` spec, the rotation sensor -> FLU applied to /imu (:mod:`headmon.ingest.mount`);
        a run reads it once (:func:`mount_rotation`) and hands the matrix on.
    """

    format: str = param("auto", "Source format (the table in the README's `headmon ingest`); auto detects it by "
                                "content. thesis: the 2012 device's orientation stream (Appendix C), taken only "
                                "when asked for.", choices=FORMATS)
    strict: bool = param(False, "Fail (exit 1) on the first corrupt frame or block instead of skipping and "
                                "counting it.")
    start_time_ns: int | None = param(None, "Unix time of sample index 0 (device) or of time 0 (CSV): ISO 8601 "
                                            "(UTC if no zone) or integer ns. Default: the SD header's time, the "
                                            "capture's TIME_SYNC_REPLY, else the Unix epoch 1970-01-01T00:00:00Z.",
                                      kind=int, option="--start-time", metavar="TIME", parse=parse_time)
    session_id: int | None = param(None, "SD session id to ingest when logs of several sessions are given. "
                                         "Default: the only one.", kind=int, option="--session")
    blocks_per_chunk: int = 8192
    reorder_window: int = param(256, "Samples a late sample may trail the newest one and still be sorted in.",
                                range={"at_least": 0}, option="--window")
    max_events_per_kind: int = 1000
    columns: str | None = param(None, "CSV column mapping FIELD=COLUMN[@UNIT],... with FIELD time, accel, gyro, "
                                      "mag (three columns joined by ';') or accel_x..mag_z; a leading '-' negates "
                                      "a column (accel=ax;ay;-az@g). Default: x-io style names with units.",
                                kind=str, metavar="MAP")
    csv_rate_hz: float | None = param(None, "CSV: sample rate when the time column counts samples (unit "
                                            "'samples'); --format thesis: the stream's frame rate [default: 100].",
                                      unit="Hz", range={"above": 0}, kind=float, option="--rate")
    write_raw: bool = param(True, "Write /imu_raw (the int16 counts); --no-raw leaves it out.", option="--raw")
    csv_block_bytes: int = 16 << 20
    device_id: str | None = param(None, "The device's id, for any source (a CSV's default is csv:FILENAME), so a "
                                        "calibration fitted on this device's files applies to its other "
                                        "recordings.", kind=str, metavar="ID")
    where: tuple | None = param(None, "CSV: only the rows with COLUMN=VALUE (one sensor of a file that holds "
                                      "several, e.g. side=left).", metavar="COLUMN=VALUE", parse=parse_where)
    trust_units: bool = param(False, "Keep the units the file claims even when the data do not look like them "
                                     "(warn instead of refusing).")
    skip_rows: int | None = param(None, "CSV: the header is this line (0 = the first); default: found after any "
                                        "preamble (the first line of names followed by rows of numbers).",
                                  kind=int, range={"at_least": 0}, metavar="N")
    mount: str | None = param(None, "Fixed rotation sensor -> head frame (FLU) applied to /imu: a preset "
                                    "(ear-pa-ml-si, frd, rfu, flu), axes (x,-y,-z), 9 matrix numbers or a "
                                    "quaternion w,x,y,z. Recorded in the metadata.", kind=str, metavar="SPEC")
    sensor: str | None = param(None, "A file that holds several sensors (APDM Opal .h5): the one to read, by its "
                                     "label (Head, Lumbar) or case id. Default: the only one.", kind=str,
                               metavar="LABEL")

    def __post_init__(self):
        check(self)


# --- format detection ------------------------------------------------------------------------

def detect_format(path) -> str:
    """The name of one source's format (:func:`headmon.ingest.formats.detect`: the registry's
    formats by content, in priority order); InputError if none fits."""
    return _formats.detect(path).name


# --- unit plausibility and mount, shared by every source ------------------------------------

class UnitCheck:
    """Feed the first samples (SI) of a recording; at ``CHECK_SAMPLES`` (or at the end) run
    :func:`headmon.ingest.plausible.check_sensors`: a refusal raises InputError naming
    ``where`` (unless ``trust``: then it is a warning; a ``hard`` one, gravity removed, is
    refused whatever), a milder doubt becomes a message. A dead magnetometer (``drop``) is
    in ``dropped`` (a source that holds its samples back until ``done`` writes it as missing:
    ``can_drop``; the others say to fuse it with --no-mag)."""

    def __init__(self, where: str, claims: dict, fs, trust: bool, messages: list, can_drop: bool = False):
        from headmon.ingest.plausible import CHECK_SAMPLES
        self.where, self.claims, self.fs, self.trust, self.messages = where, claims, fs, trust, messages
        self.limit = CHECK_SAMPLES
        self.parts: list = []
        self.n = 0
        self.done = not claims
        self.can_drop = can_drop
        self.dropped: dict[str, str] = {}    # sensor -> why (a dead magnetometer)

    def feed(self, accel, gyro, mag):
        if self.done:
            return
        take = min(len(accel), self.limit - self.n)
        self.parts.append((np.array(accel[:take]), np.array(gyro[:take]), np.array(mag[:take])))
        self.n += take
        if self.n >= self.limit:
            self.finish()

    def finish(self):
        if self.done:
            return
        self.done = True
        from headmon.ingest.plausible import check_sensors
        if not self.parts:
            return
        a, g, m = (np.concatenate([p[k] for p in self.parts]) for k in range(3))
        self.parts = []
        fs = self.fs() if callable(self.fs) else self.fs
        for f in check_sensors(a, g, m, fs, self.claims):
            if f.level == "dead" and not self.can_drop:
                # a device's own log: its samples are what it sent (all zero from a bench test or a
                # dead sensor); said, not refused
                self.messages.append(f"{self.where}: {f.message.split(': a dead')[0]}: a dead or unused sensor?")
                continue
            if f.level == "hard" or (f.level in ("refuse", "dead") and not self.trust):
                raise InputError(f"{self.where}: {f.message}")
            if f.level == "drop":
                if self.can_drop:
                    self.dropped[f.sensor] = f.message
                    self.messages.append(f"{self.where}: {f.message}")
                else:
                    self.messages.append(f"{self.where}: {f.message.split('; the magnetometer')[0]}; fuse it "
                                         "with --no-mag")
                continue
            self.messages.append(f"{self.where}: {f.message}" + (" (--trust-units: kept)" if f.level in ("refuse", "dead")
                                                                  else ""))


def _device_claims(desc: DeviceDescriptor) -> dict:
    """What a device log claims: counts times its header's sensitivities are SI."""
    return si_claims({q: f"{name} counts x the header's {q}_sens" for q, name in
                      (("accel", "accelerometer"), ("gyro", "gyroscope"), ("mag", "magnetometer"))},
                     lambda q: (f"the log header's {q} sensitivity is off by the factor between the two units: "
                                f"correct the device's configuration"),
                     lambda axes: (f"the device's gyroscope axis {axes} is mounted or configured the other way: "
                                   f"correct the firmware"))


def mount_rotation(params: IngestParams) -> np.ndarray | None:
    """``params.mount`` read: the rotation (3, 3), ``v_flu = R @ v_sensor``, or None without one.
    Each run calls it once, before it opens anything (a bad spec fails first), and hands the
    matrix to :class:`DeviceStream` and :func:`device_identity`."""
    if params.mount is None:
        return None
    from headmon.ingest.mount import parse_mount
    return parse_mount(params.mount)


def device_identity(device: dict, params: IngestParams, mount: np.ndarray | None) -> dict:
    """The ``device`` metadata with ``--device-id`` (the source's own id kept beside it) and
    ``--mount`` recorded (every source, the live port included); ``mount`` is
    :func:`mount_rotation` of ``params``."""
    device = dict(device)
    if params.device_id is not None:
        device["device_id_from_source"] = device.get("device_id")
        device["device_id"] = params.device_id
        device["device_id_source"] = "--device-id"
    if params.mount is not None:
        from headmon.ingest.mount import mount_meta
        assert mount is not None, "device_identity: params.mount given without its rotation (mount_rotation)"
        device["mount"] = mount_meta(params.mount, mount)
    return device


# --- the device stream: tracker -> times -> SI -> writer -------------------------------------

class DeviceStream:
    """Order and account a device's samples and write them (shared by files and the live port).

    Set ``descriptor`` and ``start_time_ns`` before the first samples come out (the tracker
    holds the newest ``reorder_window`` samples back, so a DEVICE_INFO that arrives just
    after the first SAMPLES still counts). ``mount``: :func:`mount_rotation` of ``params``,
    applied to /imu.
    """

    def __init__(self, writer, params: IngestParams, events: EventLog, tap=None, mount: np.ndarray | None = None):
        if (mount is None) != (params.mount is None):
            raise ValueError(f"DeviceStream: params.mount is {params.mount!r}; pass its rotation as mount= "
                             "(headmon.ingest.core.mount_rotation), read once per run")
        self.w = writer
        self.tap = tap      # optional callable(t_ns, sample_index, accel, gyro, mag, raw) per written batch
        self.params = params
        self.events = events
        self.tracker = SequenceTracker(window=params.reorder_window)
        self.descriptor: DeviceDescriptor = DEFAULT_DESCRIPTOR
        self._derived = False   # /imu registered as derived from /imu_raw
        self.start_time_ns: int = 0
        self.written = 0
        self.last_t: int | None = None
        self._locked = False
        self.check: UnitCheck | None = None      # set by file sources: a live recording is never refused
        self.mount_R = mount

    @property
    def rate_mhz(self) -> int:
        r = int(round(self.descriptor.sample_rate_hz * 1000))
        if r <= 0:
            raise InputError(f"device descriptor ({self.descriptor.device_id!r}) gives a sample rate of "
                             f"{self.descriptor.sample_rate_hz} Hz; cannot time the samples (pass a log with a valid header)")
        return r

    def now_ns(self) -> int:
        return self.last_t if self.last_t is not None else self.start_time_ns

    def push(self, idx_u32, raw):
        if len(idx_u32):
            self._emit(*self.tracker.feed(idx_u32, raw))

    def close(self):
        self._emit(*self.tracker.finish())
        if self.check is not None:
            self.check.finish()

    def _emit(self, idx, raw):
        tr = self.tracker
        for kind, at, n in tr.new_anomalies:
            self.events.add(kind, self._t(at), at, samples=n)
        if len(idx) == 0:
            return
        self._locked = True
        for first, n in tr.new_gaps:
            self.events.add("gap", self._t(first), first, first_missing_index=int(first), missing_samples=int(n),
                            duration_s=n / self.descriptor.sample_rate_hz)
        # convert and write in cache-sized batches: the arrays of a whole chunk would not fit
        step = EMIT_BATCH
        for s in range(0, len(idx), step):
            i, r = idx[s:s + step], raw[s:s + step]
            t = sample_times_ns(i, self.start_time_ns, self.rate_mhz)
            if t[0] < 0:
                raise InputError(f"sample index {int(i[0])} would be stamped {int(t[0])} ns, before "
                                 f"1970-01-01T00:00:00Z (start time {self.start_time_ns} ns); an MCAP cannot hold "
                                 f"it: pass --start-time with a later time")
            accel, gyro, mag = counts_to_si(r, self.descriptor)
            if self.check is not None:
                self.check.feed(accel, gyro, mag)
            if self.mount_R is not None:
                from headmon.ingest.mount import apply as apply_mount
                accel, gyro, mag = apply_mount(self.mount_R, accel, gyro, mag)
            idx32 = (i & 0xFFFFFFFF).astype(np.uint32)
            if self.params.write_raw and self.mount_R is None and hasattr(self.w, "derive_topic"):
                # /imu is counts x nominal sensitivity: readers compute it from /imu_raw (format 2);
                # a --mount rotation is not a per-axis scale, so a mounted /imu is stored
                if not self._derived:
                    sens = self.descriptor.sensitivities
                    self.w.derive_topic("/imu", "/imu_raw", {"accel": sens[0:3], "gyro": sens[3:6], "mag": sens[6:9]},
                                        "Imu")
                    self._derived = True
            else:
                self.w.write("/imu", "Imu", t, sample_index=idx32, accel=accel, gyro=gyro, mag=mag)
            if self.params.write_raw:
                self.w.write("/imu_raw", "RawImu", t, sample_index=idx32, accel=r[:, 0:3], gyro=r[:, 3:6],
                             mag=r[:, 6:9])
            if self.tap is not None:
                self.tap(t, idx32, accel, gyro, mag, r)
            self.last_t = int(t[-1])
        self.written += len(idx)

    def _t(self, index) -> int:
        return int(sample_times_ns(np.array([index]), self.start_time_ns, self.rate_mhz)[0])


class DeviceOrientationStream:
    """Write the device's own orientation (ORIENTATION packets, COMPUTE_ORIENTATION mode) as
    ``/device_orientation``, timed like ``/imu`` by the sample stream's descriptor and start time.

    Samples are written in stream order; one whose index is not after the last written (a
    repeated or late packet) is not written again but counted (``out_of_order``). Gaps stay gaps.
    """

    def __init__(self, writer, stream: DeviceStream):
        self.w = writer
        self.stream = stream
        self.written = 0
        self.out_of_order = 0
        self.last_t: int | None = None   # time of the last row written
        self._last: int | None = None    # last written index, unwrapped

    def push(self, idx_u32, q14):
        if not len(idx_u32):
            return
        # unwrapped from the last index written (a dropped repeat does not move it)
        idx = unwrap_u32(idx_u32, None if self._last is None else self._last & 0xFFFFFFFF, self._last)
        # keep strictly increasing indices only (repeats and late packets are counted)
        run_max = np.maximum.accumulate(np.concatenate([[self._last if self._last is not None else -1], idx]))[:-1]
        keep = idx > run_max
        self.out_of_order += int(np.count_nonzero(~keep))
        idx, q14 = idx[keep], q14[keep]
        if not len(idx):
            return
        self.stream._locked = True   # the start time and descriptor are now in use
        t = sample_times_ns(idx, self.stream.start_time_ns, self.stream.rate_mhz)
        self.w.write("/device_orientation", "DeviceOrientation", t, sample_index=(idx & 0xFFFFFFFF).astype(np.uint32),
                     orientation=q14.astype(np.float64) / 16384.0)
        self.written += len(idx)
        self._last = int(idx[-1])
        self.last_t = int(t[-1])


# --- source collection -------------------------------------------------------------------------

@dataclass
class _Report:
    """What a format's ingest fills in as it reads (the accumulator behind :class:`IngestResult`)."""

    format: str
    files: list = field(default_factory=list)
    samples: int = 0
    orientation_samples: int = 0   # /device_orientation rows (orientation-mode captures)
    link_stats: dict = field(default_factory=dict)
    device: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)   # human-readable notes for the CLI
    progress: Callable[[int], None] = staticmethod(lambda n: None)  # bytes done since the last call


@dataclass(frozen=True)
class IngestResult:
    """What :func:`ingest` did, typed: the figures of the metadata it wrote (``device``,
    ``link_stats``, ``source``'s files) and the notes for the user."""

    format: str                  # a headmon.ingest.formats name (sdlog, serial, csv, cwa ...)
    files: list[dict]            # each input: path, bytes, sha256 (None for a block device, with a note)
    samples: int                 # /imu rows written
    orientation_samples: int     # /device_orientation rows (orientation-mode captures, APDM)
    link_stats: dict             # the link_stats metadata record (counters of the format; events_by_kind)
    device: dict                 # the device metadata record (device_identity: --device-id, --mount)
    messages: list[str]          # human-readable notes (skipped, dropped, doubtful), a line each

    @classmethod
    def of(cls, report: _Report) -> IngestResult:
        """The result of a finished ingest's report."""
        return cls(format=report.format, files=list(report.files), samples=report.samples,
                   orientation_samples=report.orientation_samples, link_stats=report.link_stats,
                   device=report.device, messages=list(report.messages))


def _file_info(path: Path, hashes=None) -> dict:
    """Path, size and sha256 of one input; ``hashes``: the :func:`headmon.ingest.hashing.session`
    that hashed it while it was read (else it is read once more here)."""
    from headmon.mcapio import file_sha256
    d: dict = {"path": str(path)}
    if sdcard.is_block_device(path):
        d.update(bytes=sdcard._size(path), sha256=None, note="block device: not hashed")
    else:
        d.update(bytes=path.stat().st_size,
                 sha256=hashes.digest(path) if hashes is not None and hashes.state(path) else file_sha256(path))
    return d


def _resolve_format(sources: list[Path], fmt: str) -> InputFormat:
    """The :class:`~headmon.ingest.formats.base.InputFormat` of ``sources`` (``fmt`` a name or auto)."""
    form = _formats.by_name(fmt) if fmt != "auto" else None
    for p in sources:
        if not Path(p).exists():
            raise InputError(f"{p}: no such file or directory")
    if form is not None:
        return form
    found = {p: _formats.detect(p) for p in sources}
    kinds = {f.name for f in found.values()}
    if len(kinds) > 1:
        desc = ", ".join(f"{p} ({k.name})" for p, k in found.items())
        raise InputError(f"sources of different formats were given: {desc}; ingest one recording at a time")
    return next(iter(found.values()))


# options of one format or a few: given for a format that has no use for them, they are refused
# by name (the others apply to every source, or mean nothing where they do not apply)
_FORMAT_OPTIONS = ("session_id", "columns", "csv_rate_hz", "skip_rows", "start_time_ns", "sensor")


def _refuse_options(params: IngestParams, form, source) -> None:
    from dataclasses import fields

    from headmon.params import option_name
    for f in fields(IngestParams):
        if f.name not in _FORMAT_OPTIONS or f.name in form.options or getattr(params, f.name) == f.default:
            continue
        users = ", ".join(x.name for x in _formats.REGISTRY if f.name in x.options)
        raise InputError(f"{option_name(f)} applies to {users}; {source} is read as {form.name} "
                         f"({form.title}): leave {option_name(f)} out")


def write_events_and_device(w, events: EventLog, report: _Report, params: IngestParams, mount) -> None:
    """What every format's ingest ends with: the /events topic, the events counted per kind in
    ``link_stats``, and the ``device`` (:func:`device_identity`) and ``link_stats`` metadata.
    A kind's ``events_truncated`` summary is stamped at the recording's end (its start when it
    has no samples)."""
    events.finalise(report.device.get("end_time_ns") or report.device.get("start_time_ns") or 0)
    t, idx, kinds, details = events.sorted_arrays()
    w.write_events("/events", t, idx, kinds, details)
    report.link_stats["events_by_kind"] = dict(sorted(events.counts.items()))
    report.device = device_identity(report.device, params, mount)
    w.add_metadata("device", report.device)
    w.add_metadata("link_stats", report.link_stats)


def total_bytes(sources) -> int:
    """Bytes a progress bar for :func:`ingest` counts to (regular files and directories' files)."""
    n = 0
    for s in map(Path, sources):
        if s.is_dir():
            n += sum(p.stat().st_size for p in s.rglob("*") if p.is_file())
        elif s.exists():
            n += sdcard._size(s)
    return n


def _prepare_sources(sources: list[Path], params: IngestParams) -> tuple[InputFormat, list[Path]]:
    """The format of ``sources`` and the files it reads (its ``prepare``: a folder's logs ...)."""
    if not sources:
        raise InputError("no input given; pass SD log files, a directory, a capture, a CSV or --port DEV")
    form = _resolve_format(sources, params.format)
    if any(s.is_dir() for s in sources) and form.prepare is None:
        d = next(s for s in sources if s.is_dir())
        raise InputError(f"{d}: is a directory; give the {form.name} file(s) themselves")
    files = form.prepare(sources, params) if form.prepare is not None else list(sources)
    return form, files


def _check_params(params: IngestParams, form: InputFormat, sources: list[Path]) -> None:
    """Refuse, before anything is read, options the format has no use for (``--where`` but for a
    CSV, :data:`_FORMAT_OPTIONS`) and an empty ``--device-id``."""
    if params.where is not None and form.name != "csv":
        raise InputError(f"--where {params.where[0]}={params.where[1]} selects rows of a CSV; {sources[0]} is read as "
                         f"{form.name}, which holds one sensor")
    _refuse_options(params, form, sources[0])
    if params.device_id is not None and not str(params.device_id).strip():
        raise InputError("--device-id: give a non-empty id (e.g. the serial number printed on the device)")


def _finish_output(w, fmt: str, sources: list[Path], file_infos: list[dict], events: EventLog, report: _Report,
                   params: IngestParams, mount, command: str | None) -> None:
    """An output's metadata, all read: events and device (:func:`write_events_and_device`), the
    inputs (``source``, with the sha256 computed while they were read) and ``provenance``."""
    from headmon.mcapio import provenance
    report.files = file_infos
    prov = provenance(command, ())
    prov["inputs"] = [{"path": d["path"], "sha256": d["sha256"]} for d in file_infos]
    if report.samples == 0 and report.orientation_samples == 0:
        report.messages.append(f"no samples found in {', '.join(str(s) for s in sources)} "
                               f"(read as {fmt}; see the link statistics, or force another --format)")
    write_events_and_device(w, events, report, params, mount)
    w.add_metadata("source", {"format": fmt, "files": file_infos, "bytes": sum(d["bytes"] for d in file_infos)})
    w.add_metadata("provenance", prov)


def ingest(sources, output, params: IngestParams = IngestParams(), command: str | None = None,
           progress=None) -> IngestResult:
    """Ingest ``sources`` (paths of one recording) into the MCAP ``output``; returns an
    :class:`IngestResult`.

    ``progress``: called with the number of input bytes done since its last call.

    Raises InputError (missing, unrecognised, wrong version, CSV header problems) and, with
    ``params.strict``, CorruptInput at the first corrupt byte.
    """
    from headmon.ingest import hashing
    from headmon.mcapio import StageWriter, refuse_overwrite
    sources = [Path(s) for s in sources]
    form, files = _prepare_sources(sources, params)
    _check_params(params, form, sources)
    mount = mount_rotation(params)   # read once, and a bad --mount fails before anything is read
    refuse_overwrite(output, files)
    events = EventLog(params.max_events_per_kind)
    report = _Report(format=form.name)
    report.progress = progress or (lambda n: None)
    with hashing.session(files) as hashes, StageWriter(output, command=command) as sw:
        w = AsyncWriter(sw)
        try:
            form.ingest(files, w, params, events, report, mount)
        finally:
            w.join()
        # each input's sha256, computed while it was read (plus any bytes no reader needed)
        file_infos = [_file_info(Path(p), hashes) for p in files]
        _finish_output(sw, form.name, sources, file_infos, events, report, params, mount, command)
    return IngestResult.of(report)


def ingest_split(sources, column: str, output_of: Callable[[str], Path], params: IngestParams = IngestParams(),
                 command: str | None = None) -> list[tuple[str, Path, IngestResult]]:
    """``ingest --split-by COLUMN`` of CSV ``sources``: each file read once, its rows demultiplexed
    by the column's value (:func:`headmon.ingest.formats.csv.ingest_split`) into one MCAP per value,
    ``output_of(value)`` (which may refuse a value that cannot name a file), the same as
    :func:`ingest` with ``where=(column, value)`` writes it; each value is its own sensor, so
    without ``--device-id`` its own device id ``csv:NAME:COLUMN=VALUE``. All or nothing: no
    output is written unless every one is. Returns (value, output, result) in order of appearance."""
    from contextlib import ExitStack
    from dataclasses import replace

    from headmon.ingest import hashing
    from headmon.ingest.formats import csv as csv_format
    from headmon.mcapio import StageWriter, atomic_outputs, refuse_overwrite
    sources = [Path(s) for s in sources]
    form, files = _prepare_sources(sources, params)
    if form.name != "csv":
        raise InputError(f"{sources[0]}: --split-by {column} splits the rows of a CSV; this is read as {form.name} "
                         f"({form.title})")
    mount = mount_rotation(params)
    runs: list[tuple[str, Path, IngestParams, EventLog, _Report, StageWriter]] = []
    with ExitStack() as publish:    # renames every output into place at the end, or none
        with hashing.session(files) as hashes, ExitStack() as writers:

            def open_output(value: str) -> csv_format.OutputTarget:
                # each value is its own sensor: without --device-id each gets its own id, so one
                # ear's calibration is not taken for the other's
                p = replace(params, where=(column, value),
                            device_id=params.device_id or f"csv:{sources[0].name}:{column}={value}")
                out = output_of(value)
                _check_params(p, form, sources)
                refuse_overwrite(out, files)
                (tmp,) = publish.enter_context(atomic_outputs(out))
                sw = writers.enter_context(StageWriter(tmp, command=command))
                events, report = EventLog(p.max_events_per_kind), _Report(format=form.name)
                runs.append((value, out, p, events, report, sw))
                return csv_format.OutputTarget(sw, p, events, report, mount)

            csv_format.ingest_split(files, column, params, open_output)
            file_infos = [_file_info(Path(f), hashes) for f in files]
            for _, _, p, events, report, sw in runs:
                _finish_output(sw, form.name, sources, file_infos, events, report, p, mount, command)
        # every writer closed, before any output is renamed into place
    return [(value, out, IngestResult.of(report)) for value, out, _, _, report, _ in runs]


# --- shared by the device formats and the live port ----------------------------------------

def _device_meta(desc: DeviceDescriptor, source: str, start_ns: int, start_source: str, **extra) -> dict:
    d = desc.to_dict()
    d.update(descriptor_source=source, start_time_ns=int(start_ns), start_time_source=start_source, **extra)
    return d


# --- serial ------------------------------------------------------------------------------------

def _link_events(reader, events, stream, path, final=False):
    for kind, off, detail, index in reader.events.take(final):
        if kind in ("device_info", "time_sync_reply"):
            continue
        if index is None:
            t, index = stream.now_ns(), 0
        else:
            t = stream._t(index)
        events.add(kind, t, index, file=str(path), offset=off, **detail)


_SUM_KEYS = ("bytes_in", "frames", "frame_bytes", "skipped_bytes", "resyncs", "crc_errors", "length_errors",
             "unknown_type", "truncated_tail_bytes", "bad_payload", "lost_frames", "seq_jumps",
             "duplicate_frames", "out_of_order_frames",
             "orientation_frames", "orientation_samples", "samples_decoded")


def _serial_stats(readers, files, stream) -> dict:
    per: list[dict] = [dict(r.stats_dict(), path=str(p)) for r, p in zip(readers, files)]
    total = {k: sum(d.get(k, 0) for d in per) for k in _SUM_KEYS}
    ls = {"source_format": "serial", "files": len(per), "bytes_in": total["bytes_in"],
          "frames_decoded": total["frames"], "frame_bytes": total["frame_bytes"],
          "bytes_skipped": total["skipped_bytes"], "resyncs": total["resyncs"], "crc_errors": total["crc_errors"],
          "length_errors": total["length_errors"], "unknown_types": total["unknown_type"],
          "truncated_tail_bytes": total["truncated_tail_bytes"], "bad_payload": total["bad_payload"],
          "lost_frames": total["lost_frames"], "seq_jumps": total["seq_jumps"],
          "duplicate_frames": total["duplicate_frames"], "out_of_order_frames": total["out_of_order_frames"],
          "orientation_frames": total["orientation_frames"], "orientation_samples": total["orientation_samples"],
          "samples_decoded": total["samples_decoded"]}
    ls["first_problem"] = next(({"file": d["path"], "offset": d["first_problem_offset"]} for d in per
                                if d["first_problem_offset"] is not None), None)
    ls.update(stream.tracker.to_dict())
    ls["per_file"] = per
    return ls
