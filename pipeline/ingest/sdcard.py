"""SD-card sources: log files, folders of logs, raw card images and block devices.

The format is ``schemas/device-protocol.md`` "SD-card log" (codec :mod:`headmon.sdlog`): a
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

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headmon import sdlog
from headmon.errors import CorruptInput, InputError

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

    @property
    def where(self) -> str:
        return f"{self.path}" if not self.in_image else f"{self.path} (log at byte {self.offset})"

    def stats_dict(self) -> dict:
        d = self.stats.to_dict()
        d.update(path=str(self.path), offset=self.offset, session_id=self.header.session_id,
                 file_index=self.header.file_index, first_block_seq=self.header.first_block_seq)
        return d


def is_block_device(path: Path) -> bool:
    try:
        return stat.S_ISBLK(os.stat(path).st_mode)
    except OSError:
        return False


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


def open_log_file(path: Path) -> LogPart:
    """Read and check the header of one log file (InputError: missing, short, version, CRC)."""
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
    except InputError as e:
        if head[:8] != sdlog.MAGIC and len(head) == sdlog.HEADER_SIZE and size % SECTOR == 0:
            raise InputError(f"{e}; if this is a card image, pass --format image") from None
        raise
    return LogPart(path=path, header=header, size=size, stats=sdlog.LogStats(bytes_in=size))


def find_logs_in_dir(path: Path) -> list[LogPart]:
    """Every file below ``path`` that starts with the log magic (any name or extension)."""
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file())
    parts = [open_log_file(p) for p in files if has_log_magic(p)]
    if not parts:
        raise InputError(f"{path}: no headmon SD logs in this directory ({len(files)} files looked at, "
                         f"none starts with the HMLOG header); pass the log files or the card image itself")
    return parts


def scan_image(path: Path, max_bytes: int | None = None) -> list[LogPart]:
    """Log regions of a raw card image or block device (headers at 512-byte aligned sectors).

    ``max_bytes`` stops the scan early (format detection only looks at the start).
    """
    path = Path(path)
    total = _size(path)
    if max_bytes is not None:
        total = min(total, max_bytes)
    headers: list[tuple[int, int]] = []   # (byte offset of header, byte offset of last HB sector end)
    last_hb_end = None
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
    with open(part.path, "rb") as f:
        f.seek(start)
        pos = start
        while pos < end:
            data = f.read(min(step, end - pos))
            if not data:
                break
            seq, first, counts, samples, _ = sdlog.decode_blocks(data, base_offset=pos, stats=st)
            if strict and st.first_problem_offset is not None:
                off = st.first_problem_offset
                if st.truncated_bytes and off == end - st.truncated_bytes:
                    what = (f"truncated block: {st.truncated_bytes} bytes after the last whole block "
                            f"(power cut mid-write?)")
                else:
                    what = "bad block (CRC, magic, kind or count wrong)"
                raise CorruptInput(part.path, off, what)
            pos += len(data)
            if len(counts) and np.all(counts == sdlog.SAMPLES_PER_BLOCK):   # full blocks: no masking needed
                idx = ((first.astype(np.int64)[:, None] + np.arange(sdlog.SAMPLES_PER_BLOCK)) & 0xFFFFFFFF)
                idx, raw = idx.reshape(-1).astype(np.uint32), samples.reshape(-1, 9)
            else:
                idx, raw = sdlog.expand_blocks(first, counts, samples)
            yield idx, raw, seq, first
