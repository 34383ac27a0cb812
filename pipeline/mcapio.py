"""Bulk MCAP stage files: write and read fixed-layout messages as numpy arrays.

Every MCAP headmon writes is a standard file (profile ``ros2``, schema encoding ``ros2msg``
with the full schema text inside, message encoding ``cdr``, zstd chunks, message indexes,
chunk indexes and statistics in the summary), so Foxglove, ``mcap``/``mcap_ros2`` and the
JavaScript decoders read it with nothing of ours installed. What is ours is the speed: a
batch of N fixed-size messages is encoded as one numpy structured array of whole Message
records — header fields and CDR body together — and decoded the same way, instead of one
Python call per message (``mcap.Writer.add_message`` / ``iter_messages`` manage about
0.25 M and 0.1 M messages/s here; see ``make bench``).

Each chunk holds the messages of one channel, in time order; chunks of different channels
may overlap in time, which the format allows and readers handle.

Metadata records map names to string values; headmon stores every value JSON-encoded so
that numbers, lists and nested objects survive (``StageFile.metadata`` decodes them).
"""
from __future__ import annotations

import hashlib
import json
import os
import struct
import sys
import tempfile
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import zstandard

from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

from headmon import msgdefs
from headmon.errors import InputError

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"
DEFAULT_CHUNK_BYTES = 4 << 20
# Level 1: ~2x the throughput of level 3 for ~5-15 % larger chunks (bench_mcapio); chunks are
# compressed by two worker threads while the caller encodes the next batch.
ZSTD_LEVEL = 1
ZSTD_THREADS = 2
READ_BATCH = 1 << 20  # messages decoded at a time by StageFile.read


def _library():
    from headmon import __version__
    return f"headmon {__version__}"


def _temporary_beside(path: Path, suffix=None) -> Path:
    """An empty temporary file in ``path``'s folder (created if missing), named after it."""
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give the name of the file to write")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or ".tmp", dir=path.parent)
    except OSError as e:
        why = {PermissionError: "permission denied", FileExistsError: "a file stands where a folder is needed",
               NotADirectoryError: "a file stands where a folder is needed"}.get(type(e), e.strerror or str(e))
        raise InputError(f"cannot write {path}: {why} in {path.parent}; choose a folder you can write to") from None
    os.close(fd)
    return Path(tmp)


def _publish(tmp: Path, path: Path):
    # mkstemp creates 0600; give the output the mode any new file would get (0666 - umask)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


@contextmanager
def atomic_path(path, suffix=None):
    """Yield a temporary path beside ``path``; rename it into place only on success.

    A killed or failed stage never leaves a file that make would take as up to date.
    """
    path = Path(path)
    tmp = _temporary_beside(path, suffix)
    try:
        yield tmp
        _publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_outputs(*paths, suffixes=None):
    """All or nothing for a stage with several outputs: yields a temporary path beside each of
    ``paths`` (None for None), all created before any work, so an unwritable target fails
    first. When the block succeeds, every temporary file that was written to (not empty) is
    renamed into place and the others are dropped (an optional output the stage had nothing
    for); when it fails, none of the targets is created or replaced."""
    paths = [None if p is None else Path(p) for p in paths]
    suffixes = suffixes or [None] * len(paths)
    temps = []
    try:
        for p, sfx in zip(paths, suffixes):
            temps.append(None if p is None else _temporary_beside(p, sfx))
        yield tuple(temps)
        for t, p in zip(temps, paths):
            if t is not None and t.stat().st_size > 0:
                _publish(t, p)
    finally:
        for t in temps:
            if t is not None:
                t.unlink(missing_ok=True)


def refuse_overwrite(output, inputs):
    """InputError if ``output`` is one of ``inputs`` (files a stage found itself, e.g. the logs
    of a folder): the rename at the end would silently replace what the stage read."""
    output = Path(output)
    if not output.exists():
        return
    for src in inputs:
        try:
            same = os.path.samefile(output, src)
        except OSError:
            continue
        if same:
            raise InputError(f"{output}: is one of the inputs ({src}); write the output to another file "
                             "(nothing was changed)")

def file_sha256(path, limit=None) -> str:
    """sha256 of a file (streamed)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            b = f.read(1 << 20)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


def provenance(command=None, inputs=()) -> dict:
    """The provenance metadata every stage stamps: version, command line, input hashes.

    No wall-clock time, so that the same inputs give the same bytes (CI rebuilds
    byte for byte); ``SOURCE_DATE_EPOCH`` is recorded when set.
    """
    from headmon import __version__
    d = {"headmon_version": __version__,
         "command": command if command is not None else " ".join(["headmon"] + sys.argv[1:]),
         "inputs": [{"path": str(p), "sha256": file_sha256(p)} for p in inputs if Path(p).is_file()]}
    if os.environ.get("SOURCE_DATE_EPOCH"):
        d["source_date_epoch"] = int(os.environ["SOURCE_DATE_EPOCH"])
    return d


def _record_dtype(body_size: int) -> np.dtype:
    # opcode, record length, channel id, sequence, log time, publish time, CDR header, body
    return np.dtype([("op", "u1"), ("len", "<u8"), ("chan", "<u2"), ("seq", "<u4"), ("log", "<u8"),
                     ("pub", "<u8"), ("cdr", "S4"), ("body", f"V{body_size}")])


class StageWriter:
    """Write a stage file; use as a context manager (atomic: renamed into place on success).

    >>> with StageWriter("imu.mcap") as w:
    ...     w.write("/imu", "Imu", t_ns, sample_index=idx, accel=a, gyro=g, mag=m)
    ...     w.add_metadata("device", {"device_id": "HM-0001"})

    ``write`` may be called many times per topic with consecutive batches (a day-long
    stream); log times must not decrease within a topic.
    """

    def __init__(self, path, command=None, inputs=(), chunk_bytes=DEFAULT_CHUNK_BYTES, provenance_meta=True):
        self.path = Path(path)
        self.command = command
        self.inputs = list(inputs)
        self.chunk_bytes = chunk_bytes
        self._want_provenance = provenance_meta
        self._ctx = None
        self._f = None
        self.schemas: dict[str, int] = {}     # schema name -> id
        self.channels: dict[str, tuple] = {}  # topic -> (id, msgtype)
        self._schema_records = []
        self._channel_records = []
        self._chunk_indexes = []
        self._metadata_indexes = []
        self._metadata = {}
        self._counts: dict[int, int] = {}
        self._seq: dict[int, int] = {}
        self._last_time: dict[int, int] = {}
        self._t0 = None
        self._t1 = None
        import collections
        from concurrent.futures import ThreadPoolExecutor
        self._pool = ThreadPoolExecutor(max_workers=ZSTD_THREADS, thread_name_prefix="mcap-zstd")
        self._pending = collections.deque()

    # -- lifecycle --------------------------------------------------------------------------
    def __enter__(self):
        self._ctx = atomic_path(self.path)
        self._tmp = self._ctx.__enter__()
        self._f = open(self._tmp, "wb")
        self._f.write(MAGIC)
        self._emit(Header(profile=PROFILE, library=_library()))
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            try:
                self.finish()
            except BaseException as e:
                # a file that could not be finished must not be renamed into place: let the
                # temporary-file context see the error (it deletes the file), then raise it
                self._abort()
                self._ctx.__exit__(type(e), e, e.__traceback__)
                raise
            return self._ctx.__exit__(None, None, None)
        self._abort()
        return self._ctx.__exit__(exc_type, exc, tb)

    def _abort(self):
        self._pending.clear()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._f.close()

    def _emit(self, record) -> int:
        b = RecordBuilder()
        record.write(b)
        data = b.end()
        off = self._f.tell()
        self._f.write(data)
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
        rec = Channel(id=cid, topic=topic, message_encoding="cdr", schema_id=self.schemas[name], metadata={})
        self.channels[topic] = (cid, msgtype)
        self._channel_records.append(rec)
        self._counts[cid] = 0
        self._seq[cid] = 0
        self._emit(rec)
        return cid

    # -- messages -------------------------------------------------------------------------------
    def write(self, topic: str, msgtype: str, log_time, **fields):
        """Write a batch of N fixed-layout messages: ``log_time`` (N,) int64 ns, fields as arrays."""
        log_time = np.ascontiguousarray(log_time, dtype=np.int64).reshape(-1)
        n = len(log_time)
        cid = self._channel(topic, msgtype)
        if n == 0:
            return
        if np.any(np.diff(log_time) < 0) or log_time[0] < self._last_time.get(cid, log_time[0]):
            raise ValueError(f"log times on {topic} must not decrease")
        lay = msgdefs.layout(msgtype)
        rdt = _record_dtype(lay.size)
        per_chunk = max(1, self.chunk_bytes // rdt.itemsize)
        # Whole Message records are built in one reusable buffer per chunk: the body fields are
        # written straight into it through a structured view at the body's offset.
        body_dt = np.dtype({"names": list(lay.dtype.names),
                            "formats": [lay.dtype.fields[k][0] for k in lay.dtype.names],
                            "offsets": [lay.dtype.fields[k][1] + 35 for k in lay.dtype.names],
                            "itemsize": rdt.itemsize})
        unknown = set(fields) - set(lay.api)
        if unknown:
            raise KeyError(f"{msgtype} has no field(s) {sorted(unknown)}; fields: {sorted(lay.api)}")
        fields = {k: np.asarray(v) for k, v in fields.items()}
        for s in range(0, n, per_chunk):
            e = min(n, s + per_chunk)
            part = {k: (v[s:e] if v.ndim and len(v) == n else v) for k, v in fields.items()}
            rec = np.zeros(e - s, rdt)
            msgdefs.fill_batch(rec.view(body_dt), msgtype, log_time[s:e], part)
            self._write_records(cid, log_time[s:e], rec, rdt)
        self._last_time[cid] = int(log_time[-1])

    def _write_records(self, cid, log_time, rec, rdt):
        n = len(log_time)
        rec["op"] = Opcode.MESSAGE
        rec["len"] = rdt.itemsize - 9
        rec["chan"] = cid
        seq0 = self._seq[cid]
        rec["seq"] = (seq0 + np.arange(n, dtype=np.int64)) & 0xFFFFFFFF
        rec["log"] = log_time
        rec["pub"] = log_time
        rec["cdr"] = msgdefs.CDR_HEADER
        self._append_chunk(cid, log_time, memoryview(rec).cast("B"), np.arange(n, dtype=np.uint64) * rdt.itemsize)
        self._seq[cid] = seq0 + n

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
        mi_start = self._f.tell()
        # MessageIndex record built in bulk: u16 channel, u32 byte length, then (time, offset) pairs
        pairs = np.empty((n, 2), "<u8")
        pairs[:, 0] = log_time
        pairs[:, 1] = offsets
        payload = struct.pack("<HI", cid, pairs.nbytes) + pairs.tobytes()
        self._f.write(struct.pack("<BQ", Opcode.MESSAGE_INDEX, len(payload)) + payload)
        end = self._f.tell()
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

    def add_metadata(self, name: str, data: dict):
        """A Metadata record; every value is stored JSON-encoded."""
        self._metadata[name] = data

    # -- summary --------------------------------------------------------------------------------
    def finish(self):
        self._drain()
        self._pool.shutdown()
        if self._want_provenance and "provenance" not in self._metadata:
            self._metadata["provenance"] = provenance(self.command, self.inputs)
        for name, data in self._metadata.items():
            md = {str(k): json.dumps(v, sort_keys=True, default=_json_default) for k, v in data.items()}
            rec = Metadata(name=name, metadata=md)
            b = RecordBuilder()
            rec.write(b)
            raw = b.end()
            off = self._f.tell()
            self._f.write(raw)
            self._metadata_indexes.append(MetadataIndex(offset=off, length=len(raw), name=name))
        self._emit(DataEnd(data_section_crc=0))
        summary_start = self._f.tell()
        groups = []

        def group(op, records):
            if not records:
                return
            start = self._f.tell()
            for r in records:
                self._emit(r)
            groups.append(SummaryOffset(group_opcode=op, group_start=start, group_length=self._f.tell() - start))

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
        summary_offset_start = self._f.tell()
        for g in groups:
            self._emit(g)
        # Footer with the summary CRC over everything from the summary start up to the CRC field.
        self._f.flush()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        with open(self._tmp, "rb") as r:
            r.seek(summary_start)
            crc = zlib.crc32(r.read())
        crc = zlib.crc32(footer_head, crc)
        self._f.write(footer_head + struct.pack("<I", crc))
        self._f.write(MAGIC)
        self._f.close()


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


# ==================================================================================================
# Reading
# ==================================================================================================

class StageFile:
    """Read a stage file (ours or any ros2/cdr MCAP with a summary) into numpy arrays.

    Raises :class:`InputError` naming the file and the problem for non-MCAP, empty and
    truncated files.
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a directory, not an MCAP file")
        size = self.path.stat().st_size
        if size == 0:
            raise InputError(f"{self.path}: empty file (0 bytes), not an MCAP file")
        with open(self.path, "rb") as f:
            head = f.read(8)
            if head != MAGIC:
                raise InputError(f"{self.path}: byte 0: not an MCAP file (no MCAP magic); "
                                 "headmon stage files are MCAP, see `headmon info --help`")
            f.seek(max(0, size - 8))
            tail = f.read(8)
            if size < 8 + 9 + 8 + 20 or tail != MAGIC:
                raise InputError(f"{self.path}: truncated MCAP ({size} bytes, no footer): the writer was "
                                 "interrupted; re-run the stage that wrote it, or recover it with `mcap recover`")
            f.seek(size - 8 - 20 - 9)
            op, _len, summary_start, summary_offset_start, _crc = struct.unpack("<BQQQI", f.read(29))
            if op != Opcode.FOOTER:
                raise InputError(f"{self.path}: byte {size - 37}: corrupt MCAP footer")
            self.size = size
            self.schemas, self.channels, self.chunk_indexes, self.metadata_indexes = {}, {}, [], []
            self.statistics = None
            if summary_start == 0:
                raise InputError(f"{self.path}: MCAP without a summary section; rewrite it with `mcap recover`")
            f.seek(summary_start)
            summary = f.read(size - 8 - 29 - summary_start)
        self._parse_summary(summary)
        self._metadata = None
        self._dctx = zstandard.ZstdDecompressor()

    def _parse_summary(self, buf):
        from mcap.stream_reader import StreamReader
        import io
        reader = StreamReader(io.BytesIO(MAGIC + buf + b""), skip_magic=False, emit_chunks=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    self.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, ChunkIndex):
                    self.chunk_indexes.append(rec)
                elif isinstance(rec, MetadataIndex):
                    self.metadata_indexes.append(rec)
                elif isinstance(rec, Statistics):
                    self.statistics = rec
        except Exception as e:  # the stream ends without a footer: expected here
            if not self.channels and not self.chunk_indexes:
                raise InputError(f"{self.path}: corrupt MCAP summary ({e})") from None
        self.chunk_indexes.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))

    # -- overview -------------------------------------------------------------------------------
    @property
    def topics(self) -> dict:
        """{topic: (schema name, message count)}"""
        counts = self.statistics.channel_message_counts if self.statistics else {}
        out = {}
        for cid, ch in sorted(self.channels.items()):
            sch = self.schemas.get(ch.schema_id)
            out[ch.topic] = (sch.name if sch else "", int(counts.get(cid, 0)))
        return out

    @property
    def time_range(self):
        if self.statistics is None or not self.statistics.message_count:
            return None
        return int(self.statistics.message_start_time), int(self.statistics.message_end_time)

    @property
    def metadata(self) -> dict:
        if self._metadata is None:
            self._metadata = {}
            with open(self.path, "rb") as f:
                for mi in self.metadata_indexes:
                    f.seek(mi.offset)
                    raw = f.read(mi.length)
                    rec = Metadata.read(_read_stream(raw[9:]))
                    vals = {}
                    for k, v in rec.metadata.items():
                        try:
                            vals[k] = json.loads(v)
                        except (ValueError, TypeError):
                            vals[k] = v
                    self._metadata[rec.name] = vals
        return self._metadata

    def has_topic(self, topic) -> bool:
        return any(c.topic == topic for c in self.channels.values())

    def _channel_for(self, topic):
        for cid, ch in self.channels.items():
            if ch.topic == topic:
                sch = self.schemas[ch.schema_id]
                if ch.message_encoding != "cdr" or sch.encoding != "ros2msg":
                    raise InputError(f"{self.path}: topic {topic} is {ch.message_encoding}/{sch.encoding}, not cdr/ros2msg")
                return cid, sch.name
        raise InputError(f"{self.path}: no topic {topic} (topics: {', '.join(self.topics) or 'none'})")

    # -- messages -------------------------------------------------------------------------------
    def _chunk_records(self, f, ci) -> bytes:
        """The decompressed records of one chunk. Thread-safe (pread, a decompressor per call),
        so the next chunks decompress in worker threads while the caller decodes this one."""
        raw = os.pread(f.fileno(), ci.chunk_length, ci.chunk_start_offset)
        if len(raw) < ci.chunk_length:
            raise InputError(f"{self.path}: byte {ci.chunk_start_offset}: chunk runs past the end of the file")
        op, _ = struct.unpack_from("<BQ", raw)
        pos = 9 + 8 + 8
        usize, ucrc = struct.unpack_from("<QI", raw, pos)
        pos += 12
        (clen,) = struct.unpack_from("<I", raw, pos)
        comp = raw[pos + 4:pos + 4 + clen].decode()
        pos += 4 + clen
        (rlen,) = struct.unpack_from("<Q", raw, pos)
        data = raw[pos + 8:pos + 8 + rlen]
        if comp == "zstd":
            data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif comp == "lz4":
            import lz4.frame
            data = lz4.frame.decompress(data)
        elif comp != "":
            raise InputError(f"{self.path}: unsupported chunk compression {comp!r}")
        if ucrc and zlib.crc32(data) != ucrc:
            raise InputError(f"{self.path}: byte {ci.chunk_start_offset}: chunk CRC mismatch (file corrupt)")
        return data

    def _decode_chunk(self, data: bytes, cid: int, msgtype: str):
        """(log_time, bodies structured array) of channel ``cid`` in one chunk's records."""
        lay = msgdefs.layout(msgtype) if msgtype else None
        if lay is not None:
            rdt = _record_dtype(lay.size)
            if len(data) % rdt.itemsize == 0 and len(data):
                rec = np.frombuffer(data, rdt)
                if (np.all(rec["op"] == Opcode.MESSAGE) and np.all(rec["len"] == rdt.itemsize - 9)
                        and np.all(rec["chan"] == cid)):
                    # a strided view of the bodies inside the records: no copy
                    body_dt = np.dtype({"names": list(lay.dtype.names),
                                        "formats": [lay.dtype.fields[k][0] for k in lay.dtype.names],
                                        "offsets": [lay.dtype.fields[k][1] + 35 for k in lay.dtype.names],
                                        "itemsize": rdt.itemsize})
                    return rec["log"].astype(np.int64), np.frombuffer(data, body_dt)
        # general path: walk the records
        times, bodies = [], []
        pos, n = 0, len(data)
        while pos + 9 <= n:
            op, ln = struct.unpack_from("<BQ", data, pos)
            if op == Opcode.MESSAGE:
                ch, _seq, lt, _pt = struct.unpack_from("<HIQQ", data, pos + 9)
                if ch == cid:
                    times.append(lt)
                    bodies.append(data[pos + 9 + 22:pos + 9 + ln])
            pos += 9 + ln
        return np.array(times, np.int64), bodies

    def iter_batches(self, topic: str, batch_size: int = 1_000_000, start_ns=None, end_ns=None):
        """Yield dicts of arrays (``log_time`` plus the API fields) of about ``batch_size`` messages."""
        cid, sname = self._channel_for(topic)
        msgtype = sname
        lay = msgdefs.layout(msgtype)
        if lay is None:
            raise InputError(f"{self.path}: {topic} ({sname}) is not a fixed-layout message; use events()")
        pend_t, pend_b, pend_n = [], [], 0
        wanted = [ci for ci in self.chunk_indexes if cid in ci.message_index_offsets
                  and (start_ns is None or ci.message_end_time >= start_ns)
                  and (end_ns is None or ci.message_start_time <= end_ns)]
        with open(self.path, "rb") as f:
            for data in _prefetched(lambda ci: self._chunk_records(f, ci), wanted):
                t, b = self._decode_chunk(data, cid, msgtype)
                if isinstance(b, list):
                    b = self._bodies_to_array(b, lay)
                if start_ns is not None or end_ns is not None:
                    m = np.ones(len(t), bool)
                    if start_ns is not None:
                        m &= t >= start_ns
                    if end_ns is not None:
                        m &= t <= end_ns
                    t, b = t[m], b[m]
                pend_t.append(t)
                pend_b.append(b)
                pend_n += len(t)
                if pend_n >= batch_size:
                    yield self._finish_batch(msgtype, pend_t, pend_b)
                    pend_t, pend_b, pend_n = [], [], 0
        if pend_n or not pend_t:
            if pend_t:
                yield self._finish_batch(msgtype, pend_t, pend_b)

    @staticmethod
    def _bodies_to_array(bodies, lay):
        arr = np.empty(len(bodies), lay.dtype)
        raw = arr.view(np.uint8).reshape(len(bodies), lay.size) if len(bodies) else None
        for i, b in enumerate(bodies):
            raw[i] = np.frombuffer(b[4:4 + lay.size], np.uint8)
        return arr

    @staticmethod
    def _finish_batch(msgtype, ts, bs):
        t = np.concatenate(ts) if len(ts) > 1 else ts[0]
        d = msgdefs.decode_batch(msgtype, list(bs))
        if len(t) > 1 and np.any(np.diff(t) < 0):  # chunks from other writers may interleave
            o = np.argsort(t, kind="stable")
            t = t[o]
            d = {k: v[o] for k, v in d.items()}
        d["log_time"] = t
        return d

    def read(self, topic: str, start_ns=None, end_ns=None) -> dict:
        """All messages of a topic as one dict of arrays (see :meth:`iter_batches`).

        The result arrays are allocated once from the file's message count and filled batch
        by batch, so the peak memory is the result plus one batch, not the result plus every
        undecoded record (a day of /imu: 0.8 GB of arrays instead of 2 GB at the peak).
        """
        total = self.topics.get(topic, ("", 0))[1]
        out, k = None, 0
        for d in self.iter_batches(topic, batch_size=READ_BATCH, start_ns=start_ns, end_ns=end_ns):
            n = len(d["log_time"])
            if out is None:
                if k + n > total or not all(isinstance(v, np.ndarray) for v in d.values()):
                    return self._read_at_once(topic, start_ns, end_ns)   # no usable count: the simple way
                out = {name: np.empty((total,) + v.shape[1:], v.dtype) for name, v in d.items()}
            elif k + n > total:
                return self._read_at_once(topic, start_ns, end_ns)
            for name, v in d.items():
                out[name][k:k + n] = v
            k += n
        if out is not None:
            if k < total:   # a time window: keep what was read (copy, so the rest is freed)
                out = {name: v[:k].copy() for name, v in out.items()}
            t = out["log_time"]
            if len(t) > 1 and np.any(t[1:] < t[:-1]):   # chunks of other writers may interleave across batches
                o = np.argsort(t, kind="stable")
                out = {name: v[o] for name, v in out.items()}
            return out
        return self._read_at_once(topic, start_ns, end_ns)

    def _read_at_once(self, topic, start_ns, end_ns) -> dict:
        parts = list(self.iter_batches(topic, batch_size=1 << 62, start_ns=start_ns, end_ns=end_ns))
        if parts:
            return parts[0]
        cid, sname = self._channel_for(topic)
        d = msgdefs.decode_batch(sname, np.zeros(0, msgdefs.layout(sname).dtype))
        d["log_time"] = np.zeros(0, np.int64)
        return d

    def events(self, topic: str = "/events") -> list[dict]:
        """Messages of an Event topic as dicts: log_time, sample_index, kind, detail (parsed JSON)."""
        if not self.has_topic(topic):
            return []
        cid, sname = self._channel_for(topic)
        out = []
        with open(self.path, "rb") as f:
            for ci in self.chunk_indexes:
                if cid not in ci.message_index_offsets:
                    continue
                t, bodies = self._decode_chunk(self._chunk_records(f, ci), cid, None)
                for lt, body in zip(t, bodies):
                    m = msgdefs.decode_one(sname, body)
                    try:
                        detail = json.loads(m["detail"])
                    except ValueError:
                        detail = m["detail"]
                    out.append({"log_time": int(lt), "sample_index": m["sample_index"], "kind": m["kind"], "detail": detail})
        out.sort(key=lambda e: e["log_time"])
        return out


def _prefetched(fn, items, workers=2, ahead=3):
    """``map(fn, items)`` with up to ``ahead`` calls running in worker threads, in order."""
    import collections
    import itertools
    from concurrent.futures import ThreadPoolExecutor
    if len(items) <= 1:
        yield from map(fn, items)
        return
    it = iter(items)
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="mcap-read") as pool:
        pending = collections.deque(pool.submit(fn, x) for x in itertools.islice(it, ahead))
        try:
            while pending:
                fut = pending.popleft()
                nxt = next(it, None)
                if nxt is not None:
                    pending.append(pool.submit(fn, nxt))
                yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def _read_stream(raw):
    from mcap.data_stream import ReadDataStream
    import io
    return ReadDataStream(io.BytesIO(raw))
