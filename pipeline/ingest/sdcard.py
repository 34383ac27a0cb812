"""SD-card sources: log files, folders of logs, raw card images and block devices.

The format is ``schemas/device-protocol.md`` "SD-card log" (codec :mod:`headmon.device.sdlog`): a
512-byte header, then 512-byte blocks of 27 samples. Everything here reads in chunks of
``blocks_per_chunk`` blocks (default 65536 = 32 MiB, 1.77 M samples), so memory does not grow
with the recording's length.

- One session may span several files; they are ordered by the header's ``first_block_seq``
  (then ``file_index``), never by name, and must share a ``session_id``.
- A card image (``dd`` of the card) or a block device is scanned sector by sector (512-byte
  aligned) for the header magic; each header starts a log region that runs to the last block
  sector before the next header. Sectors after a region's last block belong to other files
  and are not counted as corruption.
"""
from __future__ import annotations

import dataclasses
import os
import stat
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headmon.device import sdlog
from headmon.device import DEFAULT_DESCRIPTOR
from headmon.errors import CorruptInput, InputError

BLOCK_HINT = "rerun without --strict to skip and count corrupt blocks"

SECTOR = 512
SCAN_CHUNK_SECTORS = 1 << 16  # 32 MiB per read while scanning an image
_MAGIC_U64 = np.frombuffer(sdlog.MAGIC, dtype="<u8")[0]
_BLOCK_MAGIC_U16 = np.frombuffer(sdlog.BLOCK_MAGIC, dtype="<u2")[0]


@dataclass
class LogPart:
    """One log file, or one log region of a card image."""

    path: Path
    header: sdlog.LogHeader
    offset: int = 0            # byte offset of the header in the file/device
    end: int | None = None     # byte offset where the region ends (None: end of file)
    size: int = 0              # bytes of the region (header included)
    in_image: bool = False
    stats: sdlog.LogStats = field(default_factory=sdlog.LogStats)
    header_damaged: bool = False   # header CRC mismatch: blocks read anyway, facts from elsewhere
    facts_from: str = "log header"  # where session id, descriptor and start time came from

    @property
    def where(self) -> str:
        return f"{self.path}" if not self.in_image else f"{self.path} (log at byte {self.offset})"

    def stats_dict(self) -> dict:
        d = self.stats.to_dict()
        d.update(path=str(self.path), offset=self.offset, session_id=self.header.session_id,
                 file_index=self.header.file_index, first_block_seq=self.header.first_block_seq,
                 header_damaged=self.header_damaged, header_facts_from=self.facts_from)
        return d


def is_block_device(path: Path) -> bool:
    try:
        return stat.S_ISBLK(os.stat(path).st_mode)
    except OSError:
        return False


def count_log_headers(path: Path, stop_at: int = 2) -> int:
    """How many 512-byte sectors of ``path`` start with the log header magic (counting stops
    at ``stop_at``): more than one means a card image or concatenated logs, not one log file.
    Reads the file once in large chunks; no per-sector Python work."""
    n = 0
    with open(path, "rb") as f:
        while n < stop_at:
            data = f.read(SCAN_CHUNK_SECTORS * SECTOR)
            k = len(data) // SECTOR
            if k == 0:
                break
            first8 = np.frombuffer(data, dtype=np.uint8, count=k * SECTOR).reshape(k, SECTOR)[:, :8]
            n += int(np.count_nonzero(first8.copy().view("<u8")[:, 0] == _MAGIC_U64))
    return min(n, stop_at)


def has_log_magic(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(8) == sdlog.MAGIC
    except OSError:
        return False


def _size(path: Path) -> int:
    if is_block_device(path):
        with open(path, "rb") as f:
            return f.seek(0, os.SEEK_END)
    return path.stat().st_size


def open_log_file(path: Path, strict: bool = False) -> LogPart:
    """Read and check the header of one log file (InputError: missing, short, version).

    A header whose CRC does not match does not lose the file: its blocks carry their own CRCs
    and sequence numbers, so the part is returned with ``header_damaged`` set, its
    ``first_block_seq`` taken from the first good block and the other facts unverified
    (:func:`adopt_damaged` replaces them with those of the session's other files). With
    ``strict`` a damaged header raises :class:`CorruptInput`.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not a log file")
    with open(path, "rb") as f:
        head = f.read(sdlog.HEADER_SIZE)
    size = _size(path)
    try:
        header = sdlog.LogHeader.unpack(head, str(path))
    except sdlog.HeaderCorrupt:
        if strict:
            raise CorruptInput(path, 508, "log header CRC mismatch (header corrupt)",
                               hint="rerun without --strict to read its blocks anyway: each block has its own "
                                    "CRC, and the session facts come from the other files") from None
        return _damaged_part(path, head, size)
    except InputError as e:
        if head[:8] != sdlog.MAGIC and len(head) == sdlog.HEADER_SIZE and size % SECTOR == 0:
            raise InputError(f"{e}; if this is a card image, pass --format image") from None
        raise
    return LogPart(path=path, header=header, size=size, stats=sdlog.LogStats(bytes_in=size))


def _plausible(desc) -> bool:
    vals = (*desc.accel_sens, *desc.gyro_sens, *desc.mag_sens)
    return 0 < desc.sample_rate_hz < 100_000 and all(np.isfinite(v) and v != 0 for v in vals)


def _damaged_part(path: Path, head: bytes, size: int) -> LogPart:
    try:
        header = sdlog.LogHeader.unpack(head, str(path), check_crc=False)
        facts = "damaged log header (CRC mismatch: values unverified)"
    except InputError:
        header = sdlog.LogHeader(descriptor=DEFAULT_DESCRIPTOR, flags=0)
        facts = "defaults (damaged log header unreadable)"
    if not _plausible(header.descriptor):
        header = dataclasses.replace(header, descriptor=DEFAULT_DESCRIPTOR)
        facts += "; descriptor: the default (the damaged one is implausible)"
    good = first_good_block(path, sdlog.HEADER_SIZE, size)
    if good is not None:
        pos, seq = good
        header = dataclasses.replace(header, first_block_seq=(seq - pos) & 0xFFFFFFFF)
    return LogPart(path=path, header=header, size=size, stats=sdlog.LogStats(bytes_in=size),
                   header_damaged=True, facts_from=facts)


def first_good_block(path: Path, start: int, end: int, max_blocks: int = 1 << 16):
    """(position from ``start`` in blocks, block_seq) of the first CRC-valid block, or None."""
    with open(path, "rb") as f:
        f.seek(start)
        pos = 0
        while start + pos * sdlog.BLOCK_SIZE < end and pos < max_blocks:
            data = f.read(min(4096, max_blocks - pos) * sdlog.BLOCK_SIZE)
            n = len(data) // sdlog.BLOCK_SIZE
            if n == 0:
                return None
            for i in range(n):
                b = data[i * sdlog.BLOCK_SIZE:(i + 1) * sdlog.BLOCK_SIZE]
                if b[:2] == sdlog.BLOCK_MAGIC and 1 <= b[2] <= sdlog.SAMPLES_PER_BLOCK and b[3] == sdlog.KIND_RAW \
                        and zlib.crc32(b[:508]) == int.from_bytes(b[508:], "little"):
                    return pos + i, int.from_bytes(b[4:8], "little")
            pos += n
    return None


def adopt_damaged(parts: list[LogPart]) -> None:
    """Give parts with a damaged header the facts of their session's intact files.

    A damaged part joins the session its (unverified) session id names if an intact file
    has it, else the only session of the intact files; it then takes that session's
    descriptor, start time and flags. With no intact file to go by it keeps its own values.
    """
    good: dict[int, LogPart] = {}
    for p in parts:
        if not p.header_damaged:
            good.setdefault(p.header.session_id, p)
    for p in parts:
        if not p.header_damaged or not good:
            continue
        ref = good.get(p.header.session_id)
        if ref is None and len(good) == 1:
            ref = next(iter(good.values()))
        if ref is None:
            continue
        h = ref.header
        p.header = dataclasses.replace(p.header, session_id=h.session_id, descriptor=h.descriptor,
                                       start_time_ns=h.start_time_ns, flags=h.flags)
        p.facts_from = f"the header of {ref.where} (same session)"


def find_logs_in_dir(path: Path, strict: bool = False, skipped: list | None = None) -> list[LogPart]:
    """Every file below ``path`` that starts with the log magic (any name or extension).

    Files that are not logs (no HMLOG header, empty, too short, unsupported) are skipped
    and appended to ``skipped`` as ``(path, reason)``; one of them never aborts the folder.
    """
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file())
    parts = []
    for p in files:
        if not has_log_magic(p):
            if skipped is not None:
                size = p.stat().st_size
                skipped.append((p, "empty" if size == 0 else "no HMLOG header"))
            continue
        try:
            parts.append(open_log_file(p, strict=strict))
        except CorruptInput:
            raise
        except InputError as e:
            if strict:
                raise
            if skipped is not None:
                skipped.append((p, str(e).removeprefix(f"{p}: ")))
    if not parts:
        raise InputError(f"{path}: no headmon SD logs in this directory ({len(files)} files looked at, "
                         f"none starts with a readable HMLOG header); pass the log files or the card image itself")
    return parts


def scan_image(path: Path, max_bytes: int | None = None) -> list[LogPart]:
    """Log regions of a raw card image or block device (headers at 512-byte aligned sectors).

    ``max_bytes`` stops the scan early (format detection only looks at the start).
    """
    path = Path(path)
    total = _size(path)
    if max_bytes is not None:
        total = min(total, max_bytes)
    headers: list[tuple[int, int | None]] = []   # (byte offset of header, byte offset of last HB sector end)
    last_hb_end: int | None = None
    with open(path, "rb") as f:
        pos = 0
        while pos + SECTOR <= total:
            want = min(SCAN_CHUNK_SECTORS * SECTOR, (total - pos) // SECTOR * SECTOR)
            data = f.read(want)
            n = len(data) // SECTOR
            if n == 0:
                break
            sec = np.frombuffer(data, dtype=np.uint8, count=n * SECTOR).reshape(n, SECTOR)
            first8 = sec[:, :8].copy().view("<u8")[:, 0]
            first2 = sec[:, :2].copy().view("<u2")[:, 0]
            hdr = np.flatnonzero(first8 == _MAGIC_U64)
            hb = np.flatnonzero(first2 == _BLOCK_MAGIC_U16)
            # close regions in order: each header's region ends at the last HB sector before the next header
            events = sorted([(int(i), 0) for i in hdr] + [(int(i), 1) for i in hb])
            for i, kind in events:
                off = pos + i * SECTOR
                if kind == 0:
                    if headers:
                        headers[-1] = (headers[-1][0], last_hb_end)
                    headers.append((off, None))
                    last_hb_end = off + SECTOR
                else:
                    last_hb_end = off + SECTOR
            pos += n * SECTOR
    if headers:
        headers[-1] = (headers[-1][0], last_hb_end)
    parts = []
    with open(path, "rb") as f:
        for off, end in headers:
            f.seek(off)
            head = f.read(sdlog.HEADER_SIZE)
            try:
                header = sdlog.LogHeader.unpack(head, f"{path} (byte {off})")
            except InputError:
                # a sector that merely starts with the magic (e.g. a copy inside another file)
                continue
            end = end if end is not None and end > off else off + SECTOR
            parts.append(LogPart(path=path, header=header, offset=off, end=end, size=end - off, in_image=True,
                                 stats=sdlog.LogStats(bytes_in=end - off)))
    return parts


def image_has_logs(path: Path, max_bytes: int = 64 << 20) -> bool:
    try:
        return bool(scan_image(path, max_bytes=max_bytes))
    except (OSError, InputError):
        return False


def select_session(parts: list[LogPart], session_id: int | None, where: str) -> list[LogPart]:
    """The parts of one session, ordered by block sequence (never by name)."""
    sessions: dict[int, list[LogPart]] = {}
    for p in parts:
        sessions.setdefault(p.header.session_id, []).append(p)
    if session_id is not None:
        if session_id not in sessions:
            raise InputError(f"{where}: no log of session {session_id} (found sessions "
                             f"{', '.join(str(s) for s in sorted(sessions))})")
        chosen = sessions[session_id]
    elif len(sessions) > 1:
        desc = "; ".join(f"{s} ({len(v)} file(s), first {v[0].where})" for s, v in sorted(sessions.items()))
        raise InputError(f"{where}: logs of {len(sessions)} sessions were given: {desc}; "
                         f"pass --session ID to pick one")
    else:
        chosen = next(iter(sessions.values()))
    chosen = sorted(chosen, key=lambda p: (p.header.first_block_seq, p.header.file_index, p.offset))
    # two copies of the same file (same first block) would duplicate every sample: keep one
    seen, out = set(), []
    for p in chosen:
        key = (p.header.first_block_seq, p.header.file_index)
        if key in seen:
            continue
        seen.add(key)
        out.append(p)
    return out


def iter_part_chunks(part: LogPart, blocks_per_chunk: int = 1 << 16, strict: bool = False):
    """Decode one part chunk by chunk.

    Yields ``(sample_index u32 (N,), raw (N, 9) int16, block_seq (B,), first_sample_index (B,))``.

    Updates ``part.stats``; in strict mode raises :class:`CorruptInput` at the first bad
    block or truncated tail.
    """
    start = part.offset + sdlog.HEADER_SIZE
    end = part.end if part.end is not None else part.offset + part.size
    st = part.stats
    step = blocks_per_chunk * sdlog.BLOCK_SIZE
    from headmon.ingest.hashing import open_input
    with open_input(part.path) as f:   # hashed as it is read (ingest's source metadata)
        f.seek(start)
        pos = start
        n_offs = len(st.bad_block_offsets)
        while pos < end:
            data = f.read(min(step, end - pos))
            if not data:
                break
            seq, first, counts, samples, _ = sdlog.decode_blocks(data, base_offset=pos, stats=st)
            if not part.in_image and len(st.bad_block_offsets) > n_offs:
                _refuse_embedded_header(part, data, pos, st.bad_block_offsets[n_offs:])
            n_offs = len(st.bad_block_offsets)
            if strict and st.first_problem_offset is not None:
                off = st.first_problem_offset
                if st.truncated_bytes and off == end - st.truncated_bytes:
                    what = (f"truncated block: {st.truncated_bytes} bytes after the last whole block "
                            f"(power cut mid-write?)")
                else:
                    what = "bad block (CRC, magic, kind or count wrong)"
                raise CorruptInput(part.path, off, what, hint=BLOCK_HINT)
            pos += len(data)
            if len(counts) and np.all(counts == sdlog.SAMPLES_PER_BLOCK):   # full blocks: no masking needed
                idx = ((first.astype(np.int64)[:, None] + np.arange(sdlog.SAMPLES_PER_BLOCK)) & 0xFFFFFFFF)
                idx, raw = idx.reshape(-1).astype(np.uint32), samples.reshape(-1, 9)
            else:
                idx, raw = sdlog.expand_blocks(first, counts, samples)
            yield idx, raw, seq, first


def _refuse_embedded_header(part: LogPart, data: bytes, pos: int, bad_offsets) -> None:
    """A bad "block" that is a valid log header: the file holds several logs (never mix them)."""
    for off in bad_offsets:
        b = data[off - pos: off - pos + sdlog.HEADER_SIZE]
        if b[:8] != sdlog.MAGIC:
            continue
        try:
            h = sdlog.LogHeader.unpack(b)
        except InputError:
            continue
        raise InputError(f"{part.path}: byte {off}: a second SD log header (session {h.session_id}, file "
                         f"{h.file_index}) inside this log: the file holds several logs (a card image or "
                         f"concatenated log files); ingest it with --format image (and --session ID if it "
                         f"holds several sessions)")
