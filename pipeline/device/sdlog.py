"""The SD-card log file codec (``schemas/device-protocol.md``, "SD-card log").

A log file is one 512-byte header followed by 512-byte blocks (one card sector each), so a
power cut or a bad sector costs at most one block (0.27 s of data at 100 Hz)::

    header (512 bytes)                       block (512 bytes)
    0   8  magic b"HMLOG\\r\\n\\x1a"          0   2  magic b"HB"
    8   2  format_version (1)                2   1  count of samples (1..27)
    10  2  header_size (512)                 3   1  kind (1 = raw samples)
    12  2  block_size (512)                  4   4  block_seq, u32, from 0 per session
    14  2  flags (bit 0: start_time synced)   8   4  first_sample_index, u32
    16  4  session_id                        12  486 27 x 18-byte samples (unused: zero)
    20  2  file_index                        498 10  reserved, zero
    22  2  reserved                          508 4  CRC-32 (zlib) of bytes 0..508
    24  8  start_time_ns, i64: time of sample index 0
    32  4  first_block_seq of this file
    36  4  reserved
    40  88 device descriptor (headmon.device)
    128 380 reserved, zero
    508 4  CRC-32 (zlib) of bytes 0..508

A block that is all 0x00 or all 0xFF is unwritten space (a pre-allocated file): the end of
the data, not corruption.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from headmon.device import DESCRIPTOR_SIZE, DeviceDescriptor
from headmon.errors import InputError

MAGIC = b"HMLOG\r\n\x1a"
FORMAT_VERSION = 1
HEADER_SIZE = 512
BLOCK_SIZE = 512
BLOCK_MAGIC = b"HB"
SAMPLES_PER_BLOCK = 27
SAMPLE_SIZE = 18
KIND_RAW = 1
FLAG_TIME_SYNCED = 0x0001

HEADER_STRUCT = struct.Struct("<8sHHHHIHHqII")  # 40 bytes, then the descriptor at 40
BLOCK_HEAD = struct.Struct("<2sBBII")             # 12 bytes

BLOCK_DTYPE = np.dtype([
    ("magic", "S2"), ("count", "u1"), ("kind", "u1"), ("seq", "<u4"), ("first", "<u4"),
    ("samples", "<i2", (SAMPLES_PER_BLOCK, 9)), ("reserved", "u1", (10,)), ("crc", "<u4"),
])
assert BLOCK_DTYPE.itemsize == BLOCK_SIZE


@dataclass
class LogHeader:
    descriptor: DeviceDescriptor
    session_id: int = 0
    file_index: int = 0
    start_time_ns: int = 0
    first_block_seq: int = 0
    flags: int = 0
    format_version: int = FORMAT_VERSION

    def pack(self) -> bytes:
        head = HEADER_STRUCT.pack(MAGIC, self.format_version, HEADER_SIZE, BLOCK_SIZE, self.flags,
                                  self.session_id & 0xFFFFFFFF, self.file_index, 0, self.start_time_ns,
                                  self.first_block_seq, 0)
        body = head + self.descriptor.pack()
        body = body + bytes(508 - len(body))
        return body + struct.pack("<I", zlib.crc32(body))

    @classmethod
    def unpack(cls, data: bytes, where: str = "header", check_crc: bool = True) -> "LogHeader":
        """Parse and check a header; raises InputError saying what is wrong.

        The CRC is checked before any field is interpreted (a flipped version byte is
        corruption, :class:`HeaderCorrupt`, not a newer format). ``check_crc=False`` parses the
        fields of a header known to be corrupt (their values are unverified).
        """
        if len(data) < HEADER_SIZE:
            raise InputError(f"{where}: file too short for a log header ({len(data)} of {HEADER_SIZE} bytes)")
        if data[:8] != MAGIC:
            raise InputError(f"{where}: byte 0: not a headmon SD log (magic {data[:8]!r})")
        if check_crc:
            (crc,) = struct.unpack_from("<I", data, 508)
            if zlib.crc32(data[:508]) != crc:
                raise HeaderCorrupt(f"{where}: byte 508: log header CRC mismatch (header corrupt)")
        v = HEADER_STRUCT.unpack_from(data)
        if not check_crc:     # a corrupt header: take what its fields say, unverified
            pass
        elif v[1] != FORMAT_VERSION:
            raise InputError(f"{where}: byte 8: SD log format version {v[1]} is not supported "
                             f"(this headmon reads version {FORMAT_VERSION}); upgrade headmon")
        elif v[2] != HEADER_SIZE or v[3] != BLOCK_SIZE:
            raise InputError(f"{where}: byte 10: unsupported header/block size {v[2]}/{v[3]}")
        desc = DeviceDescriptor.unpack(data[40:40 + DESCRIPTOR_SIZE])
        return cls(descriptor=desc, flags=v[4], session_id=v[5], file_index=v[6], start_time_ns=v[8],
                   first_block_seq=v[9], format_version=v[1])


class HeaderCorrupt(InputError):
    "A log header whose CRC does not match (its blocks may still be intact: each has its own CRC)"


def encode_block(seq: int, first_sample_index: int, raw) -> bytes:
    raw = np.asarray(raw, dtype="<i2").reshape(-1, 9)
    if not 1 <= len(raw) <= SAMPLES_PER_BLOCK:
        raise ValueError(f"a block holds 1..{SAMPLES_PER_BLOCK} samples, not {len(raw)}")
    samples = np.zeros((SAMPLES_PER_BLOCK, 9), "<i2")
    samples[: len(raw)] = raw
    body = BLOCK_HEAD.pack(BLOCK_MAGIC, len(raw), KIND_RAW, seq & 0xFFFFFFFF,
                           first_sample_index & 0xFFFFFFFF) + samples.tobytes() + bytes(10)
    return body + struct.pack("<I", zlib.crc32(body))


def encode_blocks(raw, first_sample_index: int = 0, first_seq: int = 0) -> bytes:
    """Blocks for (N, 9) counts, vectorised (a day of samples in about a second)."""
    raw = np.asarray(raw, dtype="<i2").reshape(-1, 9)
    n = len(raw)
    nb = -(-n // SAMPLES_PER_BLOCK)
    blocks = np.zeros(nb, BLOCK_DTYPE)
    blocks["magic"] = BLOCK_MAGIC
    counts = np.full(nb, SAMPLES_PER_BLOCK)
    if nb:
        counts[-1] = n - (nb - 1) * SAMPLES_PER_BLOCK
    blocks["count"] = counts
    blocks["kind"] = KIND_RAW
    blocks["seq"] = (first_seq + np.arange(nb, dtype=np.int64)) & 0xFFFFFFFF
    blocks["first"] = (first_sample_index + SAMPLES_PER_BLOCK * np.arange(nb, dtype=np.int64)) & 0xFFFFFFFF
    padded = np.zeros((nb * SAMPLES_PER_BLOCK, 9), "<i2")
    padded[:n] = raw
    blocks["samples"] = padded.reshape(nb, SAMPLES_PER_BLOCK, 9)
    view = blocks.view(np.uint8).reshape(nb, BLOCK_SIZE)
    blocks["crc"] = [zlib.crc32(view[i, :508]) for i in range(nb)]  # type: ignore[arg-type]  # numpy's stubs lack ndarray's buffer protocol
    return blocks.tobytes()


def encode_log(raw, desc: DeviceDescriptor, start_time_ns: int = 0, session_id: int = 0,
               first_sample_index: int = 0, samples_per_file: int | None = None,
               flags: int = FLAG_TIME_SYNCED) -> list[bytes]:
    """Contents of the log file(s) of one session, as the device writes them.

    ``samples_per_file`` splits the session into several files (rounded up to whole blocks);
    block sequence numbers continue across files so a reader orders them without names.
    """
    raw = np.asarray(raw, dtype="<i2").reshape(-1, 9)
    n = len(raw)
    per = n if not samples_per_file else max(SAMPLES_PER_BLOCK, -(-samples_per_file // SAMPLES_PER_BLOCK) * SAMPLES_PER_BLOCK)
    files = []
    seq = 0
    for i, start in enumerate(range(0, max(n, 1), max(per, 1))):
        part = raw[start:start + per]
        hdr = LogHeader(descriptor=desc, session_id=session_id, file_index=i, start_time_ns=start_time_ns,
                        first_block_seq=seq, flags=flags)
        files.append(hdr.pack() + encode_blocks(part, first_sample_index + start, seq))
        seq += -(-len(part) // SAMPLES_PER_BLOCK)
    return files


@dataclass
class LogStats:
    """Accounting of one log file: ``bytes_in == header + good + bad + empty + truncated``."""

    bytes_in: int = 0
    blocks: int = 0             # CRC-valid blocks decoded
    bad_blocks: int = 0         # CRC or magic failures (skipped and counted)
    empty_blocks: int = 0       # unwritten space (all 0x00 / 0xFF)
    truncated_bytes: int = 0    # an incomplete last block (power cut mid-write)
    samples: int = 0
    first_problem_offset: int | None = None
    bad_block_offsets: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["bad_block_offsets"] = list(d["bad_block_offsets"])[:100]
        return d


def decode_blocks(data, base_offset: int = HEADER_SIZE, stats: LogStats | None = None):
    """Decode the block area of a log (bytes after the header).

    Returns ``(block_seq, first_index, counts, samples)`` for the good blocks: arrays of
    shape (B,), (B,), (B,) and (B, 27, 9) int16, in file order, plus the stats. Bad blocks
    are skipped and counted; nothing is repaired or invented.
    """
    stats = stats or LogStats()
    buf = memoryview(data)
    nfull = len(buf) // BLOCK_SIZE
    tail = len(buf) - nfull * BLOCK_SIZE
    arr = np.frombuffer(buf[: nfull * BLOCK_SIZE], dtype=BLOCK_DTYPE)
    raw8 = np.frombuffer(buf[: nfull * BLOCK_SIZE], dtype=np.uint8).reshape(nfull, BLOCK_SIZE)
    crc_ok = np.fromiter((zlib.crc32(raw8[i, :508]) for i in range(nfull)),  # type: ignore[arg-type]  # numpy's stubs lack ndarray's buffer protocol
                         dtype=np.uint32, count=nfull) == arr["crc"]
    magic_ok = arr["magic"] == BLOCK_MAGIC
    count_ok = (arr["count"] >= 1) & (arr["count"] <= SAMPLES_PER_BLOCK) & (arr["kind"] == KIND_RAW)
    good = crc_ok & magic_ok & count_ok
    empty = ~good & (np.all(raw8 == 0, axis=1) | np.all(raw8 == 0xFF, axis=1))
    bad = ~good & ~empty
    stats.blocks += int(good.sum())
    stats.empty_blocks += int(empty.sum())
    stats.bad_blocks += int(bad.sum())
    bad_idx = np.flatnonzero(bad)
    if len(bad_idx):
        offs = (base_offset + bad_idx * BLOCK_SIZE).tolist()
        stats.bad_block_offsets.extend(offs[:100])
        if stats.first_problem_offset is None:
            stats.first_problem_offset = offs[0]
    if tail:
        stats.truncated_bytes += tail
        if stats.first_problem_offset is None:
            stats.first_problem_offset = base_offset + nfull * BLOCK_SIZE
    g = arr[good]
    stats.samples += int(g["count"].astype(np.int64).sum())
    return g["seq"].copy(), g["first"].copy(), g["count"].copy(), g["samples"].copy(), stats


def decode_log(data: bytes, where: str = "log"):
    """Header and samples of one whole log file in memory.

    Returns ``(header, sample_index (N,) uint32, raw (N, 9) int16, block_seq (B,), stats)``.
    """
    header = LogHeader.unpack(data, where)
    stats = LogStats(bytes_in=len(data))
    seq, first, counts, samples, stats = decode_blocks(memoryview(data)[HEADER_SIZE:], HEADER_SIZE, stats)
    idx, raw = expand_blocks(first, counts, samples)
    return header, idx, raw, seq, stats


def expand_blocks(first, counts, samples):
    """Flatten good blocks to per-sample arrays (sample index, raw counts)."""
    if len(counts) == 0:
        return np.zeros(0, np.uint32), np.zeros((0, 9), np.int16)
    mask = np.arange(SAMPLES_PER_BLOCK)[None, :] < counts[:, None]
    idx = (first.astype(np.int64)[:, None] + np.arange(SAMPLES_PER_BLOCK)[None, :]) & 0xFFFFFFFF
    return idx[mask].astype(np.uint32), samples[mask].astype(np.int16)
