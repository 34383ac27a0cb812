"""GENEActiv ``.bin`` recordings (Activinsights' text format) as ``headmon ingest`` input.

The file is text (lines end in CR LF or LF): a header of about 59 ``Key:Value`` lines in
sections (Device Identity, Device Capabilities, Configuration Info, Trial Info, Subject Info,
Calibration Data, Memory Status), then pages of ten lines each::

    Recorded Data
    Device Unique Serial Code:051386
    Sequence Number:0
    Page Time:2019-05-21 16:16:43:500
    Unassigned:
    Temperature:28.2
    Battery voltage:4.1642
    Device Status:Recording
    Measurement Frequency:50.0
    <3600 hex digits: 300 samples x 12 digits>

Each sample's 12 hex digits (48 bits) are x, y, z (12-bit two's complement each), then 10
bits of light, the button and a reserved bit. The acceleration is the header's calibration
applied, ``(raw * 100 - offset) / gain`` in g (``x gain``, ``x offset`` ... of Calibration
Data), times standard gravity (9.80665) in m/s^2; the calibration is recorded in the device
metadata. Sample ``j`` of a page is timed ``page time + j / measurement frequency``, as
scikit-digital-health's reader does (each page's own time, so the device's drift between
pages stays as the file has it); the page times are the device's local time, made UTC with
the header's ``Time Zone`` (a file without one is read as UTC and says so). ``sample_index``
is ``sequence number * 300 + j``: a missing page is a gap of 300 samples (counted, never
filled). A page whose first time is before the last sample written (the clock stepped back
between pages) is kept, its early samples stamped with that last time (an MCAP's log times
cannot go back) and counted.

Light (lux), the button, temperature and battery voltage are not read into /imu (it has no
place for them); the subject's details of the header (date of birth, sex, height, weight,
notes) are not copied into the metadata. The device has only an accelerometer: /imu's gyro
and mag are NaN (``has_gyro`` and ``has_mag`` False).

Pages are read in chunks of ``PAGES_PER_CHUNK`` (bounded memory). A corrupt page (a hex line
of the wrong length or with a non-hex digit, a missing or unreadable field, a line where a
page should start) is skipped and counted, with its line number and byte offset
(``bad_page`` event); a page whose sequence number is not after the one before is skipped
and counted (``page_out_of_order``). ``--strict`` refuses the first of either.
"""
from __future__ import annotations

import datetime as _dt
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headmon.errors import CorruptInput, InputError
from headmon.ingest.accounting import EventLog
from headmon.ingest.formats.base import SI_UNITS, InputFormat, one_file, si_claims

G = 9.80665
SAMPLES_PER_PAGE = 300
HEX_PER_PAGE = SAMPLES_PER_PAGE * 12
PAGE_LINES = 10
PAGES_PER_CHUNK = 512          # 153,600 samples per step
_HEX = np.full(256, 255, np.uint8)
for _k, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _k
for _k, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _k
_TIME_RE = re.compile(r"(\d{4})-(\d{1,2})-(\d{1,2}) (\d{1,2}):(\d{1,2}):(\d{1,2})(?::(\d{1,3}))?")
_TZ_RE = re.compile(r"GMT\s*([+-])\s*(\d{1,2}):?(\d{2})?")
_PRIVATE = ("Date of Birth", "Sex", "Height", "Weight", "Handedness Code", "Subject Notes", "Subject Code",
            "Config Notes", "Extract Notes")


def detect(path: Path, head: bytes) -> bool:
    """The header's first line "Device Identity" and its Calibration Data (x gain) within the
    first lines; a text file that merely ends in .bin is not taken."""
    h = head[:16384].lstrip(b"\xef\xbb\xbf")
    return h.startswith(b"Device Identity") and b"\nCalibration Data" in h and b"x gain:" in h


def _time_ns(text: str, tz_ns: int) -> int | None:
    m = _TIME_RE.search(text)
    if not m:
        return None
    y, mo, d, hh, mi, ss = (int(m.group(k)) for k in range(1, 7))
    ms = int(m.group(7) or 0)
    try:
        t = _dt.datetime(y, mo, d, hh, mi, ss, tzinfo=_dt.timezone.utc)
    except ValueError:
        return None
    return int(t.timestamp()) * 10**9 + ms * 10**6 - tz_ns


class Header:
    """The header's fields (``fields``: every Key:Value in order), calibration, rate, pages."""

    def __init__(self, path: Path, fields: dict, lines: int, nbytes: int):
        self.path, self.fields, self.lines, self.bytes = path, fields, lines, nbytes

        def num(key, kind=float):
            v = fields.get(key)
            m = re.search(r"-?\d+(?:\.\d*)?", v or "")
            if not m:
                raise InputError(f"{path}: GENEActiv header: no number in '{key}' ({v!r}); the file's header is damaged")
            return kind(float(m.group(0)))
        self.gain = np.array([num(f"{a} gain") for a in "xyz"])
        self.offset = np.array([num(f"{a} offset") for a in "xyz"])
        if np.any(self.gain == 0):
            raise InputError(f"{path}: GENEActiv header: a calibration gain of 0 ({self.gain.tolist()})")
        self.rate = num("Measurement Frequency")
        if not self.rate > 0:
            raise InputError(f"{path}: GENEActiv header: Measurement Frequency {self.rate} Hz")
        self.pages = num("Number of Pages", int) if "Number of Pages" in fields else None
        self.volts = num("Volts") if "Volts" in fields else None
        self.lux = num("Lux") if "Lux" in fields else None
        tz = fields.get("Time Zone", "")
        m = _TZ_RE.search(tz)
        if m:
            self.tz_ns = (1 if m.group(1) == "+" else -1) * (int(m.group(2)) * 3600 + int(m.group(3) or 0) * 60) * 10**9
            self.tz_text = tz.strip()
        else:
            self.tz_ns, self.tz_text = 0, None

    def device(self) -> dict:
        f = self.fields
        return {"device_id": f"geneactiv:{f.get('Device Unique Serial Code', '?').strip()}",
                "model": f"{f.get('Device Type', 'GENEActiv').strip()} {f.get('Device Model', '').strip()}".strip(),
                "serial_number": f.get("Device Unique Serial Code", "").strip(),
                "firmware_version": f.get("Device Firmware Version", "").strip(),
                "calibration": {**{f"{a}_{k}": float(v[i]) for i, a in enumerate("xyz")
                                   for k, v in (("gain", self.gain), ("offset", self.offset))},
                                "volts": self.volts, "lux": self.lux,
                                "date": f.get("Calibration Date", "").strip() or None,
                                "formula": "g = (raw * 100 - offset) / gain; m/s^2 = g * 9.80665"},
                "accelerometer_range": f.get("Accelerometer Range", "").strip() or None,
                "device_location": f.get("Device Location Code", "").strip() or None,
                "time_zone": self.tz_text, "header_start_time": f.get("Start Time", "").strip() or None}


def read_header(fh, path) -> Header:
    """Read ``fh`` (binary, at byte 0) up to the first "Recorded Data" line (left unread)."""
    fields, n, nbytes = {}, 0, 0
    while True:
        pos = fh.tell()
        line = fh.readline()
        if not line:
            break
        if line.startswith(b"Recorded Data"):
            fh.seek(pos)
            break
        n += 1
        nbytes += len(line)
        if n > 1000:
            raise InputError(f"{path}: no 'Recorded Data' page in the first 1000 lines: not a GENEActiv .bin file")
        text = line.decode("latin-1").rstrip("\r\n")
        k, sep, v = text.partition(":")
        if sep and k.strip() and k.strip() not in fields:
            fields[k.strip()] = v
    if "x gain" not in fields:
        raise InputError(f"{path}: GENEActiv header without Calibration Data (x gain ...); cannot convert the samples")
    return Header(path, fields, n, nbytes)


class _Bad(Exception):
    pass


class _Lines:
    """``fh`` read line by line, counting the lines and bytes read (a page's line number and
    byte offset are named in its events and refusals)."""

    def __init__(self, fh, line_no: int, offset: int):
        self.fh, self.line_no, self.offset = fh, line_no, offset   # lines and bytes before the next one

    def next(self) -> bytes:
        """The next line (b"": the end of the file)."""
        ln = self.fh.readline()
        if ln:
            self.line_no += 1
            self.offset += len(ln)
        return ln

    def next_in_page(self) -> bytes | None:
        """The next line if it is not the start of a page ("Recorded Data") nor the end of the
        file; None (and the line left unread) if it is."""
        pos = self.fh.tell()
        ln = self.fh.readline()
        if not ln or ln.startswith(b"Recorded Data"):
            self.fh.seek(pos)
            return None
        self.line_no += 1
        self.offset += len(ln)
        return ln

    def skip_to_page(self) -> int:
        """Read up to the next page start (left unread); the lines skipped."""
        skipped = 0
        while self.next_in_page() is not None:
            skipped += 1
        return skipped

    def page_body(self) -> list[bytes]:
        """The lines of a page after its "Recorded Data" line: up to the next page start, at most
        ``PAGE_LINES - 1``."""
        body = []
        for _ in range(PAGE_LINES - 1):
            ln = self.next_in_page()
            if ln is None:
                break
            body.append(ln)
        return body


def _parse_page(body: list[bytes], header: Header) -> tuple[int, int, np.ndarray]:
    """(sequence number, page time in ns UTC, 3600 uint8 nibbles) of a page's lines after
    "Recorded Data"; _Bad saying what is wrong (the line count, a field, the data line)."""
    if len(body) != PAGE_LINES - 1:
        raise _Bad(f"a page of {len(body) + 1} lines (expected {PAGE_LINES})")
    f = {}
    for ln in body[:-1]:
        k, _, v = ln.decode("latin-1").partition(":")
        f[k.strip()] = v.strip()
    try:
        seq = int(f["Sequence Number"])
    except (KeyError, ValueError):
        raise _Bad(f"no readable Sequence Number ({f.get('Sequence Number')!r})") from None
    t0 = _time_ns(f.get("Page Time", ""), header.tz_ns)
    if t0 is None:
        raise _Bad(f"no readable Page Time ({f.get('Page Time')!r})")
    hx = body[-1].rstrip(b"\r\n")
    if len(hx) != HEX_PER_PAGE:
        raise _Bad(f"a data line of {len(hx)} hex digits (expected {HEX_PER_PAGE})")
    nib = _HEX[np.frombuffer(hx, np.uint8)]
    if (nib == 255).any():
        col = int(np.flatnonzero(nib == 255)[0])
        raise _Bad(f"a non-hex character {chr(hx[col])!r} at column {col + 1} of the data line")
    fs = f.get("Measurement Frequency")
    if fs is not None:
        try:
            if abs(float(fs) - header.rate) > 1e-6:
                raise _Bad(f"Measurement Frequency {fs} differs from the header's {header.rate:g} Hz")
        except ValueError:
            raise _Bad(f"Measurement Frequency {fs!r} is not a number") from None
    return seq, t0, nib


def _sequence_guess(body: list[bytes]) -> int | None:
    """The sequence number of a corrupt page, if a line of it holds a readable one (the last)."""
    seq_guess = None
    for ln in body:
        if ln.startswith(b"Sequence Number:"):
            try:
                seq_guess = int(ln.split(b":", 1)[1])
            except ValueError:
                pass
    return seq_guess


def iter_pages(fh, path, header: Header, strict: bool, on_bad, on_order=None):
    """Chunks of good pages in increasing sequence number: ``(seq (P,), t0_ns (P,), hex (P, 3600)
    uint8 nibbles, first_line (P,), bytes read)``. ``on_bad(line, offset, why, seq)`` is called for
    every corrupt page skipped, ``on_order(line, offset, seq, after)`` for every page skipped
    because its sequence number is not after the last good page's."""
    rd = _Lines(fh, header.lines, header.bytes)
    last_seq = None
    seqs: list[int] = []
    times: list[int] = []
    hexes: list[np.ndarray] = []
    lines: list[int] = []
    while True:
        start_line, start_off = rd.line_no + 1, rd.offset
        first = rd.next()
        if not first:
            break
        if not first.startswith(b"Recorded Data"):
            # out of step: skip to the next page start, counting what was skipped as one bad page
            why = f"{1 + rd.skip_to_page()} line(s) where a page should start ('Recorded Data')"
            if strict:
                raise CorruptInput(path, start_off, f"line {start_line}: {why}", hint="rerun without --strict to skip "
                                   "and count corrupt pages")
            on_bad(start_line, start_off, why, None)
            continue
        body = rd.page_body()
        try:
            seq, t0, nib = _parse_page(body, header)
        except _Bad as e:
            seq_guess = _sequence_guess(body)
            if strict:
                raise CorruptInput(path, start_off, f"line {start_line}: page {seq_guess if seq_guess is not None else '?'}"
                                   f": {e}", hint="rerun without --strict to skip and count corrupt pages") from None
            on_bad(start_line, start_off, str(e), seq_guess)
            continue
        if last_seq is not None and seq <= last_seq:
            if strict:
                raise CorruptInput(path, start_off, f"line {start_line}: page {seq} comes after page {last_seq}",
                                   hint="rerun without --strict to skip and count such pages")
            if on_order is not None:
                on_order(start_line, start_off, seq, last_seq)
            continue
        last_seq = seq
        seqs.append(seq)
        times.append(t0)
        hexes.append(nib)
        lines.append(start_line)
        if len(seqs) >= PAGES_PER_CHUNK:
            yield np.array(seqs, np.int64), np.array(times, np.int64), np.stack(hexes), np.array(lines), rd.offset
            seqs, times, hexes, lines = [], [], [], []
    if seqs:
        yield np.array(seqs, np.int64), np.array(times, np.int64), np.stack(hexes), np.array(lines), rd.offset


def decode(nib: np.ndarray, header: Header) -> np.ndarray:
    """(P, 3600) nibbles -> (P * 300, 3) acceleration in g, the header's calibration applied."""
    n = nib.reshape(-1, 12).astype(np.int32)
    raw = np.stack([(n[:, 3 * k] << 8) | (n[:, 3 * k + 1] << 4) | n[:, 3 * k + 2] for k in range(3)], axis=1)
    raw = np.where(raw > 2047, raw - 4096, raw)
    return (raw * 100.0 - header.offset) / header.gain


def prepare(sources, params) -> list[Path]:
    one_file(sources, "the GENEActiv .bin file")
    with open(sources[0], "rb") as fh:
        head = fh.read(16384)
    if not detect(Path(sources[0]), head):     # --format geneactiv on another kind of file
        raise InputError(f"{sources[0]}: not a GENEActiv .bin file (it does not start with the 'Device Identity' "
                         f"header holding Calibration Data); leave --format out to detect what it is")
    return [Path(sources[0])]


class _Raw(io.RawIOBase):
    """A file object of :func:`headmon.ingest.hashing.open_input` as a raw stream, for
    ``io.BufferedReader`` (readline) over it."""

    def __init__(self, f):
        self.f = f

    def readinto(self, buf):
        return self.f.readinto(buf)

    def readable(self):
        return True

    def seekable(self):
        return True

    def seek(self, off, whence=0):
        return self.f.seek(off, whence)

    def tell(self):
        return self.f.tell()


def _claims():
    return si_claims({"accel": "x/y/z (calibrated with the header's gain and offset)"},
                     lambda q: "the header's Calibration Data look wrong for this device; --trust-units keeps them")


@dataclass
class _Pass:
    """The pass over the pages, chunk after chunk: what was skipped (corrupt, out of order),
    sequence gaps, samples restamped and written, counted for the events, messages and link_stats."""
    path: Path
    rate: float                   # the header's Measurement Frequency
    events: EventLog              # the /events of the output
    t: int | None = None          # the last time written
    seq: int | None = None        # the last page's sequence number
    t0: int | None = None         # the first time written
    written: int = 0
    restamped: int = 0
    gaps: int = 0
    missing: int = 0
    out_of_order: int = 0
    pages: int = 0
    bad: list[tuple[int, int, str, int | None]] = field(default_factory=list)   # (line, offset, why, seq)

    def on_bad(self, line: int, off: int, why: str, seq: int | None) -> None:
        """A corrupt page skipped: kept for the messages, a ``bad_page`` event."""
        self.bad.append((line, off, why, seq))
        at = seq * SAMPLES_PER_PAGE if seq is not None else (self.seq + 1) * SAMPLES_PER_PAGE \
            if self.seq is not None else 0
        self.events.add("bad_page", self.t if self.t is not None else 0, int(at), file=str(self.path), line=int(line),
                        offset=int(off), reason=why, sequence_number=seq, note="corrupt page skipped")

    def on_order(self, line: int, off: int, seq: int, after: int) -> None:
        """A page skipped for its sequence number: counted, a ``page_out_of_order`` event."""
        self.out_of_order += 1
        self.events.add("page_out_of_order", self.t if self.t is not None else 0, int(seq) * SAMPLES_PER_PAGE,
                        file=str(self.path), line=int(line), offset=int(off), sequence_number=int(seq),
                        after=int(after), note="a page whose sequence number is not after the one before it: skipped")

    def count_gaps(self, seq: np.ndarray, t0: np.ndarray) -> None:
        """Pages missing from the sequence numbers (before and within the chunk): a ``gap`` event
        each, of 300 samples a page (counted, never filled)."""
        pv = np.concatenate([[self.seq if self.seq is not None else seq[0] - 1], seq])
        for k in np.flatnonzero(np.diff(pv) > 1):
            miss_pages = int(pv[k + 1] - pv[k] - 1)
            self.gaps += 1
            self.missing += miss_pages * SAMPLES_PER_PAGE
            self.events.add("gap", int(self.t if k == 0 and self.t is not None else t0[max(int(k) - 1, 0)]),
                            int(pv[k] + 1) * SAMPLES_PER_PAGE, first_missing_index=int(pv[k] + 1) * SAMPLES_PER_PAGE,
                            missing_samples=miss_pages * SAMPLES_PER_PAGE, missing_pages=miss_pages,
                            duration_s=miss_pages * SAMPLES_PER_PAGE / self.rate,
                            note="pages missing from the sequence numbers")

    def stamp(self, t: np.ndarray, idx: np.ndarray, lines: np.ndarray) -> np.ndarray:
        """The times written: samples before the last one written are stamped with it (an MCAP's
        log times cannot go back), counted, one ``time_backwards`` event per chunk; the first
        time is kept (refused before 1970)."""
        start = self.t if self.t is not None else t[0]
        tw = np.maximum.accumulate(np.concatenate([[start], t]))[1:]
        moved = int(np.count_nonzero(tw != t))
        if moved:
            k = int(np.flatnonzero(tw != t)[0])
            self.events.add("time_backwards", int(tw[k]), int(idx[k]), file=str(self.path),
                            line=int(lines[k // SAMPLES_PER_PAGE]), went_back_ns=int(tw[k] - t[k]), samples=moved,
                            note="a page's time is before the last sample written; its samples are kept, stamped "
                                 "with that time")
            self.restamped += moved
        if self.t0 is None:
            self.t0 = int(tw[0])
            if tw[0] < 0:
                raise InputError(f"{self.path}: the first page's time is before 1970; an MCAP cannot hold it")
        return tw


def ingest(files, w, params, events, report, mount) -> None:
    from headmon.ingest import hashing
    from headmon.ingest.core import UnitCheck
    from headmon.ingest.mount import apply as apply_mount
    path = Path(files[0])
    size = path.stat().st_size
    with hashing.open_input(path) as raw, io.BufferedReader(_Raw(raw), 1 << 20) as fh:
        header = read_header(fh, path)
        run = _Pass(path, header.rate, events)
        check = UnitCheck(str(path), _claims(), header.rate, params.trust_units, report.messages)
        done = header.bytes
        j = np.arange(SAMPLES_PER_PAGE, dtype=np.int64)
        offs_ns = np.round(j * 1e9 / header.rate).astype(np.int64)
        for seq, t0, nib, lines, at_byte in iter_pages(fh, path, header, params.strict, run.on_bad, run.on_order):
            report.progress(at_byte - done)
            done = at_byte
            run.count_gaps(seq, t0)
            acc = decode(nib, header) * G
            t = (t0[:, None] + offs_ns[None, :]).ravel()               # page time + j / frequency
            idx = (seq[:, None] * SAMPLES_PER_PAGE + j[None, :]).ravel()
            tw = run.stamp(t, idx, lines)
            nan3 = np.full_like(acc, np.nan)
            check.feed(acc, nan3, nan3)
            am, gm, mm = apply_mount(mount, acc, nan3, nan3)
            w.write("/imu", "Imu", tw, sample_index=(idx & 0xFFFFFFFF).astype(np.uint32), accel=am, gyro=gm, mag=mm)
            run.written += len(idx)
            run.pages += len(seq)
            run.t = int(tw[-1])
            run.seq = int(seq[-1])
        check.finish()
        report.progress(size - done)
    report.messages.extend(_messages(path, header, run))
    _describe(report, path, header, run)


def _messages(path: Path, header: Header, run: _Pass) -> list[str]:
    """The notes for the CLI: pages skipped, samples restamped, no time zone, a file cut short."""
    out = []
    bad = run.bad
    if bad:
        line, off, why, _s = bad[0]
        out.append(f"{path}: skipped {len(bad)} corrupt page(s) (first at line {line}, byte {off}: {why}); "
                   f"the other {run.pages:,} pages were read (--strict fails instead)")
    if run.out_of_order:
        out.append(f"{path}: skipped {run.out_of_order} page(s) whose sequence number is not after the "
                   f"page before them")
    if run.restamped:
        out.append(f"{path}: {run.restamped:,} sample(s) of pages whose time goes back before the last "
                   f"sample written were kept, stamped with that time")
    if header.tz_text is None:
        out.append(f"{path}: the header has no readable Time Zone ('GMT +hh:mm'); the page times (the "
                   f"device's local time) were read as UTC")
    if header.pages is not None and run.pages + len(bad) + run.out_of_order < header.pages:
        out.append(f"{path}: the header says {header.pages:,} pages, {run.pages + len(bad):,} were "
                   f"found: the file ends early (a cut copy?)")
    return out


def _describe(report, path: Path, header: Header, run: _Pass) -> None:
    """The report's samples, link_stats and device metadata (the header's, with the times read)."""
    bad = run.bad
    report.samples = run.written
    report.link_stats = {"source_format": "geneactiv", "pages_in_header": header.pages, "pages_read": run.pages,
                         "bad_pages": len(bad), "pages_out_of_order": run.out_of_order,
                         "first_problem": ({"file": str(path), "line": bad[0][0], "offset": bad[0][1]} if bad else None),
                         "bad_page_list": [{"line": ln, "offset": o, "reason": why, "sequence_number": s}
                                           for ln, o, why, s in bad[:100]],
                         "samples_written": run.written, "sequence_gaps": run.gaps,
                         "missing_samples": run.missing, "samples_restamped": run.restamped}
    dev = header.device()
    dev.update({"sample_rate_hz": header.rate, "start_time_ns": run.t0, "end_time_ns": run.t,
                "start_time_source": ("the first page's Page Time (local time, made UTC with the header's Time Zone "
                                      f"{header.tz_text})" if header.tz_text else
                                      "the first page's Page Time, read as UTC (no Time Zone in the header)"),
                "time_source": "each page's Page Time + sample / Measurement Frequency",
                "units": dict(SI_UNITS), "has_gyro": False, "has_mag": False,
                "calibrated": "yes: the header's Calibration Data (gain and offset per axis) applied",
                "not_read": "light, button, temperature, battery voltage; the header's subject details"})
    report.device = dev


def summary(path) -> dict:
    """Header facts, the first and the last page's time and sequence number (the file's tail only)."""
    path = Path(path)
    with open(path, "rb") as fh:
        header = read_header(fh, path)
        first = fh.read(512).decode("latin-1")
        size = path.stat().st_size
        fh.seek(max(header.bytes, size - 2 * (HEX_PER_PAGE + 400)))
        tail = fh.read().decode("latin-1")

    def page(text, last):
        seqs = re.findall(r"Sequence Number:\s*(\d+)", text)
        times = re.findall(r"Page Time:([^\r\n]*)", text)
        if not seqs or not times:
            return None, None
        s, t = (seqs[-1], times[-1]) if last else (seqs[0], times[0])
        return int(s), _time_ns(t, header.tz_ns)
    s0, t0 = page(first, False)
    s1, t1 = page(tail, True)
    end = t1 + int(round((SAMPLES_PER_PAGE - 1) * 1e9 / header.rate)) if t1 is not None else None
    dev = header.device()
    return {"path": str(path), "kind": "raw", "title": FORMAT.title, "bytes": size,
            "device_id": dev["device_id"], "model": dev["model"], "firmware_version": dev["firmware_version"],
            "sample_rate_hz": header.rate, "pages_in_header": header.pages,
            "first_page": s0, "last_page": s1,
            "start_utc": (np.datetime_as_string(np.datetime64(t0, "ns"), unit="ms") + "Z") if t0 is not None else None,
            "start_time_ns": t0, "end_time_ns": end,
            "duration_s": (end - t0) / 1e9 if end is not None and t0 is not None else None,
            "time_zone": header.tz_text, "sensors": ["accel"], "calibration": dev["calibration"]}


FORMAT = InputFormat(
    name="geneactiv", title="GENEActiv .bin (Activinsights' text pages)",
    sensors="accel (light, temperature not read)", suffixes=(".bin",), detect=detect, ingest=ingest,
    prepare=prepare, summary=summary,
    options=("strict", "device_id", "trust_units", "mount", "max_events_per_kind"), priority=30)
