"""``cwa``: Axivity AX3 (accelerometer) and AX6 (gyroscope + accelerometer) recordings.

The layout is OpenMovement's ``cwa.h`` (as its ``cwa-convert`` and ``openmovement-python``'s
``cwa_load`` read it):

- a header block "MD" (1024 bytes): hardware type (AX3 0x00/0xFF/0x17, AX6 0x64), device id
  (16 bits + an upper word), session id, logging window, sensor configuration (gyro range
  ``8000 / 2^n`` dps in the low nibble), rate code (``3200 / 2^(15 - (c & 15))`` Hz, range
  ``16 >> (c >> 6)`` g), firmware revision, and 448 bytes of URL-encoded annotations;
- data sectors "AX" (512 bytes each): device id or, top bit set, a 15-bit fraction of the
  time stamp's second; session id; sequence id (0, 1, 2 ...); the RTC time packed
  ``YYYYYYMM MMDDDDDh hhhhmmmm mmssssss``; light (low 10 bits; the AX6's accel scale
  ``1/2^(8+n) g`` in bits 13-15 and gyro range ``8000/2^n`` dps in bits 10-12); temperature;
  events; battery; rate code; ``numAxesBPS`` (axes in the top nibble; 2 = 16-bit values,
  0 = three 10-bit values + a 2-bit exponent in one 32-bit word); ``timestampOffset`` (the
  sample index within the sector at which the time stamp holds); ``sampleCount``; 480 bytes
  of samples (AX6: gyro x y z then accel x y z); a checksum word: the 256 16-bit words of a
  good sector sum to 0.

Reading: ``np.frombuffer`` over chunks of ``SECTORS_PER_CHUNK`` sectors (bounded memory).
Every sector is checked (checksum, "AX" and length, the first sector's format and rate, a
valid time, sequence id after the one before); a bad one is skipped, counted in
``link_stats`` and an event at its time with its byte offset (``--strict``: CorruptInput
naming the file and offset). A jump of the sequence id is a ``gap`` event (its samples are
missing, never filled).

Times: as ``cwa_load`` does, each good sector gives an anchor: the sample position
``sequenceId * samplesPerSector + timestampOffset`` (the offset's shim undone when the
fractional second is present) is at ``RTC second + fraction / 65536``; a sample's time is
interpolated linearly between the anchors around it, and extrapolated from the nearest pair
before the first and after the last anchor (``cwa_load`` holds the last anchor's time there).
Anchors whose time does not move forward are dropped (counted); between two anchors whose
implied rate is more than ``CLOCK_JUMP`` from the nominal one (the clock was set while
logging) the nominal rate is used and the jump is an event. The device's clock is what the
configuring computer set, usually local time; the file holds no zone: the times are stored
as if UTC, and the recording says so.

Units: accel counts / 2^(8+n) g x 9.80665 m/s^2; gyro counts x range / 32768 deg/s in rad/s.
Light, temperature and battery (one value per sector) are not kept (not on /imu, no topic
of their own). AX3: gyro columns NaN, ``has_gyro: False``; no magnetometer.
"""
from __future__ import annotations

import urllib.parse
from pathlib import Path

import numpy as np

from headmon.errors import CorruptInput, InputError
from headmon.ingest import core
from headmon.ingest.formats.base import SI_UNITS, InputFormat, one_file, si_claims
from headmon.quat import GRAVITY

SECTOR = 512
HEADER_BYTES = 1024
SECTORS_PER_CHUNK = 8192           # 4 MiB read at a time
CLOCK_JUMP = 0.05                  # an anchor pair whose rate is more than 5 % off nominal: a clock jump
AX_MAGIC = 0x5841                  # "AX" little-endian
HINT = "rerun without --strict to skip and count bad sectors"

SECTOR_DTYPE = np.dtype([
    ("header", "<u2"), ("length", "<u2"), ("device_fractional", "<u2"), ("session_id", "<u4"),
    ("sequence_id", "<u4"), ("timestamp", "<u4"), ("light", "<u2"), ("temperature", "<u2"), ("events", "u1"),
    ("battery", "u1"), ("rate_code", "u1"), ("num_axes_bps", "u1"), ("timestamp_offset", "<i2"),
    ("sample_count", "<u2"), ("data", "V480"), ("checksum", "<u2")])
assert SECTOR_DTYPE.itemsize == SECTOR


def rate_hz(code: int) -> float:
    return 3200.0 / (1 << (15 - (code & 0x0F)))


def unpack_time_s(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Packed RTC values -> (Unix seconds int64, valid bool); the clock's date taken as UTC."""
    v = np.asarray(v, np.int64)
    year = ((v >> 26) & 0x3F) + 2000
    month = (v >> 22) & 0x0F
    day = (v >> 17) & 0x1F
    h, m, s = (v >> 12) & 0x1F, (v >> 6) & 0x3F, v & 0x3F
    ok = (month >= 1) & (month <= 12) & (day >= 1) & (day <= 31) & (h < 24) & (m < 60) & (s < 60)
    months = (year - 1970) * 12 + np.where(ok, month, 1) - 1
    days = months.astype("datetime64[M]").astype("datetime64[D]").astype(np.int64) + np.where(ok, day, 1) - 1
    return days * 86400 + h * 3600 + m * 60 + s, ok


# --- the header ---------------------------------------------------------------------------------

def read_header(path: Path) -> dict:
    """The "MD" block's fields (InputError if the file does not start with one)."""
    with open(path, "rb") as f:
        b = f.read(HEADER_BYTES)
    if len(b) < HEADER_BYTES or b[:2] != b"MD":
        raise InputError(f"{path}: byte 0: not an Axivity .cwa file (no 1024-byte 'MD' header block; found "
                         f"{b[:2]!r}, {len(b)} bytes)")
    u16 = lambda o: int.from_bytes(b[o:o + 2], "little")   # noqa: E731
    u32 = lambda o: int.from_bytes(b[o:o + 4], "little")   # noqa: E731
    hw = b[4]
    device_type = {0x00: "AX3", 0xFF: "AX3", 0x17: "AX3", 0x64: "AX6"}.get(hw, f"0x{hw:02x}")
    dev = u16(5)
    upper = u16(11)
    if upper != 0xFFFF:
        dev |= upper << 16
    cfg, code = b[35], b[36]
    ann = b[64:512].decode("ascii", errors="replace").rstrip(" \x00\xff")
    annotations = {k: v for k, v in urllib.parse.parse_qsl(ann, keep_blank_values=True)}
    start, ok = unpack_time_s(np.array([u32(13)]))
    return {"packet_length": u16(2), "hardware_type": hw, "device_type": device_type, "device_id": dev,
            "session_id": u32(7), "sensor_config": cfg, "rate_code": code, "sample_rate_hz": rate_hz(code),
            "accel_range_g": 16 >> (code >> 6),
            "gyro_range_dps": (8000 / (1 << (cfg & 0x0F))) if cfg not in (0x00, 0xFF) else None,
            "firmware_revision": b[41], "annotations": annotations,
            "logging_start_packed": u32(13), "logging_end_packed": u32(17)}


def detect(path: Path, head: bytes) -> bool:
    """The "MD" header block (packet length 1020), and where a sector follows, "AX" or an
    erased sector. A file named ``.cwa`` without them is refused, naming what it found."""
    if len(head) >= 4 and head[:2] == b"MD" and int.from_bytes(head[2:4], "little") == 1020:
        nxt = head[HEADER_BYTES:HEADER_BYTES + 2]
        return len(nxt) < 2 or nxt == b"AX" or nxt in (b"\xff\xff", b"\x00\x00")
    if path.is_file() and path.suffix.lower() == ".cwa":
        text = head[:64].decode("utf-8", errors="replace")
        raise InputError(f"{path}: not an Axivity .cwa recording (no 'MD' header block at byte 0; it starts "
                         f"{text[:40]!r}); a .cwa file comes from the device (OmGui, or copied from its drive); "
                         f"if it is another format, rename it or give --format")
    return False


def prepare(sources, params):
    return [one_file(sources, "the .cwa file")]


# --- the sectors --------------------------------------------------------------------------------

class _Layout:
    """What the first good sector says of every sector: axes, packing, samples per sector."""

    def __init__(self, rec, path, hdr):
        self.num_axes_bps = int(rec["num_axes_bps"])
        self.rate_code = int(rec["rate_code"])
        self.channels = (self.num_axes_bps >> 4) & 0x0F
        bpa = self.num_axes_bps & 0x0F
        if self.channels == 3 and bpa == 0:
            self.packed, self.spb = True, 120
        elif bpa == 2 and self.channels in (3, 6, 9):
            self.packed, self.spb = False, 480 // (2 * self.channels)
        else:
            raise InputError(f"{path}: numAxesBPS 0x{self.num_axes_bps:02x} ({self.channels} axes, packing "
                             f"{bpa}): not a layout of the AX3 or AX6 (3 axes packed or 16-bit, 6 axes 16-bit)")
        if self.channels == 9:
            raise InputError(f"{path}: 9-axis sectors (a magnetometer): not read (AX3 and AX6 only)")
        self.rate_hz = rate_hz(self.rate_code) if self.rate_code else float(rec["timestamp_offset"])
        self.has_gyro = self.channels >= 6
        self.header_gyro_range = hdr["gyro_range_dps"]


def _decode(recs, data, lay: _Layout):
    """Samples of good sectors ``recs`` (their 480 sample bytes ``data``, (n, 480) uint8,
    contiguous): (accel m/s^2 (N*spb, 3), gyro rad/s or NaN)."""
    n = len(recs)
    light = recs["light"].astype(np.int64)
    if lay.packed:
        v = data.view("<u4").astype(np.int64)                      # (n, 120)
        e = v >> 30
        axes = [((((v >> (10 * k)) & 0x3FF) ^ 0x200) - 0x200) << e for k in range(3)]
        counts = np.stack(axes, axis=-1).reshape(-1, 3)
        unit = np.repeat(1 << (8 + ((light >> 13) & 0x07)), lay.spb)[:, None]
        accel = counts * (GRAVITY / unit)
        gyro = np.full_like(accel, np.nan)
        return accel, gyro
    vals = data[:, :lay.spb * 2 * lay.channels].view("<i2").reshape(n * lay.spb, lay.channels).astype(np.float64)
    unit = np.repeat(1 << (8 + ((light >> 13) & 0x07)), lay.spb)[:, None]
    if lay.has_gyro:
        bits = (light >> 10) & 0x07
        default = lay.header_gyro_range or 2000.0
        rng = np.where(bits != 0, 8000.0 / (1 << bits), default)
        gscale = np.repeat(rng / 32768.0 * (np.pi / 180.0), lay.spb)[:, None]
        return vals[:, 3:6] * (GRAVITY / unit), vals[:, 0:3] * gscale
    return vals[:, 0:3] * (GRAVITY / unit), np.full((len(vals), 3), np.nan)


def _anchors(recs, lay: _Layout):
    """(position, time ns) of each sector's time stamp (module docstring), as cwa_load does."""
    whole, _ok = unpack_time_s(recs["timestamp"])
    off = recs["timestamp_offset"].astype(np.int64)
    dev = recs["device_fractional"].astype(np.int64)
    frac = np.where(dev & 0x8000, (dev & 0x7FFF) << 1, 0)
    off = off + np.where(dev & 0x8000, (frac * int(lay.rate_hz)) >> 16, 0)
    pos = recs["sequence_id"].astype(np.int64) * lay.spb + off
    t = whole * 1_000_000_000 + (frac * 1_000_000_000 + (1 << 15)) // 65536
    return pos, t


class _Reader:
    """One .cwa file, sector by sector in chunks (module docstring); ``chunks()`` yields
    (sample_index int64, t_ns int64, accel, gyro) ready to write."""

    def __init__(self, path: Path, params, events, report):
        self.path, self.params, self.events, self.report = path, params, events, report
        self.hdr = read_header(path)
        self.size = path.stat().st_size
        self.n_sectors = (self.size - HEADER_BYTES) // SECTOR
        self.tail = (self.size - HEADER_BYTES) % SECTOR
        self.lay: _Layout | None = None
        self.st = {"sectors": 0, "good_sectors": 0, "bad_sectors": 0, "checksum_errors": 0, "header_errors": 0,
                   "format_changes": 0, "bad_timestamps": 0, "sequence_errors": 0, "sequence_gaps": 0,
                   "missing_samples": 0, "partial_sectors": 0, "truncated_bytes": int(self.tail),
                   "clock_anchors_rejected": 0, "clock_jumps": 0}
        self.first_problem: int | None = None
        self._bad_events: list = []
        self.last_seq: int | None = None        # the last good sector's sequence id
        self.last_q: int | None = None          # ... and its place (sectors after the header)
        self.anchor: tuple[int, int] | None = None   # the last accepted anchor (pos, t)
        self.first_slope: float | None = None
        # samples past the last anchor (pos, accel, gyro): they wait for the next one
        self.pending: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._period_ns: float | None = None     # set with the layout (the first good sector)
        self.t_first: int | None = None
        self.t_last: int | None = None

    @property
    def period_ns(self) -> float:
        """ns per sample at the sectors' nominal rate (read only once the layout is known)."""
        assert self._period_ns is not None, "the sample period is known from the first good sector on"
        return self._period_ns

    # damage: counted, an event at its time and offset (once the chunk's anchors time it), or
    # CorruptInput with --strict
    def _bad(self, kind: str, offset: int, what: str, seq_est: int | None, **detail):
        self.st["bad_sectors"] += 1
        if self.first_problem is None:
            self.first_problem = offset
        if self.params.strict:
            raise CorruptInput(self.path, offset, what, hint=HINT)
        idx = seq_est * self.lay.spb if (seq_est is not None and self.lay) else 0
        self._bad_events.append(("bad_sector", idx, dict(file=str(self.path), offset=int(offset), reason=kind,
                                                          note=what)))

    def _emit_bad(self, a_pos=None, a_t=None):
        for kind, idx, detail in self._bad_events:
            if a_pos is not None and len(a_pos) >= 2:
                t = int(self._interp(np.array([idx]), a_pos, a_t)[0]) + getattr(self, "_shift", 0)
            else:
                t = self._time_of(idx)
            self.events.add(kind, t, idx, **detail)
        self._bad_events = []

    def _time_of(self, pos: int) -> int:
        """A time for an event at sample position ``pos`` (nominal rate from the last anchor)."""
        if self.anchor is None:
            return int(self.t_last or 0)
        return int(self.anchor[1] + (pos - self.anchor[0]) * self.period_ns) + getattr(self, "_shift", 0)

    def chunks(self):
        from headmon.ingest.hashing import open_input
        with open_input(self.path) as f:
            f.seek(HEADER_BYTES)
            for first in range(0, self.n_sectors, SECTORS_PER_CHUNK):
                n = min(SECTORS_PER_CHUNK, self.n_sectors - first)
                buf = f.read(n * SECTOR)
                n = len(buf) // SECTOR
                if n == 0:
                    break
                self.report.progress(len(buf))
                out = self._chunk(np.frombuffer(buf, SECTOR_DTYPE, count=n),
                                  np.frombuffer(buf, np.uint8, count=n * SECTOR).reshape(n, SECTOR),
                                  HEADER_BYTES + first * SECTOR)
                if out is not None:
                    yield out
            if self.tail:
                f.read()       # (hashed with the rest)
        if self.tail:
            off = HEADER_BYTES + self.n_sectors * SECTOR
            if self.first_problem is None:
                self.first_problem = off
            if self.params.strict:
                raise CorruptInput(self.path, off, f"truncated sector: {self.tail} bytes after the last whole "
                                   f"512-byte sector (the recording was cut, or copied short)", hint=HINT)
            idx = (self.last_seq + 1) * self.lay.spb if (self.last_seq is not None and self.lay) else 0
            self.events.add("truncated_sector", self._time_of(idx), idx, file=str(self.path), offset=int(off),
                            lost_bytes=int(self.tail))
        self._emit_bad()
        last = self._flush()
        if last is not None:
            yield last

    def _chunk(self, recs, raw, base):
        st = self.st
        n = len(recs)
        words = raw.view("<u2")
        st["sectors"] += n
        csum_ok = words.sum(axis=1, dtype=np.uint16) == 0
        hdr_ok = (recs["header"] == AX_MAGIC) & (recs["length"] == 508)
        if self.lay is None:
            good0 = np.flatnonzero(csum_ok & hdr_ok)
            if len(good0) == 0:
                self._all_bad(recs, csum_ok, hdr_ok, np.zeros(n, bool), np.zeros(n, bool), base)
                self._emit_bad()
                return None
            self.lay = _Layout(recs[good0[0]], self.path, self.hdr)
            self._period_ns = 1e9 / self.lay.rate_hz
        lay = self.lay
        fmt_ok = (recs["num_axes_bps"] == lay.num_axes_bps) & (recs["rate_code"] == lay.rate_code)
        _, time_ok = unpack_time_s(recs["timestamp"])
        count_ok = (recs["sample_count"] >= 1) & (recs["sample_count"] <= lay.spb)
        good = csum_ok & hdr_ok & fmt_ok & time_ok & count_ok
        # sequence: each good sector's id after every one before (a repeat or a step back is bad)
        seq = recs["sequence_id"].astype(np.int64)
        prev = -1 if self.last_seq is None else self.last_seq
        gseq = np.where(good, seq, -1)
        run = np.maximum.accumulate(np.concatenate([[prev], gseq]))[:-1]
        seq_ok = ~good | (seq > run)
        bad = ~(good & seq_ok)
        if bad.any():
            self._all_bad(recs, csum_ok, hdr_ok, fmt_ok & time_ok & count_ok, good & ~seq_ok, base, only=bad)
        keep = np.flatnonzero(~bad)
        if len(keep) == 0:
            self._emit_bad()
            return None
        data = raw[keep, 30:510] if len(keep) < n else raw[:, 30:510].copy()
        recs = recs[keep]
        seq = seq[keep]
        st["good_sectors"] += len(keep)
        # sequence gaps: missing sectors (their samples are missing; a gap event each)
        steps = np.diff(np.concatenate([[prev], seq])) if self.last_seq is not None else \
            np.concatenate([[1], np.diff(seq)])
        for k in np.flatnonzero(steps > 1):
            missing = int(steps[k] - 1) * lay.spb
            first_missing = (int(seq[k]) - int(steps[k]) + 1) * lay.spb
            st["sequence_gaps"] += 1
            st["missing_samples"] += missing
            self._bad_events.append(("gap", first_missing, dict(
                first_missing_index=first_missing, missing_samples=missing, duration_s=missing / lay.rate_hz,
                file=str(self.path), offset=int(base + keep[k] * SECTOR),
                note=f"sequence id {int(seq[k]) - int(steps[k])} -> {int(seq[k])}: sectors missing")))
        self.last_seq = int(seq[-1])
        self.last_q = int((base - HEADER_BYTES) // SECTOR + keep[-1])
        counts = recs["sample_count"].astype(np.int64)
        st["partial_sectors"] += int(np.count_nonzero(counts < lay.spb))
        accel, gyro = _decode(recs, data, lay)
        pos = (seq[:, None] * lay.spb + np.arange(lay.spb)).reshape(-1)
        valid = (np.arange(lay.spb)[None, :] < counts[:, None]).reshape(-1)
        if not valid.all():
            pos, accel, gyro = pos[valid], accel[valid], gyro[valid]
        a_pos, a_t = _anchors(recs, lay)
        out = self._timed(pos, accel, gyro, a_pos, a_t, base + keep * SECTOR)
        self._emit_bad(*self._chunk_anchors)
        return out

    def _all_bad(self, recs, csum_ok, hdr_ok, rest_ok, seq_bad, base, only=None):
        st = self.st
        idx = np.flatnonzero(only) if only is not None else np.arange(len(recs))
        good = np.flatnonzero(~only) if only is not None else np.empty(0, np.int64)
        q0 = (base - HEADER_BYTES) // SECTOR
        for k in idx:
            off = base + int(k) * SECTOR
            # where its samples were: counted from the nearest good sector before it (or after it)
            before = good[good < k]
            after = good[good > k]
            if len(before):
                est = int(recs["sequence_id"][before[-1]]) + int(k - before[-1])
            elif self.last_seq is not None:
                est = self.last_seq + (q0 + int(k) - self.last_q)
            elif len(after):
                est = max(0, int(recs["sequence_id"][after[0]]) - int(after[0] - k))
            else:
                est = None
            if not csum_ok[k]:
                st["checksum_errors"] += 1
                blank = np.all(recs[k:k + 1].view(np.uint8) == 0xFF) or np.all(recs[k:k + 1].view(np.uint8) == 0)
                self._bad("checksum", off, "sector checksum wrong (its 16-bit words do not sum to 0)"
                          + (": an erased or blank sector" if blank else ""), est)
            elif not hdr_ok[k]:
                st["header_errors"] += 1
                self._bad("header", off, f"sector is not an 'AX' data sector of 512 bytes (starts "
                          f"{recs[k:k + 1].view(np.uint8)[:2].tobytes()!r})", est)
            elif seq_bad[k]:
                st["sequence_errors"] += 1
                self._bad("sequence", off, f"sector sequence id {int(recs['sequence_id'][k])} is not after the "
                          f"previous good sector's ({self.last_seq}): a repeated or misplaced sector", est)
            else:
                _, tok = unpack_time_s(recs["timestamp"][k:k + 1])
                if not tok[0]:
                    st["bad_timestamps"] += 1
                    what = f"sector time stamp 0x{int(recs['timestamp'][k]):08x} is no date"
                else:
                    st["format_changes"] += 1
                    what = (f"sector layout changed (numAxesBPS 0x{int(recs['num_axes_bps'][k]):02x}, rate code "
                            f"0x{int(recs['rate_code'][k]):02x}, {int(recs['sample_count'][k])} samples) from the "
                            f"first sector's")
                self._bad("format", off, what, est)

    def _timed(self, pos, accel, gyro, a_pos, a_t, a_off):
        """Time the samples by the anchors (module docstring); hold back those after the last."""
        st = self.st
        # anchors must move forward in time (and position: sequence ids already do)
        t_prev = self.anchor[1] if self.anchor is not None else np.iinfo(np.int64).min
        run = np.maximum.accumulate(np.concatenate([[t_prev], a_t]))[:-1]
        ok = a_t > run
        for k in np.flatnonzero(~ok):
            st["clock_anchors_rejected"] += 1
            self.events.add("clock_anchor_rejected", int(run[k]), int(a_pos[k]) & 0xFFFFFFFF, file=str(self.path),
                            offset=int(a_off[k]), note="sector time stamp not after the one before: not used")
        a_pos, a_t = a_pos[ok], a_t[ok]
        if self.pending is not None:
            pp, pa, pg = self.pending
            pos, accel, gyro = np.concatenate([pp, pos]), np.concatenate([pa, accel]), np.concatenate([pg, gyro])
            self.pending = None
        if self.anchor is not None:
            a_pos = np.concatenate([[self.anchor[0]], a_pos])
            a_t = np.concatenate([[self.anchor[1]], a_t])
        self._chunk_anchors = (None, None)
        if len(a_pos) == 0:
            self.pending = (pos, accel, gyro)
            return None
        if len(a_pos) >= 2 and self.first_slope is None:
            self.first_slope = self._slope(a_pos[0], a_t[0], a_pos[1], a_t[1], event=False)
        # samples up to the last anchor can be timed now; the rest wait for the next anchor
        last_pos = int(a_pos[-1])
        now = pos < last_pos
        if not now.all():
            self.pending = (pos[~now], accel[~now], gyro[~now])
            pos, accel, gyro = pos[now], accel[now], gyro[now]
        t = self._interp(pos, a_pos, a_t, events=True)
        self._chunk_anchors = (a_pos, a_t)
        self.anchor = (last_pos, int(a_t[-1]))
        self._last_pair = (a_pos[-2], a_t[-2]) if len(a_pos) >= 2 else getattr(self, "_last_pair", None)
        if len(pos) == 0:
            return None
        return self._out(pos, t, accel, gyro)

    def _slope(self, p0, t0, p1, t1, event=True) -> float:
        """ns per sample between two anchors, or the nominal one across a clock jump."""
        s = (t1 - t0) / (p1 - p0)
        if abs(s / self.period_ns - 1.0) > CLOCK_JUMP:
            if event:
                self.st["clock_jumps"] += 1
                self.events.add("clock_jump", int(t1), int(p1) & 0xFFFFFFFF, file=str(self.path),
                                jump_s=((t1 - t0) - (p1 - p0) * self.period_ns) / 1e9,
                                note="the sector time stamps jump against the sample count (clock set while "
                                     "logging?): nominal rate used between them")
            return self.period_ns
        return s

    def _interp(self, pos, a_pos, a_t, events=False):
        if len(a_pos) == 1:
            return (a_t[0] + np.rint((pos - a_pos[0]) * self.period_ns)).astype(np.int64)
        slopes = self._slopes(a_pos, a_t, events)
        k = np.clip(np.searchsorted(a_pos, pos, side="right") - 1, 0, len(a_pos) - 2)
        before = pos < a_pos[0]
        sl = slopes[k]
        if before.any() and self.first_slope is not None:
            sl = np.where(before, self.first_slope, sl)
        # relative to the anchor (int64), the fraction in float64: exact to well under 1 ns
        return a_t[k] + np.rint((pos - a_pos[k]) * sl).astype(np.int64)

    def _slopes(self, a_pos, a_t, events):
        dp = np.diff(a_pos).astype(np.float64)
        dt = np.diff(a_t).astype(np.float64)
        s = dt / dp
        jump = np.abs(s / self.period_ns - 1.0) > CLOCK_JUMP
        for k in np.flatnonzero(jump):
            if events:
                self.st["clock_jumps"] += 1
                self.events.add("clock_jump", int(a_t[k + 1]), int(a_pos[k + 1]) & 0xFFFFFFFF, file=str(self.path),
                                jump_s=(dt[k] - dp[k] * self.period_ns) / 1e9,
                                note="the sector time stamps jump against the sample count (clock set while "
                                     "logging?): nominal rate used between them")
        return np.where(jump, self.period_ns, s)

    def _flush(self):
        if self.pending is None:
            return None
        pos, accel, gyro = self.pending
        self.pending = None
        if len(pos) == 0:
            return None
        if self.anchor is None:
            raise InputError(f"{self.path}: no sector with a usable time stamp; cannot time the samples")
        lp = getattr(self, "_last_pair", None)
        slope = self._slope(lp[0], lp[1], *self.anchor, event=False) if lp is not None else self.period_ns
        t = self.anchor[1] + np.rint((pos - self.anchor[0]) * slope).astype(np.int64)
        return self._out(pos, t, accel, gyro)

    def _out(self, pos, t, accel, gyro):
        if self.params.start_time_ns is not None:
            if self.t_first is None:
                self._shift = int(self.params.start_time_ns) - int(t[0])
            t = t + self._shift
        if self.t_first is None:
            self.t_first = int(t[0])
        self.t_last = int(t[-1])
        return pos, t, accel, gyro


def ingest(files, w, params, events, report, mount):
    from headmon.ingest.mount import apply as apply_mount
    path = Path(files[0])
    rd = _Reader(path, params, events, report)
    claims: dict[str, tuple] | None = None
    written = 0
    for pos, t, accel, gyro in rd.chunks():
        if claims is None:
            lay = rd.lay
            assert lay is not None, "a chunk of samples comes only after the first good sector set the layout"
            columns = {"accel": "accelerometer counts / 2^(8+n) g"}
            if lay.has_gyro:
                columns["gyro"] = "gyroscope counts x range / 32768"
            claims = si_claims(columns, lambda q: f"the sectors' {'accel scale' if q == 'accel' else 'gyro range'} "
                                                  f"bits are wrong: re-export from the device",
                               lambda axes: f"the device's gyroscope axis {axes} reads the other way")
            check = core.UnitCheck(str(path), claims, lay.rate_hz, params.trust_units, report.messages)
        check.feed(accel, gyro, np.full_like(accel, np.nan))
        a, g, m = apply_mount(mount, accel, gyro, np.full_like(accel, np.nan))
        w.write("/imu", "Imu", t, sample_index=(pos & 0xFFFFFFFF).astype(np.uint32), accel=a, gyro=g, mag=m)
        written += len(t)
    if claims is not None:
        check.finish()
    if rd.lay is None:
        raise InputError(f"{path}: no good data sector in {rd.n_sectors:,} sectors (every one failed its checksum "
                         f"or is not an 'AX' sector); nothing to read")
    hdr, lay, st = rd.hdr, rd.lay, rd.st
    report.samples = written
    ls = {"source_format": "cwa", "files": 1, "bytes_in": rd.size, **st, "samples_written": written,
          "first_problem": ({"file": str(path), "offset": rd.first_problem} if rd.first_problem is not None else None)}
    report.link_stats = ls
    gyro_range = None
    if lay.has_gyro:
        gyro_range = lay.header_gyro_range or 2000.0
    device = {"device_id": f"{hdr['device_type']}-{hdr['device_id']}", "descriptor_source": "the .cwa header block",
              "device_type": hdr["device_type"], "axivity_device_id": hdr["device_id"],
              "session_id": hdr["session_id"], "hardware_type": hdr["hardware_type"],
              "firmware_revision": hdr["firmware_revision"], "sample_rate_hz": lay.rate_hz,
              "sample_rate_source": "the sectors' rate code (nominal; times follow the device clock)",
              "accel_range_g": hdr["accel_range_g"], "gyro_range_dps": gyro_range,
              "packing": "3x10-bit + exponent" if lay.packed else "16-bit", "samples_per_sector": lay.spb,
              "units": dict(SI_UNITS), "has_gyro": lay.has_gyro, "has_mag": False,
              "calibrated": "no: the device's nominal scale (counts / 2^(8+n) g; 8000/2^n dps full scale)",
              "start_time_ns": rd.t_first, "end_time_ns": rd.t_last,
              "start_time_source": ("--start-time (the device clock's times shifted to it)"
                                    if params.start_time_ns is not None else
                                    "the sectors' RTC time stamps (with their fractional seconds), as the "
                                    "configuring computer set the clock (usually local time; the file holds no "
                                    "zone, so the times are stored as if UTC)"),
              "not_kept": "light, temperature, battery (one value per sector)", "annotations": hdr["annotations"]}
    report.device = device
    if not lay.has_gyro:
        report.messages.append(f"{path}: an {hdr['device_type']} recording: accelerometer only (gyro columns NaN, "
                               f"has_gyro false); orientation from it has no gyroscope")
    if st["bad_sectors"] or st["truncated_bytes"]:
        report.messages.append(f"{path}: {st['bad_sectors']} bad sector(s) skipped ({st['checksum_errors']} checksum, "
                               f"{st['header_errors']} header, {st['sequence_errors']} sequence, "
                               f"{st['format_changes'] + st['bad_timestamps']} format/time), "
                               f"{st['truncated_bytes']} bytes of a cut last sector; the other {written:,} samples "
                               f"kept (first problem at byte {rd.first_problem}; --strict fails instead)")
    if params.start_time_ns is None:
        report.messages.append(f"{path}: times are the device clock's (set by the configuring computer, usually to "
                               f"local time; the file holds no time zone): stored as if UTC")


def summary(path: Path) -> dict:
    """Header, the first and last sectors' times and the sector count, without the samples."""
    path = Path(path)
    hdr = read_header(path)
    size = path.stat().st_size
    n = (size - HEADER_BYTES) // SECTOR
    out = {"path": str(path), "kind": "raw", "input_format": "cwa", "title": FORMAT.title,
           "device": f"{hdr['device_type']} {hdr['device_id']}", "session_id": hdr["session_id"],
           "bytes": size, "sectors": n, "rate_hz": hdr["sample_rate_hz"], "accel_range_g": hdr["accel_range_g"],
           "gyro_range_dps": hdr["gyro_range_dps"], "firmware_revision": hdr["firmware_revision"],
           "annotations": hdr["annotations"]}
    if n:
        with open(path, "rb") as f:
            first = np.frombuffer(f.read(HEADER_BYTES + SECTOR)[HEADER_BYTES:], SECTOR_DTYPE)
            f.seek(HEADER_BYTES + (n - 1) * SECTOR)
            last = np.frombuffer(f.read(SECTOR), SECTOR_DTYPE)
        both = np.concatenate([first, last])
        secs, ok = unpack_time_s(both["timestamp"])
        axes = int(first["num_axes_bps"][0])
        spb = 120 if axes == 0x30 else (480 // (2 * (axes >> 4)) if axes >> 4 else 0)
        out.update({"sensors": "gyro + accel" if axes >> 4 == 6 else "accel",
                    "packing": "3x10-bit + exponent" if axes & 0x0F == 0 else "16-bit",
                    "samples_about": n * spb,
                    "first_sector_time": str(np.datetime64(int(secs[0]), "s")) if ok[0] else None,
                    "last_sector_time": str(np.datetime64(int(secs[1]), "s")) if ok[1] else None,
                    "duration_s_about": float(secs[1] - secs[0]) if ok.all() else None,
                    "clock": "as the configuring computer set it (usually local time; no zone in the file)"})
    return out


FORMAT = InputFormat(
    name="cwa", title="Axivity AX3 / AX6 recording (.cwa)", sensors="accel; gyro (AX6)", suffixes=(".cwa",),
    detect=detect, prepare=prepare, ingest=ingest, summary=summary,
    options=("start_time_ns", "strict", "device_id", "mount", "trust_units"), priority=15)
