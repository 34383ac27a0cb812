"""The bulk MCAP writer: batches of fixed-layout messages as numpy arrays -> a stage file.

See :mod:`headmon.mcapio` for the file layout every headmon MCAP follows.
"""
from __future__ import annotations

import collections
import json
import queue
import struct
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import zstandard

from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

from headmon.mcapio import msgdefs
from headmon.mcapio.outputs import atomic_path, provenance

MAGIC = b"\x89MCAP0\r\n"
# Version of headmon's stage-file format, in every file's "format" metadata. 1 (no "format"
# record): float64 messages, rpy stored. 2: float32 vectors rounded to the steps their .msg
# states, rpy derived on read. 3: sample topics stored as blocks of up to 100 samples per
# message (msgdefs.to_blocks). Readers take each file's layout from its own schema text, so
# every version reads.
FORMAT_VERSION = 3
PROFILE = "ros2"
DEFAULT_CHUNK_BYTES = 4 << 20
# Level 1: ~2x the throughput of level 3 for ~5-15 % larger chunks (bench_mcapio); chunks are
# compressed by two worker threads while the caller encodes the next batch.
ZSTD_LEVEL = 1
ZSTD_THREADS = 2


def _library():
    from headmon import __version__
    return f"headmon {__version__}"



def _record_dtype(body_size: int) -> np.dtype:
    # opcode, record length, channel id, sequence, log time, publish time, CDR header, body
    return np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("seq", "<u4"), ("log", "<u8"),
                     ("pub", "<u8"), ("cdr", "S4"), ("body", f"V{body_size}")])


def _bodies_in_records(lay, rdt: np.dtype) -> np.dtype:
    """A structured dtype that views the message bodies (layout ``lay``) inside an array of
    whole Message records (``rdt``): the body fields at their offsets past the 35-byte head."""
    return np.dtype({"names": list(lay.dtype.names),
                     "formats": [lay.dtype.fields[k][0] for k in lay.dtype.names],
                     "offsets": [lay.dtype.fields[k][1] + 35 for k in lay.dtype.names],
                     "itemsize": rdt.itemsize})


class StageWriter:
    """Write a stage file; use as a context manager (atomic: renamed into place on success).

    >>> with StageWriter("imu.mcap") as w:
    ...     w.write("/imu", "Imu", t_ns, sample_index=idx, accel=a, gyro=g, mag=m)
    ...     w.add_metadata("device", {"device_id": "HM-0001"})

    ``write`` may be called many times per topic with consecutive batches (a day-long
    stream); log times must not decrease within a topic.
    """

    def __init__(self, path, command=None, inputs=(), chunk_bytes=DEFAULT_CHUNK_BYTES, provenance_meta=True,
                 blocks=True):
        """``blocks=False``: a message per sample, as before format version 3 (``headmon export
        -o X.mcap``: Foxglove's Plot panel plots messages, so it then plots every sample)."""
        self.path = Path(path)
        self.blocks = blocks
        self.command = command
        self.inputs = list(inputs)
        self.chunk_bytes = chunk_bytes
        self._want_provenance = provenance_meta
        self._ctx: AbstractContextManager[Path] | None = None
        self._f: BinaryIO | None = None
        self.schemas: dict[str, int] = {}     # schema name -> id
        self.channels: dict[str, tuple] = {}  # topic -> (id, msgtype)
        self._schema_records: list[Schema] = []
        self._channel_records: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._links: dict[str, dict] = {}
        self._derived: dict[str, dict] = {}
        self._metadata_indexes: list[MetadataIndex] = []
        self._metadata: dict[str, dict] = {}
        self._counts: dict[int, int] = {}
        self._seq: dict[int, int] = {}   # Event messages' sequence numbers (sample messages use 0)
        self._last_time: dict[int, int] = {}
        self._t0: int | None = None
        self._t1: int | None = None
        self._pool = ThreadPoolExecutor(max_workers=ZSTD_THREADS, thread_name_prefix="mcap-zstd")
        # (compression job, channel id, log times, uncompressed chunk, message offsets in it)
        self._pending: collections.deque[tuple[Future[bytes], int, np.ndarray, memoryview | bytes, np.ndarray]] = \
            collections.deque()
        self._block_tail: dict[str, tuple] = {}   # topic -> (msgtype, bodies, times) not yet a whole block
        self._blocked: dict[str, dict] = {}       # topic -> facts readers need (the blocked_topics record)

    # -- lifecycle --------------------------------------------------------------------------
    def __enter__(self) -> "StageWriter":
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self._f = open(self._tmp, "wb")
        self._f.write(MAGIC)
        self._emit(Header(profile=PROFILE, library=_library()))
        return self

    def __exit__(self, exc_type, exc, tb) -> bool | None:
        ctx = self._ctx
        assert ctx is not None, "__exit__ without __enter__"
        if exc_type is None:
            try:
                self.finish()
            except BaseException as e:
                # a file that could not be finished must not be renamed into place: let the
                # temporary-file context see the error (it deletes the file), then raise it
                self._abort()
                ctx.__exit__(type(e), e, e.__traceback__)
                raise
            return ctx.__exit__(None, None, None)
        self._abort()
        return ctx.__exit__(exc_type, exc, tb)

    def _out(self) -> BinaryIO:
        """The temporary file being written (open between ``__enter__`` and :meth:`finish`)."""
        f = self._f
        assert f is not None, "StageWriter is used as a context manager: with StageWriter(path) as w"
        return f

    def _abort(self) -> None:
        self._pending.clear()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._out().close()

    def _emit(self, record: Any) -> int:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        f = self._out()
        off = f.tell()
        f.write(data)
        return off

    # -- registration --------------------------------------------------------------------------
    def _channel(self, topic: str, msgtype: str) -> int:
        if topic in self.channels:
            cid, t = self.channels[topic]
            if t != msgtype:
                raise ValueError(f"topic {topic} was registered as {t}, not {msgtype}")
            return cid
        name = msgdefs.schema_name(msgtype)
        if name not in self.schemas:
            sid = len(self.schemas) + 1
            rec = Schema(id=sid, name=name, encoding="ros2msg", data=msgdefs.schema_text(msgtype).encode())
            self.schemas[name] = sid
            self._schema_records.append(rec)
            self._emit(rec)
        cid = len(self.channels) + 1
        chan = Channel(id=cid, topic=topic, message_encoding="cdr", schema_id=self.schemas[name], metadata={})
        self.channels[topic] = (cid, msgtype)
        self._channel_records.append(chan)
        self._counts[cid] = 0
        self._seq[cid] = 0
        self._emit(chan)
        return cid

    # -- messages -------------------------------------------------------------------------------
    def write(self, topic: str, msgtype: str, log_time, **fields):
        """Write a batch of N fixed-layout messages: ``log_time`` (N,) int64 ns, fields as arrays.

        Sample messages (a ``stamp`` and a ``sample_index``: :func:`msgdefs.blockable`) are
        stored as blocks of up to :data:`msgdefs.BLOCK_SAMPLES` samples (format version 3);
        a batch's last partial block waits for the next batch or :meth:`finish`, so the blocks
        do not depend on how the caller batches."""
        log_time = np.ascontiguousarray(log_time, dtype=np.int64).reshape(-1)
        n = len(log_time)
        blocked = self.blocks and msgdefs.blockable(msgtype)
        cid = self._channel(topic, msgdefs.block_type(msgtype) if blocked else msgtype)
        if n == 0:
            return
        if np.any(np.diff(log_time) < 0) or log_time[0] < self._last_time.get(cid, log_time[0]):
            raise ValueError(f"log times on {topic} must not decrease")
        lay = msgdefs.check_fields(msgtype, fields)
        fields = {k: np.asarray(v) for k, v in fields.items()}
        self._last_time[cid] = int(log_time[-1])
        if blocked:
            if "stamp" in fields and not np.array_equal(np.broadcast_to(fields["stamp"], (n,)), log_time):
                raise ValueError(f"{topic}: a block's samples are stamped with their log times; stamp differs")
            body = np.zeros(n, lay.dtype)
            msgdefs.fill_batch(body, msgtype, log_time, fields)
            self._write_blocks(topic, cid, msgtype, body, log_time)
            return
        rdt = _record_dtype(lay.size)
        per_chunk = max(1, self.chunk_bytes // rdt.itemsize)
        # Whole Message records are built in one reusable buffer per chunk: the body fields are
        # written straight into it through a structured view at the body's offset.
        body_dt = _bodies_in_records(lay, rdt)
        for s in range(0, n, per_chunk):
            e = min(n, s + per_chunk)
            part = {k: (v[s:e] if v.ndim and len(v) == n else v) for k, v in fields.items()}
            rec = np.zeros(e - s, rdt)
            msgdefs.fill_batch(rec.view(body_dt), msgtype, log_time[s:e], part)
            self._write_records(cid, log_time[s:e], rec, rdt)

    def _write_blocks(self, topic, cid, msgtype, body, t, final=False):
        """Blocks of whole runs of samples; the last run's partial block is kept back unless
        ``final``. A run ends where a time step does not fit a block's uint32 steps (a gap
        > 4.29 s); counter steps are stored mod 2^32, so any counter sequence fits."""
        if topic in self._block_tail:
            _mt, b0, t0 = self._block_tail.pop(topic)
            body, t = np.concatenate([b0, body]), np.concatenate([t0, t])
        cuts = np.flatnonzero(np.diff(t) > msgdefs.MAX_BLOCK_STEP) + 1
        bounds = [0, *cuts.tolist(), len(t)]
        B = msgdefs.BLOCK_SAMPLES
        times, parts = [], []
        for k, (s, e) in enumerate(zip(bounds[:-1], bounds[1:])):
            if k == len(bounds) - 2 and not final:
                keep = (e - s) % B
                if keep:
                    self._block_tail[topic] = (msgtype, body[e - keep:e].copy(), t[e - keep:e].copy())
                    e -= keep
            if e > s:
                bt, blocks = msgdefs.to_blocks(msgtype, body[s:e], t[s:e])
                times.append(bt)
                parts.append(blocks)
                facts = self._blocked.setdefault(topic, {"schema": msgdefs.schema_name(msgtype), "samples": 0,
                                                         "blocks": 0, "max_block_span_ns": 0})
                facts["samples"] += e - s
                facts["blocks"] += len(bt)
                facts["end_ns"] = int(t[e - 1])
                facts["last_block_ns"] = int(bt[-1])
                span = t[s:e][np.minimum(np.arange(0, e - s, B) + B, e - s) - 1] - bt
                facts["max_block_span_ns"] = max(facts["max_block_span_ns"], int(span.max()))
        if parts:   # every run of this call in the same chunks (a gappy stream is not a chunk a run)
            blocks = parts[0]
            if len(parts) > 1:
                # not np.concatenate: it may pack a structured dtype, dropping the padding CDR needs;
                # zeroed, not np.empty: a structured copy moves the fields only, so the padding
                # would keep whatever the memory held (the same inputs gave different bytes)
                blocks = np.zeros(sum(len(p) for p in parts), parts[0].dtype)
                pos = 0
                for p in parts:
                    blocks[pos:pos + len(p)] = p
                    pos += len(p)
            self._write_bodies(cid, np.concatenate(times), blocks)

    def _write_bodies(self, cid, log_time, bodies):
        """Message records of ready-made bodies (a structured array of one fixed layout)."""
        want = msgdefs.fixed_layout(next(t for c, t in self.channels.values() if c == cid)).dtype
        if bodies.dtype != want:   # their bytes become the messages: they must be the schema's layout
            raise AssertionError(f"message bodies of dtype {bodies.dtype}, not the schema's {want}")
        rdt = _record_dtype(bodies.dtype.itemsize)
        per_chunk = max(1, self.chunk_bytes // rdt.itemsize)
        raw = np.ascontiguousarray(bodies).view(np.dtype((np.void, bodies.dtype.itemsize)))
        for s in range(0, len(log_time), per_chunk):
            e = min(len(log_time), s + per_chunk)
            rec = np.zeros(e - s, rdt)
            rec["body"] = raw[s:e]
            self._write_records(cid, log_time[s:e], rec, rdt)

    def _write_records(self, cid, log_time, rec, rdt):
        n = len(log_time)
        rec["op"] = Opcode.MESSAGE
        rec["len"] = rdt.itemsize - 9
        rec["chan"] = cid
        # sequence 0 = "not assigned" (optional in MCAP): a counter costs 3 compressed bytes per
        # message, and sample_index already counts the samples (format version 2)
        rec["seq"] = 0
        rec["log"] = log_time
        rec["pub"] = log_time
        rec["cdr"] = msgdefs.CDR_HEADER
        self._append_chunk(cid, log_time, memoryview(rec).cast("B"), np.arange(n, dtype=np.uint64) * rdt.itemsize)

    def _append_chunk(self, cid, log_time, raw, offsets):
        """Queue a chunk: compressed by a worker thread (zstd releases the GIL), written in order.

        Encoding the next batch and compressing the last ones overlap on the two cores.
        """
        job = self._pool.submit(_compress, raw)
        self._pending.append((job, cid, log_time, raw, offsets))
        while len(self._pending) > self.MAX_PENDING:
            self._write_pending()

    MAX_PENDING = 3

    def _drain(self):
        while self._pending:
            self._write_pending()

    def _write_pending(self):
        job, cid, log_time, raw, offsets = self._pending.popleft()
        compressed = job.result()
        n = len(log_time)
        size = raw.nbytes if isinstance(raw, memoryview) else len(raw)
        t0, t1 = int(log_time[0]), int(log_time[-1])
        # Integrity: the zstd frame carries its own content checksum (xxhash64, checked on every
        # decompression, ~10x cheaper than CRC-32), so the chunk's optional CRC is left 0 (= absent).
        chunk = Chunk(message_start_time=t0, message_end_time=t1, uncompressed_size=size,
                      uncompressed_crc=0, compression="zstd", data=compressed)
        start = self._emit(chunk)
        f = self._out()
        mi_start = f.tell()
        # MessageIndex record built in bulk: u16 channel, u32 byte length, then (time, offset) pairs.
        # 16 uncompressed bytes per message, but the JavaScript reader Foxglove uses refuses
        # chunks without them (measured for format version 2), so they stay: since version 3
        # a message is a block of up to 100 samples, so they cost 0.16 bytes a sample.
        pairs = np.empty((n, 2), "<u8")
        pairs[:, 0] = log_time
        pairs[:, 1] = offsets
        payload = struct.pack("<HI", cid, pairs.nbytes) + pairs.tobytes()
        f.write(struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(payload)) + payload)
        end = f.tell()
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start, chunk_length=mi_start - start,
            message_index_offsets={cid: mi_start}, message_index_length=end - mi_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=size))
        self._counts[cid] += n
        self._t0 = t0 if self._t0 is None else min(self._t0, t0)
        self._t1 = t1 if self._t1 is None else max(self._t1, t1)

    def write_events(self, topic: str, log_time, sample_index, kinds, details, msgtype: str = "Event"):
        """Write variable-size Event messages (strings), one CDR encoding per message."""
        log_time = np.asarray(log_time, dtype=np.int64).reshape(-1)
        n = len(log_time)
        cid = self._channel(topic, msgtype)
        if n == 0:
            return
        order = np.argsort(log_time, kind="stable")
        sample_index = np.asarray(sample_index).reshape(-1)
        parts, offsets, times = [], [], []
        pos = 0
        seq = self._seq[cid]
        for k in order:
            t = int(log_time[k])
            d = details[k]
            body = msgdefs.encode_one(msgtype, {
                "stamp": {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000},
                "sample_index": int(sample_index[k]) & 0xFFFFFFFF, "kind": str(kinds[k]),
                "detail": d if isinstance(d, str) else json.dumps(d, sort_keys=True)})
            rec = struct.pack("<BQHIQQ", Opcode.MESSAGE, 2 + 4 + 8 + 8 + len(body), cid, seq & 0xFFFFFFFF, t, t) + body
            parts.append(rec)
            offsets.append(pos)
            times.append(t)
            pos += len(rec)
            seq += 1
        self._seq[cid] = seq
        self._append_chunk(cid, np.array(times, np.int64), b"".join(parts), np.array(offsets, np.uint64))

    def derive_topic(self, topic: str, source: str, scale: dict, schema: str):
        """Record that ``topic`` is not stored but computed by readers from ``source``, a topic of
        this file with the same messages: every field of ``scale`` is ``source``'s field (int
        counts) times the scale, in float64, and the other fields (stamp, sample_index) are
        copied. raw.mcap's /imu (nominal SI) from /imu_raw (counts): the values are exactly
        those a stored float64 /imu had, for no bytes."""
        ent = {"from": source, "schema": msgdefs.schema_name(schema),
               "scale": {k: [float(x) for x in np.asarray(v, dtype=np.float64).reshape(-1)] for k, v in scale.items()}}
        if self._derived.setdefault(topic, ent) != ent:
            raise ValueError(f"{topic} is already derived from {source} with other scales")

    def link_topic(self, topic: str, path, messages: int, schema: str = ""):
        """Record that ``topic`` is not copied into this file but read from ``path`` (the stage's
        input; stored relative to this file's folder): :class:`StageFile` reads it from there
        as if it were here. ``messages``: its message count, checked when it is read."""
        import os
        rel = os.path.relpath(Path(path).resolve(), self.path.resolve().parent)
        self._links[topic] = {"path": rel, "messages": int(messages), "schema": schema}

    def add_metadata(self, name: str, data: dict):
        """A Metadata record; every value is stored JSON-encoded."""
        self._metadata[name] = data

    # -- summary --------------------------------------------------------------------------------
    def finish(self) -> None:
        for topic in list(self._block_tail):
            msgtype, body, t = self._block_tail.pop(topic)
            self._write_blocks(topic, self.channels[topic][0], msgtype, body, t, final=True)
        self._drain()
        self._pool.shutdown()
        # always this writer's own (a stage copies its input's metadata records)
        self._metadata["format"] = {"version": FORMAT_VERSION, "doc": "README.md, Formats",
                                    "sample_blocks": bool(self.blocks)}
        for name, val in (("linked_topics", self._links), ("derived_topics", self._derived),
                          ("blocked_topics", self._blocked)):
            if val:
                self._metadata[name] = val
            else:
                self._metadata.pop(name, None)
        if self._want_provenance and "provenance" not in self._metadata:
            self._metadata["provenance"] = provenance(self.command, self.inputs)
        f = self._out()
        for name, data in self._metadata.items():
            md = {str(k): json.dumps(v, sort_keys=True, default=_json_default) for k, v in data.items()}
            rec = Metadata(name=name, metadata=md)
            b = RecordBuilder()
            rec.write(b)
            raw = b.end()
            off = f.tell()
            f.write(raw)
            self._metadata_indexes.append(MetadataIndex(offset=off, length=len(raw), name=name))
        self._emit(DataEnd(data_section_crc=0))
        summary_start = f.tell()
        groups = []

        def group(op: int, records: list) -> None:
            if not records:
                return
            start = f.tell()
            for r in records:
                self._emit(r)
            groups.append(SummaryOffset(group_opcode=op, group_start=start, group_length=f.tell() - start))

        group(Opcode.SCHEMA, self._schema_records)
        group(Opcode.CHANNEL, self._channel_records)
        stats = Statistics(
            message_count=sum(self._counts.values()), schema_count=len(self._schema_records),
            channel_count=len(self._channel_records), attachment_count=0, metadata_count=len(self._metadata),
            chunk_count=len(self._chunk_indexes), message_start_time=self._t0 or 0, message_end_time=self._t1 or 0,
            channel_message_counts=dict(self._counts))
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = f.tell()
        for g in groups:
            self._emit(g)
        # Footer with the summary CRC over everything from the summary start up to the CRC field.
        f.flush()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        with open(self._tmp, "rb") as r:
            r.seek(summary_start)
            crc = zlib.crc32(r.read())
        crc = zlib.crc32(footer_head, crc)
        f.write(footer_head + struct.pack("<I", crc))
        f.write(MAGIC)
        f.close()


def _compress(raw) -> bytes:
    # a compressor per call: ZstdCompressor objects must not be shared between threads
    return zstandard.ZstdCompressor(level=ZSTD_LEVEL, write_checksum=True).compress(raw)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


class AsyncWriter:
    """Run a StageWriter's calls in a worker thread, in order, so that decoding the next chunk
    overlaps encoding and compressing the last one (zstd and most numpy work release the GIL).

    At most ``depth`` calls wait in the queue (bounded memory). An error in the worker is
    raised by the next call or by :meth:`join`.
    """

    def __init__(self, writer: StageWriter, depth: int = 4):
        import threading
        self.w = writer
        # (method name, args, kwargs) of each call; None ends the worker
        self.q: queue.Queue[tuple[str, tuple, dict] | None] = queue.Queue(maxsize=depth)
        self.error: BaseException | None = None
        self.t = threading.Thread(target=self._run, name="headmon-stage-writer", daemon=True)
        self.t.start()

    def _run(self):
        while True:
            item = self.q.get()
            if item is None:
                return
            if self.error is not None:
                continue
            name, args, kw = item
            try:
                getattr(self.w, name)(*args, **kw)
            except BaseException as e:  # re-raised in the caller's thread
                self.error = e

    def _call(self, name, *args, **kw):
        if self.error is not None:
            raise self.error
        self.q.put((name, args, kw))

    def write(self, *a, **k):
        self._call("write", *a, **k)

    def write_events(self, *a, **k):
        self._call("write_events", *a, **k)

    def add_metadata(self, *a, **k):
        self._call("add_metadata", *a, **k)

    def derive_topic(self, *a, **k):
        self._call("derive_topic", *a, **k)

    def join(self):
        """Wait for every queued call; raise the worker's error if there was one."""
        self.q.put(None)
        self.t.join()
        if self.error is not None:
            raise self.error
