"""Serial sources: capture files of the UART/radio link, and the frame handling a live port shares.

The bytes are ``schemas/device-protocol.md`` "Packets", decoded by
:class:`headmon.device.protocol.StreamDecoder` (resynchronising, every skipped byte counted). On top
of it :class:`LinkReader` keeps what ingest needs:

- SAMPLES payloads decoded in bulk (frames grouped by payload length, one numpy view each);
  a CRC-valid SAMPLES frame whose payload is malformed is counted (``bad_payload``) and not used;
- the device descriptor from DEVICE_INFO and the time anchor from TIME_SYNC_REPLY;
- lost packets from the frame sequence numbers (``lost_frames``: the device counts every
  packet it sends, so a jump in ``seq`` is a packet the link lost);
- events at byte offsets: each run of skipped bytes (``resync``: where, how many bytes),
  each CRC failure and length error (``crc_error``, ``length_error``), unknown packet types,
  device ERROR and STATUS packets.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from headmon.device import protocol
from headmon.device import DeviceDescriptor
from headmon.errors import CorruptInput
from headmon.device.protocol import PacketType, StreamDecoder

READ_CHUNK = 1 << 21  # 2 MiB per read of a capture file (about 11 000 samples)


class _EventDecoder(StreamDecoder):
    """StreamDecoder that also reports the byte offset of each CRC / length error.

    It only observes: ``_skip`` is called by the base class right after it counts an error,
    so a change of the counters since the last call names the cause. The accounting is the
    base class's, unchanged.
    """

    def __init__(self, on_error):
        super().__init__()
        self._on_error = on_error
        self._seen_crc = 0
        self._seen_len = 0

    def _skip(self, n):
        kind, at = None, self.base
        if n > 0:
            if self.stats.crc_errors != self._seen_crc:
                self._seen_crc = self.stats.crc_errors
                kind = "crc_error"
            elif self.stats.length_errors != self._seen_len:
                self._seen_len = self.stats.length_errors
                kind = "length_error"
        super()._skip(n)
        if kind:
            self._on_error(kind, at)

    def finish_frames(self):
        """End of stream, recovering frames that an incomplete candidate would hide.

        The base class's ``finish`` skips everything left; but a false sync word near the
        end (garbage ``55 0E`` and a large length byte) can make the leftover look like one
        long incomplete frame that has a complete good frame inside. Here the leftover is
        rescanned one byte on (as after a CRC failure), so that frame is still recovered.
        Bytes skipped here count as the truncated tail. Returns the frames found.
        """
        frames = []
        skipped = 0
        while self.buf:
            self._skip(1)
            skipped += 1
            before = self.stats.skipped_bytes
            frames += self.feed(b"")
            skipped += self.stats.skipped_bytes - before
        if skipped:
            self.stats.truncated_tail_bytes += skipped
        return frames


@dataclass
class LinkEvents:
    """Byte-offset events of one stream: (kind, byte_offset, detail)."""

    items: list = field(default_factory=list)
    unresolved: list = field(default_factory=list)

    def add(self, kind, offset, index=None, **detail):
        """An event at a byte offset; ``index`` is the sample index it is next to (found later if None)."""
        item = [kind, int(offset), detail, index]
        self.items.append(item)
        if index is None:
            self.unresolved.append(item)

    def resolve(self, offsets: np.ndarray, first_index: np.ndarray):
        """Give unresolved events the first sample index of the next SAMPLES frame after them."""
        if not self.unresolved or len(offsets) == 0:
            return
        rest = []
        for item in self.unresolved:
            k = int(np.searchsorted(offsets, item[1], side="right"))
            if k < len(offsets):
                item[3] = int(first_index[k])
            else:
                rest.append(item)
        self.unresolved = rest

    def take(self, final: bool = False):
        """Events ready to write: (kind, offset, detail, sample_index or None)."""
        if final:
            self.unresolved = []
            out, self.items = self.items, []
        else:
            pending = {id(x) for x in self.unresolved}
            out = [x for x in self.items if id(x) not in pending]
            self.items = [x for x in self.items if id(x) in pending]
        return [tuple(x) for x in out]


class LinkReader:
    """Decode a device's byte stream incrementally; ``feed(bytes)`` -> (sample_index u32, raw int16)."""

    def __init__(self, path: str | Path = "<stream>", strict: bool = False, base_offset: int = 0):
        self.path = path
        self.strict = strict
        self.events = LinkEvents()
        self.dec = _EventDecoder(self._on_error)
        self.dec.base = base_offset
        self._last_end = base_offset    # end offset of the last good frame
        self.descriptor: DeviceDescriptor | None = None
        self.device_info: dict | None = None
        self.time_sync: tuple[int, int] | None = None   # (host_time_ns, sample_index) of the reply
        self.last_status: dict | None = None
        self.bad_payload = 0
        self.lost_frames = 0
        self.seq_jumps = 0
        self.orientation_frames = 0
        self.orientation_samples = 0
        # ORIENTATION payloads decoded since the last take_orientation(): (first index, (n, 4) Q14)
        self._orientation: list[tuple[int, np.ndarray]] = []
        self.acks: list[tuple[int, int]] = []           # (acked type, acked seq)
        self.errors: list[dict] = []
        self._last_seq: int | None = None
        self._newest_first: int | None = None
        self.duplicate_frames = 0
        self.out_of_order_frames = 0
        self.samples = 0

    # -- decoder callbacks ------------------------------------------------------------
    def _on_error(self, kind, offset):
        self.events.add(kind, offset)
        self._problem(offset, "frame CRC mismatch" if kind == "crc_error"
                      else "length byte above 240 after a sync word")

    def _problem(self, offset, what):
        """In strict mode: fail at the first problem of the stream (the decoder's first_problem_offset)."""
        if not self.strict:
            return
        first = self.dec.stats.first_problem_offset
        if first is not None and first < offset:
            what = f"bytes that are not part of a valid frame (then {what} at byte {offset})"
            offset = first
        raise CorruptInput(self.path, offset, what)

    # -- feeding ----------------------------------------------------------------------
    def feed(self, data: bytes):
        frames = self.dec.feed(data)
        return self._handle(frames)

    def finish(self):
        """End of stream: returns the last samples; a trailing incomplete frame is counted
        (``truncated_tail_bytes``)."""
        tail = len(self.dec.buf)
        frames = self.dec.finish_frames()
        out = self._handle(frames) if frames else (np.zeros(0, np.uint32), np.zeros((0, 9), np.int16))
        end = self.dec.base
        if self._last_end < end:
            self.events.add("resync", self._last_end, skipped_bytes=end - self._last_end, truncated_tail=bool(tail))
            self._problem(self._last_end, f"truncated frame at the end of the stream ({end - self._last_end} bytes)"
                          if tail else f"{end - self._last_end} bytes that are not a valid frame")
        if self.dec.stats.corrupt:
            self._problem(self.dec.stats.first_problem_offset, "corrupt bytes")
        return out

    def _handle(self, frames):
        idx_parts, raw_parts = [], []
        by_len: dict[int, list[bytes]] = {}
        order_keys: dict[int, list[int]] = {}
        for k, f in enumerate(frames):
            if f.offset > self._last_end:
                self.events.add("resync", self._last_end, skipped_bytes=f.offset - self._last_end)
                self._problem(self._last_end, f"{f.offset - self._last_end} bytes that are not a valid frame")
            self._last_end = f.offset + f.size
            t = f.type
            if self._last_seq is not None and t >= 0x0F:
                step = (f.seq - self._last_seq) & 0xFFFF
                if step != 1:
                    self.seq_jumps += 1
                    if 1 < step < 0x8000:
                        self.lost_frames += step - 1
            if t >= 0x0F:
                self._last_seq = f.seq
            if t == PacketType.SAMPLES:
                n = len(f.payload)
                if n < 5 or (n - 5) % protocol.SAMPLE_SIZE or f.payload[4] != (n - 5) // protocol.SAMPLE_SIZE \
                        or f.payload[4] == 0:
                    self.bad_payload += 1
                    self.events.add("bad_payload", f.offset, type=int(t), payload_bytes=n)
                    self._problem(f.offset, f"SAMPLES payload of {n} bytes is malformed")
                    continue
                by_len.setdefault(n, []).append(f.payload)
                order_keys.setdefault(n, []).append(k)
            elif not f.known:
                self.events.add("unknown_type", f.offset, type=int(t), seq=int(f.seq))
                self._problem(f.offset, f"unknown packet type 0x{t:02X}")
            else:
                self._other(f)
        if not by_len:
            return np.zeros(0, np.uint32), np.zeros((0, 9), np.int16)
        offs = np.array([frames[k].offset for n in by_len for k in order_keys[n]], dtype=np.int64)
        firsts = np.array([struct.unpack_from("<I", p)[0] for n in by_len for p in by_len[n]], dtype=np.int64)
        o = np.argsort(offs)
        self.events.resolve(offs[o], firsts[o])
        self._frame_order(firsts[o].tolist(), offs[o].tolist())
        # bulk decode per payload length, then restore stream order
        keys = []
        for n, payloads in by_len.items():
            cnt = (n - 5) // protocol.SAMPLE_SIZE
            buf = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(len(payloads), n)
            first = buf[:, :4].copy().view("<u4")[:, 0].astype(np.int64)
            idx = (first[:, None] + np.arange(cnt)[None, :]) & 0xFFFFFFFF
            idx_parts.append(idx.reshape(-1))
            raw_parts.append(buf[:, 5:].copy().view("<i2").reshape(-1, 9))   # (frames * cnt, 9), in frame order
            keys.append(np.repeat(np.asarray(order_keys[n]), cnt))
        if len(idx_parts) == 1:
            idx, raw = idx_parts[0], raw_parts[0]
        else:
            key = np.concatenate(keys)
            o = np.argsort(key, kind="stable")
            idx, raw = np.concatenate(idx_parts)[o], np.concatenate(raw_parts)[o]
        self.samples += len(idx)
        return idx.astype(np.uint32), raw.astype(np.int16, copy=False)

    def _frame_order(self, firsts, offsets):
        """Count SAMPLES frames that repeat (same first index) or go back (below the newest)."""
        newest = self._newest_first
        for first, off in zip(firsts, offsets):
            if newest is not None:
                d = ((first - newest + (1 << 31)) & 0xFFFFFFFF) - (1 << 31)   # signed, wrap-aware
                if d == 0:
                    self.duplicate_frames += 1
                    continue
                if d < 0:
                    self.out_of_order_frames += 1
                    if d > -(1 << 20):
                        self.events.add("out_of_order_frame", off, index=first, behind_samples=-d)
                    continue
            newest = first
        self._newest_first = newest

    def _other(self, f):
        t = f.type
        try:
            fields = protocol.decode_payload(t, f.payload)
        except ValueError as e:
            self.bad_payload += 1
            self.events.add("bad_payload", f.offset, type=int(t), error=str(e))
            self._problem(f.offset, f"{PacketType(t).name} payload malformed: {e}")
            return
        if t == PacketType.DEVICE_INFO:
            self.descriptor = protocol_descriptor(f.payload)
            self.device_info = {"sample_index": fields["sample_index"], "state": fields["state"]}
            self.events.add("device_info", f.offset, sample_index=fields["sample_index"], state=fields["state"])
        elif t == PacketType.TIME_SYNC_REPLY:
            self.time_sync = (fields["host_time_ns"], fields["sample_index"])
            self.events.add("time_sync_reply", f.offset, **fields)
        elif t == PacketType.STATUS:
            self.last_status = fields
            self.events.add("status", f.offset, **fields)
        elif t == PacketType.ERROR:
            self.errors.append(fields)
            self.events.add("device_error", f.offset, **fields)
        elif t == PacketType.ACK:
            self.acks.append((fields["acked_type"], fields["acked_seq"]))
        elif t == PacketType.ORIENTATION:
            self.orientation_frames += 1
            q = np.frombuffer(f.payload, dtype="<i2", offset=5).reshape(-1, 4).astype(np.int16)
            self.orientation_samples += len(q)
            first = int(fields["first_sample_index"])
            self._orientation.append((first, q))
            # the events before it are next to its first sample, as with SAMPLES frames (in
            # orientation mode no SAMPLES come: they would otherwise wait for the end of the stream)
            self.events.resolve(np.array([f.offset]), np.array([first]))

    def take_orientation(self):
        """The ORIENTATION samples decoded since the last call, in stream order:
        (sample_index u32 (N,), Q14 w, x, y, z int16 (N, 4))."""
        parts, self._orientation = self._orientation, []
        if not parts:
            return np.zeros(0, np.uint32), np.zeros((0, 4), np.int16)
        idx = np.concatenate([(first + np.arange(len(q))) & 0xFFFFFFFF for first, q in parts])
        return idx.astype(np.uint32), np.concatenate([q for _, q in parts])

    def stats_dict(self) -> dict:
        s = self.dec.stats.to_dict()
        by_type = s.pop("by_type")
        s["frames_by_type"] = {(PacketType(k).name if k in protocol.KNOWN_TYPES else f"0x{k:02X}"): v
                               for k, v in sorted(by_type.items())}
        s.update(bad_payload=self.bad_payload, lost_frames=self.lost_frames, seq_jumps=self.seq_jumps,
                 duplicate_frames=self.duplicate_frames, out_of_order_frames=self.out_of_order_frames,
                 orientation_frames=self.orientation_frames, orientation_samples=self.orientation_samples,
                 samples_decoded=self.samples)
        if self.last_status is not None:
            s["device_status"] = self.last_status
        if self.errors:
            s["device_errors"] = self.errors[:20]
        return s


def protocol_descriptor(payload: bytes) -> DeviceDescriptor:
    from headmon.device import DESCRIPTOR_SIZE
    return DeviceDescriptor.unpack(payload[:DESCRIPTOR_SIZE])


def iter_capture_chunks(path: Path, reader: LinkReader, chunk: int = READ_CHUNK):
    """Feed a capture file to ``reader`` chunk by chunk; yields (sample_index u32, raw int16)."""
    from headmon.ingest.hashing import open_input
    with open_input(path) as f:   # hashed as it is read (ingest's source metadata)
        while True:
            data = f.read(chunk)
            if not data:
                break
            yield reader.feed(data)
    yield reader.finish()


def first_frame_offset(data: bytes) -> int | None:
    """Offset of the first CRC-valid frame of a known type in ``data`` (format detection)."""
    frames, _ = protocol.decode_stream(data)
    for f in frames:
        if f.known:
            return f.offset
    return None
