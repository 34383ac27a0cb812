"""The radio/UART packet codec (``schemas/device-protocol.md``, "Packets").

Frame (little-endian)::

    0   2  sync      0x55 0x0E  (the thesis's sync word, §4.3)
    2   1  length    payload length L, 0..240
    3   1  type      packet type / command (Listing 4.1 values for host commands)
    4   2  seq       u16 sequence number, per sender, wraps at 65536
    6   L  payload
    6+L 2  crc       CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over bytes 2..6+L

The decoder (:func:`decode_stream`) resynchronises on the sync word, skips and counts every
byte that is not part of a CRC-valid frame, and never invents data. Its accounting always
adds up: ``stats.bytes_in == stats.frame_bytes + stats.skipped_bytes``.
"""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from headmon.device import DESCRIPTOR_SIZE, DeviceDescriptor

SYNC = b"\x55\x0e"
HEADER_SIZE = 6
CRC_SIZE = 2
MAX_PAYLOAD = 240
SAMPLE_SIZE = 18  # nine int16 readings
MAX_SAMPLES_PER_PACKET = (MAX_PAYLOAD - 5) // SAMPLE_SIZE  # 13
PROTOCOL_VERSION = 1


class PacketType(IntEnum):
    # host -> device commands (values of the thesis's Listing 4.1, then ours)
    STOP_RECORD = 0x00
    START_RECORD = 0x01
    STOP_TRANSMIT = 0x02
    START_TRANSMIT = 0x03
    COMPUTE_ORIENTATION = 0x04  # payload u8: 1 = stream orientation, 0 = stream raw samples
    GET_INFO = 0x05
    TIME_SYNC = 0x06            # payload i64: host time, ns since the Unix epoch
    # device -> host
    ERROR = 0x0F                # payload u8 code, u8 offending type, u16 offending seq
    ACK = 0x10                  # payload u8 acknowledged type, u16 acknowledged seq
    DEVICE_INFO = 0x11          # payload descriptor (88) + u32 sample index + u8 state flags
    TIME_SYNC_REPLY = 0x12      # payload i64 host time echoed, u32 device sample index
    SAMPLES = 0x20              # payload u32 first sample index, u8 count, count x 18 bytes
    ORIENTATION = 0x21          # payload u32 first sample index, u8 count, count x 4 x i16 (Q14 w,x,y,z)
    STATUS = 0x22               # payload see STATUS_STRUCT


class ErrorCode(IntEnum):
    UNKNOWN_COMMAND = 1
    BAD_PAYLOAD = 2
    SD_FAILURE = 3
    BUSY = 4


STATE_RECORDING = 0x01
STATE_TRANSMITTING = 0x02
STATE_ORIENTATION_MODE = 0x04

STATUS_STRUCT = struct.Struct("<IBBHIIH")  # sample_index, state, reserved, battery_mv, dropped, sd_blocks, sd_errors
KNOWN_TYPES = {int(t) for t in PacketType}

# Expected payload lengths (None: variable, checked by the payload decoder).
PAYLOAD_LENGTHS = {
    PacketType.STOP_RECORD: 0, PacketType.START_RECORD: 0, PacketType.STOP_TRANSMIT: 0,
    PacketType.START_TRANSMIT: 0, PacketType.COMPUTE_ORIENTATION: 1, PacketType.GET_INFO: 0,
    PacketType.TIME_SYNC: 8, PacketType.ERROR: 4, PacketType.ACK: 3,
    PacketType.DEVICE_INFO: DESCRIPTOR_SIZE + 5, PacketType.TIME_SYNC_REPLY: 12,
    PacketType.SAMPLES: None, PacketType.ORIENTATION: None, PacketType.STATUS: STATUS_STRUCT.size,
}


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no xor-out.

    ``crc16(b"123456789") == 0x29B1``. binascii.crc_hqx is this CRC, in C.
    """
    return binascii.crc_hqx(data, 0xFFFF)


def encode_packet(ptype: int, payload: bytes = b"", seq: int = 0) -> bytes:
    """One framed packet."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds the maximum of {MAX_PAYLOAD}")
    body = struct.pack("<BBH", len(payload), int(ptype), seq & 0xFFFF) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


# --- payloads -------------------------------------------------------------------------

def samples_payload(first_index: int, raw) -> bytes:
    raw = np.asarray(raw, dtype="<i2").reshape(-1, 9)
    if not 1 <= len(raw) <= MAX_SAMPLES_PER_PACKET:
        raise ValueError(f"a SAMPLES packet holds 1..{MAX_SAMPLES_PER_PACKET} samples, not {len(raw)}")
    return struct.pack("<IB", first_index & 0xFFFFFFFF, len(raw)) + raw.tobytes()


def orientation_payload(first_index: int, quats) -> bytes:
    q = np.asarray(quats, dtype=float).reshape(-1, 4)
    qi = np.clip(np.rint(q * 16384), -32768, 32767).astype("<i2")
    return struct.pack("<IB", first_index & 0xFFFFFFFF, len(q)) + qi.tobytes()


def device_info_payload(desc: DeviceDescriptor, sample_index: int = 0, state: int = 0) -> bytes:
    return desc.pack() + struct.pack("<IB", sample_index, state)


def decode_payload(ptype: int, payload: bytes) -> dict:
    """Decoded fields of a payload; raises ValueError when its length is wrong for the type."""
    t = PacketType(ptype)
    want = PAYLOAD_LENGTHS[t]
    if want is not None and len(payload) != want:
        raise ValueError(f"{t.name} payload must be {want} bytes, got {len(payload)}")
    if t in (PacketType.SAMPLES, PacketType.ORIENTATION):
        if len(payload) < 5:
            raise ValueError(f"{t.name} payload must be at least 5 bytes, got {len(payload)}")
        first, count = struct.unpack_from("<IB", payload)
        size = SAMPLE_SIZE if t == PacketType.SAMPLES else 8
        if len(payload) != 5 + count * size or count == 0:
            raise ValueError(f"{t.name} payload of {len(payload)} bytes does not hold {count} records")
        arr = np.frombuffer(payload, dtype="<i2", offset=5)
        if t == PacketType.SAMPLES:
            return {"first_sample_index": first, "count": count, "samples": arr.reshape(count, 9).tolist()}
        return {"first_sample_index": first, "count": count,
                "quaternions": (arr.reshape(count, 4) / 16384.0).tolist()}
    if t == PacketType.COMPUTE_ORIENTATION:
        return {"enable": payload[0]}
    if t == PacketType.TIME_SYNC:
        return {"host_time_ns": struct.unpack("<q", payload)[0]}
    if t == PacketType.ERROR:
        code, bad_type, bad_seq = struct.unpack("<BBH", payload)
        return {"code": code, "offending_type": bad_type, "offending_seq": bad_seq}
    if t == PacketType.ACK:
        acked, aseq = struct.unpack("<BH", payload)
        return {"acked_type": acked, "acked_seq": aseq}
    if t == PacketType.DEVICE_INFO:
        d = DeviceDescriptor.unpack(payload[:DESCRIPTOR_SIZE]).to_dict()
        d.pop("units", None)
        # wire-level names and integers, as in the test vectors
        d["sample_rate_mhz"] = int(round(d.pop("sample_rate_hz") * 1000))
        d["mag_range_mgauss"] = int(round(d.pop("mag_range_gauss") * 1000))
        idx, state = struct.unpack_from("<IB", payload, DESCRIPTOR_SIZE)
        return {"descriptor": d, "sample_index": idx, "state": state}
    if t == PacketType.TIME_SYNC_REPLY:
        host, idx = struct.unpack("<qI", payload)
        return {"host_time_ns": host, "sample_index": idx}
    if t == PacketType.STATUS:
        v = STATUS_STRUCT.unpack(payload)
        return {"sample_index": v[0], "state": v[1], "battery_mv": v[3], "dropped_samples": v[4],
                "sd_blocks_written": v[5], "sd_errors": v[6]}
    return {}


# --- decoding a byte stream -----------------------------------------------------------

@dataclass
class Frame:
    offset: int      # byte offset of the sync word in the stream
    type: int
    seq: int
    payload: bytes

    @property
    def size(self) -> int:
        return HEADER_SIZE + len(self.payload) + CRC_SIZE

    @property
    def known(self) -> bool:
        return self.type in KNOWN_TYPES


@dataclass
class StreamStats:
    """Accounting of one decoded stream; ``bytes_in == frame_bytes + skipped_bytes``."""

    bytes_in: int = 0
    frames: int = 0                 # CRC-valid frames (known and unknown types)
    frame_bytes: int = 0
    skipped_bytes: int = 0          # bytes not in any CRC-valid frame (garbage, bad frames, tail)
    resyncs: int = 0                # runs of skipped bytes
    crc_errors: int = 0             # candidate frames whose CRC failed
    length_errors: int = 0          # candidate frames with length > 240
    unknown_type: int = 0           # CRC-valid frames of an unknown type (skipped whole)
    truncated_tail_bytes: int = 0   # an incomplete frame at the very end (included in skipped_bytes)
    first_problem_offset: int | None = None
    by_type: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @property
    def corrupt(self) -> bool:
        return self.skipped_bytes > 0 or self.unknown_type > 0


class StreamDecoder:
    """Incremental decoder: feed bytes as they arrive (a live port), get whole frames.

    Bytes of an incomplete frame at the end of a feed are kept for the next one; call
    :meth:`finish` at the end of the stream to count them as a truncated tail.
    """

    def __init__(self):
        self.buf = bytearray()
        self.base = 0          # stream offset of buf[0]
        self.stats = StreamStats()
        self._in_skip = False

    def _skip(self, n: int):
        if n <= 0:
            return
        if self.stats.first_problem_offset is None:
            self.stats.first_problem_offset = self.base
        if not self._in_skip:
            self.stats.resyncs += 1
            self._in_skip = True
        self.stats.skipped_bytes += n
        del self.buf[:n]
        self.base += n

    def feed(self, data: bytes) -> list[Frame]:
        self.stats.bytes_in += len(data)
        self.buf += data
        out: list[Frame] = []
        buf = self.buf
        while True:
            i = buf.find(SYNC)
            if i < 0:
                # keep a trailing 0x55 that may start a sync word in the next feed
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self._skip(len(buf) - keep)
                return out
            if i:
                self._skip(i)
            if len(buf) < HEADER_SIZE:
                return out
            length = buf[2]
            if length > MAX_PAYLOAD:
                self.stats.length_errors += 1
                self._skip(1)
                continue
            end = HEADER_SIZE + length + CRC_SIZE
            if len(buf) < end:
                return out
            body = bytes(buf[2:HEADER_SIZE + length])
            (crc,) = struct.unpack_from("<H", buf, HEADER_SIZE + length)
            if crc16(body) != crc:
                self.stats.crc_errors += 1
                self._skip(1)
                continue
            ptype = buf[3]
            seq = buf[4] | (buf[5] << 8)
            frame = Frame(self.base, ptype, seq, body[4:])
            self.stats.frames += 1
            self.stats.frame_bytes += end
            self.stats.by_type[ptype] = self.stats.by_type.get(ptype, 0) + 1
            self._in_skip = False
            del buf[:end]
            self.base += end
            if ptype not in KNOWN_TYPES:
                self.stats.unknown_type += 1
                if self.stats.first_problem_offset is None:
                    self.stats.first_problem_offset = frame.offset
            out.append(frame)

    def finish_frames(self) -> list[Frame]:
        """End of stream (spec rule 3): give up an incomplete candidate one byte at a time.

        As after a CRC failure, so that a complete frame hidden inside it (a false sync word
        with a large length byte near the end) is still recovered; returns such frames. The
        bytes skipped here are the truncated tail.
        """
        frames = []
        before = self.stats.skipped_bytes
        while self.buf:
            self._skip(1)
            frames += self.feed(b"")
        self.stats.truncated_tail_bytes += self.stats.skipped_bytes - before
        return frames

    def finish(self) -> StreamStats:
        """End of stream; frames recovered from the tail are kept in ``tail_frames``."""
        self.tail_frames = self.finish_frames()
        return self.stats


def decode_stream(data: bytes) -> tuple[list[Frame], StreamStats]:
    """All frames in a complete byte stream, and its accounting."""
    dec = StreamDecoder()
    frames = dec.feed(data)
    frames += dec.finish_frames()
    return frames, dec.stats


def samples_from_frames(frames) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices (N,) uint32 and raw counts (N, 9) int16 from the SAMPLES frames.

    Frames whose payload is malformed are not used; count them with :func:`decode_stream`'s
    caller. Order is the order in the stream.
    """
    idx_parts, raw_parts = [], []
    for f in frames:
        if f.type != PacketType.SAMPLES:
            continue
        p = f.payload
        if len(p) < 5:
            continue
        first, count = struct.unpack_from("<IB", p)
        if count == 0 or len(p) != 5 + count * SAMPLE_SIZE:
            continue
        idx_parts.append((first + np.arange(count, dtype=np.int64)) & 0xFFFFFFFF)
        raw_parts.append(np.frombuffer(p, dtype="<i2", offset=5).reshape(count, 9))
    if not idx_parts:
        return np.zeros(0, np.uint32), np.zeros((0, 9), np.int16)
    return np.concatenate(idx_parts).astype(np.uint32), np.concatenate(raw_parts).astype(np.int16)


def encode_sample_stream(raw, first_sample_index: int = 0, seq_start: int = 0,
                         samples_per_packet: int = 10) -> bytes:
    """Bytes of consecutive SAMPLES packets for (N, 9) int16 counts (as the device streams).

    The thesis's transmit task runs at 10 Hz, so 10 samples of 100 Hz data per packet.
    Whole packets are built as one numpy structured array; only the CRCs loop (in C).
    """
    raw = np.ascontiguousarray(np.asarray(raw, dtype="<i2").reshape(-1, 9))
    n = len(raw)
    k = samples_per_packet
    if not 1 <= k <= MAX_SAMPLES_PER_PACKET:
        raise ValueError(f"samples_per_packet must be 1..{MAX_SAMPLES_PER_PACKET}")
    full, rest = divmod(n, k)
    size = HEADER_SIZE + 5 + k * SAMPLE_SIZE + CRC_SIZE
    dt = np.dtype([("sync", "u1", (2,)), ("length", "u1"), ("type", "u1"), ("seq", "<u2"), ("first", "<u4"),
                   ("count", "u1"), ("samples", "<i2", (k, 9)), ("crc", "<u2")])
    assert dt.itemsize == size
    pk = np.zeros(full, dt)
    pk["sync"] = np.frombuffer(SYNC, np.uint8)
    pk["length"] = 5 + k * SAMPLE_SIZE
    pk["type"] = int(PacketType.SAMPLES)
    pk["seq"] = (seq_start + np.arange(full, dtype=np.int64)) & 0xFFFF
    pk["first"] = (first_sample_index + k * np.arange(full, dtype=np.int64)) & 0xFFFFFFFF
    pk["count"] = k
    pk["samples"] = raw[: full * k].reshape(full, k, 9)
    body = pk.view(np.uint8).reshape(full, size)[:, 2:size - 2]
    pk["crc"] = [binascii.crc_hqx(row.tobytes(), 0xFFFF) for row in body]
    out = pk.tobytes()
    if rest:
        payload = samples_payload((first_sample_index + full * k) & 0xFFFFFFFF, raw[full * k:])
        out += encode_packet(PacketType.SAMPLES, payload, (seq_start + full) & 0xFFFF)
    return out
