"""The bulk MCAP reader: a stage file (ours or any ros2/cdr MCAP with a summary) -> numpy arrays."""
from __future__ import annotations

import json
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import zstandard

from mcap.records import Channel, ChunkIndex, Metadata, MetadataIndex, Schema, Statistics
from mcap.opcode import Opcode

from headmon.mcapio import msgdefs
from headmon.errors import InputError
from headmon.mcapio.writer import MAGIC, _bodies_in_records, _record_dtype

READ_BATCH = 1 << 20  # messages decoded at a time by StageFile.read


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
        self._metadata: dict | None = None
        self._facts = None
        self._linked_files = {}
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
        blocked = self._block_facts()
        out = {}
        for cid, ch in sorted(self.channels.items()):
            sch = self.schemas.get(ch.schema_id)
            if ch.topic in blocked:   # sample blocks: the samples, and the schema of one sample
                out[ch.topic] = (blocked[ch.topic]["schema"], blocked[ch.topic]["samples"])
                continue
            out[ch.topic] = (sch.name if sch else "", int(counts.get(cid, 0)))
        for topic, ent in self._linked().items():
            out.setdefault(topic, (str(ent.get("schema", "")), int(ent.get("messages", 0))))
        for topic, ent in self._derived().items():
            if ent.get("from") in out:
                out.setdefault(topic, (str(ent.get("schema", "")), out[ent["from"]][1]))
        return out

    @property
    def time_range(self) -> tuple[int, int] | None:
        if self.statistics is None or not self.statistics.message_count:
            return None
        # a block's log time is its first sample's: the last sample of each is in the block facts
        ends = [v["end_ns"] for v in self._block_facts().values() if v["end_ns"] is not None]
        return int(self.statistics.message_start_time), max([int(self.statistics.message_end_time), *ends])

    # records the writer keeps for its readers, not the stage's: hidden from ``metadata`` (so a
    # stage copying its input's metadata never copies them)
    INTERNAL_METADATA = ("linked_topics", "derived_topics", "blocked_topics")

    @property
    def metadata(self) -> dict:
        return {k: v for k, v in self._load_metadata().items() if k not in self.INTERNAL_METADATA}

    def _internal(self, name) -> dict:
        v = self._load_metadata().get(name)
        return v if isinstance(v, dict) else {}

    def _load_metadata(self) -> dict:
        """Every metadata record, read on first use."""
        if self._metadata is None:
            meta = {}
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
                    meta[rec.name] = vals
            self._metadata = meta
        return self._metadata

    def has_topic(self, topic) -> bool:
        return any(c.topic == topic for c in self.channels.values()) or topic in self._linked() \
            or topic in self.topics

    @staticmethod
    def _chunk_has(ci, cid) -> bool:
        """Whether chunk ``ci`` may hold messages of channel ``cid``: from its message index; a
        chunk without one (optional in MCAP) may hold any channel, so it is scanned."""
        return not ci.message_index_offsets or cid in ci.message_index_offsets

    # -- topics stored in another file ----------------------------------------------------------
    def _linked(self) -> dict:
        """{topic: {"path": file relative to this one's folder, "messages": count}}: topics this
        file does not copy but reads from its input (fused.mcap's /imu, format version 2)."""
        return {t: v for t, v in self._internal("linked_topics").items() if isinstance(v, dict)}

    def linked_file(self, topic) -> "StageFile":
        """The file a linked topic is read from (opened once), or InputError naming it."""
        ent = self._linked()[topic]
        if topic not in self._linked_files:
            p = Path(ent["path"])
            p = p if p.is_absolute() else self.path.parent / p
            if not p.is_file():
                raise InputError(f"{self.path}: {topic} is not copied into this file but read from {p} (the input of "
                                 f"the stage that wrote it), which is missing; put that file back beside it, or "
                                 "re-run the stage")
            other = StageFile(p)
            have = other.topics.get(topic, ("", -1))[1]
            if have != ent.get("messages", have):
                raise InputError(f"{self.path}: {topic} is read from {p}, which has {have} messages there, not the "
                                 f"{ent['messages']} this file was made from (the file was replaced); re-run the stage")
            self._linked_files[topic] = other
        return self._linked_files[topic]

    def is_linked(self, topic) -> bool:
        """Whether ``topic`` is read from another file (:meth:`linked_file`) rather than this one."""
        return not self._own(topic)

    def _own(self, topic) -> bool:
        return any(c.topic == topic for c in self.channels.values()) or topic not in self._linked()

    # -- topics stored as sample blocks (format version 3) -------------------------------------
    def _block_facts(self) -> dict:
        """{topic: {"schema": one sample's schema, "samples": n, "end_ns": the last sample's time
        (None without samples), "max_block_span_ns": ...}} of the topics stored as sample blocks
        (:func:`msgdefs.to_blocks`). From the writer's ``blocked_topics`` record where it still
        describes the file (its block count and last block time agree with the file's
        statistics and chunk index); else, e.g. after another tool cut or merged the file, by
        reading the blocks' counts and steps."""
        if self._facts is not None:
            return self._facts
        rec = {t: v for t, v in self._internal("blocked_topics").items() if isinstance(v, dict)}
        counts = self.statistics.channel_message_counts if self.statistics else {}
        facts: dict[str, dict[str, Any]] = {}
        for cid, ch in self.channels.items():
            sch = self.schemas.get(ch.schema_id)
            if sch is None or not sch.name.endswith(msgdefs.BLOCK_SUFFIX):
                continue
            try:
                lay = self._layout(cid)
            except InputError:
                continue
            if not msgdefs.is_block(sch.name, lay):
                continue
            r = rec.get(ch.topic, {})
            last = max((ci.message_end_time for ci in self.chunk_indexes if cid in ci.message_index_offsets),
                       default=None)
            if counts.get(cid) == 0:
                facts[ch.topic] = {"samples": 0, "end_ns": None, "max_block_span_ns": 0}
            elif r.get("blocks") == counts.get(cid) and r.get("last_block_ns") == last and "samples" in r:
                facts[ch.topic] = {k: int(r[k]) for k in ("samples", "end_ns", "max_block_span_ns")}
            else:
                facts[ch.topic] = self._scan_blocks(cid, lay)
            facts[ch.topic]["schema"] = msgdefs.sample_type(sch.name)
        self._facts = facts
        return facts

    def _scan_blocks(self, cid, lay) -> dict:
        """Samples, last sample time and longest block span of channel ``cid``, from its blocks."""
        n, end, span = 0, None, 0
        for t, b in self._bodies(cid, lay, self._chunks(cid)):
            if not len(b):
                continue
            c = self._checked_counts(b, lay, self.channels[cid].topic)
            dt = msgdefs.field_view(b, "dt_ns").astype(np.int64)
            within = np.where(np.arange(dt.shape[1]) < c[:, None], np.cumsum(dt, axis=1), 0).max(axis=1)
            n += int(c.sum())
            span = max(span, int(within.max()))
            end = max(int((t + within).max()), end if end is not None else -1)
        return {"samples": n, "end_ns": end, "max_block_span_ns": span}

    def _checked_counts(self, b, lay, topic):
        c = msgdefs.field_view(b, "count").astype(np.int64)
        width = lay.dtype.fields["dt_ns"][0].shape[0]
        bad = (c < 1) | (c > width)
        if bad.any():
            raise InputError(f"{self.path}: {topic}: a sample block says it holds {int(c[bad][0])} samples (1..{width}): "
                             "the file is corrupt; re-run the stage that wrote it")
        return c

    # -- topics computed from another topic of this file ----------------------------------------
    def _derived(self) -> dict:
        """{topic: {"from": source topic, "schema": ..., "scale": {field: [k...]}}}: topics not
        stored but computed from a stored one (raw.mcap's /imu from /imu_raw, format version 2)."""
        return {t: v for t, v in self._internal("derived_topics").items()
                if isinstance(v, dict) and not any(c.topic == t for c in self.channels.values())}

    def _derive(self, topic, d: dict) -> dict:
        ent = self._derived()[topic]
        out = dict(d)
        for k, s in ent["scale"].items():
            out[k] = np.multiply(d[k], np.asarray(s, dtype=np.float64))
        return out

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

    def layout(self, topic: str):
        """The fixed layout of a topic's messages as the file defines them (its schema text),
        or None for variable-size messages (Event)."""
        if not self._own(topic):
            return self.linked_file(topic).layout(topic)
        if topic in self._derived():
            return msgdefs.layout(self._derived()[topic]["schema"])
        cid, sname = self._channel_for(topic)
        return self._layout(cid)

    def _layout(self, cid):
        sch = self.schemas[self.channels[cid].schema_id]
        try:
            return msgdefs.layout(sch.name, sch.data.decode())
        except (KeyError, ValueError) as e:
            raise InputError(f"{self.path}: schema {sch.name}: {e}") from None

    def _decode_chunk(self, data: bytes, cid: int, lay=None):
        """(log_time, bodies structured array) of channel ``cid`` in one chunk's records."""
        if lay is not None:
            rdt = _record_dtype(lay.size)
            if len(data) % rdt.itemsize == 0 and len(data):
                rec = np.frombuffer(data, rdt)
                if (np.all(rec["op"] == Opcode.MESSAGE) and np.all(rec["len"] == rdt.itemsize - 9)
                        and np.all(rec["chan"] == cid)):
                    # a strided view of the bodies inside the records: no copy
                    return rec["log"].astype(np.int64), np.frombuffer(data, _bodies_in_records(lay, rdt))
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

    def iter_batches(self, topic: str, batch_size: int = 1_000_000, start_ns=None, end_ns=None) -> Iterator[dict]:
        """Yield dicts of arrays (``log_time`` plus the API fields) of about ``batch_size`` messages."""
        if not self._own(topic):
            yield from self.linked_file(topic).iter_batches(topic, batch_size, start_ns, end_ns)
            return
        if topic in self._derived():
            for d in self.iter_batches(self._derived()[topic]["from"], batch_size, start_ns, end_ns):
                yield self._derive(topic, d)
            return
        cid, sname = self._channel_for(topic)
        msgtype = sname
        lay = self._layout(cid)
        if lay is None:
            raise InputError(f"{self.path}: {topic} ({sname}) is not a fixed-layout message; use events()")
        if msgdefs.is_block(sname, lay):
            yield from self._iter_blocks(topic, cid, sname, lay, batch_size, start_ns, end_ns)
            return
        pend_t, pend_b, pend_n = [], [], 0
        for t, b in self._bodies(cid, lay, self._chunks(cid, start_ns, end_ns)):
            m = _window(t, start_ns, end_ns)
            if m is not None:
                t, b = t[m], b[m]
            pend_t.append(t)
            pend_b.append(b)
            pend_n += len(t)
            if pend_n >= batch_size:
                yield self._finish_batch(msgtype, pend_t, pend_b, lay)
                pend_t, pend_b, pend_n = [], [], 0
        if pend_t:
            yield self._finish_batch(msgtype, pend_t, pend_b, lay)

    def _iter_blocks(self, topic, cid, sname, lay, batch_size, start_ns, end_ns):
        """iter_batches of a topic stored as sample blocks: about ``batch_size`` samples a batch
        (none empty: a time window may leave nothing of a chunk)."""
        # a block's log time is its first sample's: a chunk ending before start_ns by less than
        # the longest block may still hold samples in the window
        span = int(self._block_facts().get(topic, {}).get("max_block_span_ns", 99 * msgdefs.MAX_BLOCK_STEP))
        sample = msgdefs.sample_type(sname)
        pend: list = []
        pend_t: list = []
        pend_n = 0

        def batch():
            d = msgdefs.from_blocks(sample, pend, lay, base_ns=pend_t)
            m = _window(d["log_time"], start_ns, end_ns)
            return d if m is None else {k: v[m] for k, v in d.items()}

        for t, b in self._bodies(cid, lay, self._chunks(cid, start_ns, end_ns, span)):
            pend.append(b)
            pend_t.append(t)
            pend_n += int(self._checked_counts(b, lay, topic).sum()) if len(b) else 0
            if pend_n >= batch_size:
                d = batch()
                if len(d["log_time"]):
                    yield d
                pend, pend_t, pend_n = [], [], 0
        if pend:
            d = batch()
            if len(d["log_time"]):
                yield d

    def _chunks(self, cid, start_ns=None, end_ns=None, span=0) -> list:
        """The chunks that may hold messages of channel ``cid`` in the time window (a message's
        samples reaching up to ``span`` ns past its log time)."""
        return [ci for ci in self.chunk_indexes if self._chunk_has(ci, cid)
                and (start_ns is None or ci.message_end_time + span >= start_ns)
                and (end_ns is None or ci.message_start_time <= end_ns)]

    def _bodies(self, cid, lay, chunks):
        """(log times, bodies structured array) of channel ``cid`` in each of ``chunks``; the next
        chunks decompress in worker threads meanwhile."""
        with open(self.path, "rb") as f:
            for data in _prefetched(lambda ci: self._chunk_records(f, ci), chunks):
                t, b = self._decode_chunk(data, cid, lay)
                yield t, (self._bodies_to_array(b, lay) if isinstance(b, list) else b)

    def _bodies_to_array(self, bodies, lay):
        arr = np.empty(len(bodies), lay.dtype)
        if not len(bodies):
            return arr
        raw = arr.view(np.uint8).reshape(len(bodies), lay.size)
        for i, b in enumerate(bodies):
            if len(b) < 4 + lay.size:
                raise InputError(f"{self.path}: a message of {len(b)} bytes where its schema needs {4 + lay.size}: "
                                 "the file is corrupt; re-run the stage that wrote it")
            raw[i] = np.frombuffer(b[4:4 + lay.size], np.uint8)
        return arr

    @staticmethod
    def _finish_batch(msgtype, ts, bs, lay=None):
        t = np.concatenate(ts) if len(ts) > 1 else ts[0]
        d = msgdefs.decode_batch(msgtype, list(bs), lay)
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
        A linked topic (:meth:`linked_file`) is read from its file.
        """
        if not self._own(topic):
            return self.linked_file(topic).read(topic, start_ns, end_ns)
        if topic in self._derived():
            return self._derive(topic, self.read(self._derived()[topic]["from"], start_ns, end_ns))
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
        lay = self._layout(cid)
        if msgdefs.is_block(sname, lay):
            return msgdefs.from_blocks(msgdefs.sample_type(sname), [np.zeros(0, lay.dtype)], lay, base_ns=[])
        d = msgdefs.decode_batch(sname, np.zeros(0, lay.dtype), lay)
        d["log_time"] = np.zeros(0, np.int64)
        return d

    # -- one contiguous array per column (headmon.open's Arrow tables) -------------------------
    def read_columns(self, topic: str, start_ns=None, end_ns=None) -> dict:
        """A topic as one contiguous 1-D array per column, in the precision the file stores it:
        ``log_time`` (int64 ns), ``sample_index``, then each field component as ``export`` names
        its columns (``accel_x``; quaternions ``_w, _x, _y, _z``; ``int16[3]`` as ``_x, _y, _z``),
        and derived fields (``rpy_x/y/z`` of an Orientation, float64). Samples with
        ``start_ns <= time <= end_ns`` (either may be None); a window outside the file gives
        empty arrays of the same columns.

        A topic stored as sample blocks is copied once, block columns straight into the result
        arrays (allocated from the file's sample count; a window's are views of the part
        filled, the pages never written never becoming memory), without the
        float64 arrays and (N, 3) stacks of :meth:`read`; so each array can be handed to Arrow
        without another copy. Other layouts (format versions 1 and 2) go through :meth:`read`."""
        if not self._own(topic):
            return self.linked_file(topic).read_columns(topic, start_ns, end_ns)
        if topic in self._derived():
            ent = self._derived()[topic]
            cols = self.read_columns(ent["from"], start_ns, end_ns)
            for field, ks in ent["scale"].items():
                names = _component_names(field, len(ks))
                for name, k in zip(names, ks):
                    cols[name] = np.multiply(cols[name], np.float64(k))
            return cols
        cid, sname = self._channel_for(topic)
        lay = self._layout(cid)
        if lay is None:
            raise InputError(f"{self.path}: {topic} ({sname}) is not a fixed-layout message; use events()")
        if not msgdefs.is_block(sname, lay):
            return _split_columns(self.read(topic, start_ns, end_ns))
        return self._block_columns(topic, cid, sname, lay, start_ns, end_ns)

    def _block_columns(self, topic, cid, sname, lay, start_ns, end_ns) -> dict:
        """:meth:`read_columns` of a topic stored as sample blocks: each chunk's blocks
        (:meth:`_block_run`) copied column by column (:func:`_copy_block_run`) into arrays
        allocated for the file's sample count (in parts when it did not hold)."""
        width = msgdefs.field_dtype(lay.dtype, "dt_ns").shape[0]
        plan = _column_plan(lay)
        facts = self._block_facts().get(topic, {})
        span = int(facts.get("max_block_span_ns", 99 * msgdefs.MAX_BLOCK_STEP))
        # the file's sample count bounds any window too: the arrays are allocated for it but only
        # the pages written become memory, and the result is a view of what was filled
        cap = int(facts.get("samples", 0))
        out = {name: np.empty(cap, dt) for name, _c, dt in plan}
        parts: dict = {name: [] for name, _c, _dt in plan}   # only when the count did not hold
        k = 0
        for t0, b in self._bodies(cid, lay, self._chunks(cid, start_ns, end_ns, span)):
            run = self._block_run(t0, b, lay, topic, width, start_ns, end_ns)
            if run is None:
                continue
            into = k + run.n <= cap
            if not into and cap:   # more samples than the file's count said: go on in parts
                for name in out:
                    parts[name].append(out[name][:k])
                cap = 0
            _copy_block_run(run, plan, out, parts, k, into)
            if into:
                k += run.n
        return _finish_columns(out, parts, k, cap, sname)

    def _block_run(self, t0, b: np.ndarray, lay: msgdefs.Layout, topic: str, width: int, start_ns,
                   end_ns) -> _BlockRun | None:
        """The samples of one chunk's blocks ``b`` (log times ``t0``): their times and counters
        from the blocks' steps, which entries are samples, which of those are in the window;
        None when none is."""
        nb = len(b)
        if not nb:
            return None
        counts = self._checked_counts(b, lay, topic)
        full = bool((counts == width).all())
        valid = None if full else (np.arange(width) < counts[:, None]).reshape(-1)
        t = np.cumsum(msgdefs.field_view(b, "dt_ns"), axis=1, dtype=np.int64)
        t += np.asarray(t0, np.int64)[:, None]
        idx = np.cumsum(msgdefs.field_view(b, "d_sample_index"), axis=1, dtype=np.int64)
        idx += msgdefs.field_view(b, "sample_index").astype(np.int64)[:, None]
        idx &= msgdefs.MAX_BLOCK_STEP
        mask = _window(t.reshape(-1) if full else t.reshape(-1)[valid], start_ns, end_ns)
        if mask is not None and mask.all():
            mask = None
        n = int(counts.sum()) if mask is None else int(mask.sum())
        return _BlockRun(b, t, idx, full, valid, mask, n) if n else None

    def events(self, topic: str = "/events") -> list[dict]:
        """Messages of an Event topic as dicts: log_time, sample_index, kind, detail (parsed JSON)."""
        if not self.has_topic(topic):
            return []
        cid, sname = self._channel_for(topic)
        out = []
        with open(self.path, "rb") as f:
            for ci in self.chunk_indexes:
                if not self._chunk_has(ci, cid):
                    continue
                t, bodies = self._decode_chunk(self._chunk_records(f, ci), cid)
                for lt, body in zip(t, bodies):
                    m = msgdefs.decode_one(sname, body)
                    try:
                        detail = json.loads(m["detail"])
                    except ValueError:
                        detail = m["detail"]
                    out.append({"log_time": int(lt), "sample_index": m["sample_index"], "kind": m["kind"], "detail": detail})
        out.sort(key=lambda e: e["log_time"])
        return out


@dataclass
class _BlockRun:
    """The samples of one chunk's block messages (:meth:`StageFile._block_run`)."""

    b: np.ndarray               # (nb,) block bodies
    t: np.ndarray               # (nb, width) int64 sample times (past a block's count: not samples)
    idx: np.ndarray             # (nb, width) int64 sample counters, mod 2^32
    full: bool                  # every block holds `width` samples
    valid: np.ndarray | None    # (nb * width,) which entries are samples (None: all, when full)
    mask: np.ndarray | None     # which of those are in the time window (None: all)
    n: int                      # samples to copy (> 0)


def _column_plan(lay: msgdefs.Layout) -> list[tuple[str, str | None, np.dtype]]:
    """(result column, block column or None for the times and counters, its dtype) of a block
    layout's columns, as :meth:`StageFile.read_columns` names them."""
    plan: list[tuple[str, str | None, np.dtype]] = [("log_time", None, np.dtype(np.int64)),
                                                    ("sample_index", None, np.dtype(np.uint32))]
    for field, cols in msgdefs.block_field_groups(lay).items():
        if cols[0][0] is None:
            plan.append((field, cols[0][1], msgdefs.field_dtype(lay.dtype, cols[0][1]).base))
            continue
        names = [f"{field}_{s}" for s, _c in cols] if not cols[0][0].isdigit() else \
            _component_names(field, len(cols))
        plan += [(name, c, msgdefs.field_dtype(lay.dtype, c).base) for name, (_s, c) in zip(names, cols)]
    return plan


def _copy_block_run(run: _BlockRun, plan: list, out: dict, parts: dict, k: int, into: bool) -> None:
    """Copy each column of ``run`` into ``out`` at ``k`` (``into``: it fits; whole blocks
    straight through a (nb, width) view) or onto ``parts``."""
    for name, col, dt in plan:
        src = run.t if name == "log_time" else run.idx if name == "sample_index" else msgdefs.field_view(run.b, col)
        if into and run.full and run.mask is None:
            out[name][k:k + run.n].reshape(run.t.shape)[...] = src
            continue
        v = src.reshape(-1) if run.full else src.reshape(-1)[run.valid]
        if run.mask is not None:
            v = v[run.mask]
        if into:
            out[name][k:k + run.n] = v
        else:
            parts[name].append(np.asarray(v, dt))


def _finish_columns(out: dict, parts: dict, k: int, cap: int, sname: str) -> dict:
    """The columns read: the parts joined, or the ``k`` rows filled; in time order; an
    Orientation's rpy added (derived, msgdefs.DERIVED)."""
    if parts["log_time"]:
        out = {name: np.concatenate(parts[name]) for name in out}
    elif k < cap:
        out = {name: v[:k] for name, v in out.items()}
    t = out["log_time"]
    if len(t) > 1 and np.any(t[1:] < t[:-1]):   # chunks of other writers may interleave
        o = np.argsort(t, kind="stable")
        out = {name: v[o] for name, v in out.items()}
    if (msgdefs.short_name(msgdefs.sample_type(sname)) == "Orientation" and "rpy_x" not in out
            and all(f"orientation_{c}" in out for c in "wxyz")):   # rpy is derived (msgdefs.DERIVED)
        out.update(_rpy_columns(out))
    return out


def _component_names(field, n) -> list:
    """Column names of an ``n``-component field, as ``headmon export`` names them."""
    names = "wxyz" if n == 4 else "xyz" if n == 3 else [str(i) for i in range(n)]
    return [f"{field}_{c}" for c in names]


def _split_columns(d: dict) -> dict:
    """:meth:`StageFile.read`'s dict (vectors as (N, k)) -> one contiguous array per column."""
    out = {"log_time": d["log_time"]}
    for k, v in d.items():
        if k in ("log_time", "stamp"):
            continue
        if v.ndim == 1:
            out[k] = v
        else:
            for j, name in enumerate(_component_names(k, v.shape[1])):
                out[name] = np.ascontiguousarray(v[:, j])
    return out


def _rpy_columns(cols: dict, batch: int = 1 << 20) -> dict:
    """rpy_x, rpy_y, rpy_z (float64 rad: the thesis's roll, pitch, yaw) of the quaternion
    columns, computed a batch at a time (no (N, 4) float64 copy of a day's quaternions)."""
    from headmon.quat import to_rpy
    n = len(cols["log_time"])
    out = {f"rpy_{c}": np.empty(n, np.float64) for c in "xyz"}
    for i in range(0, n, batch):
        q = np.column_stack([cols[f"orientation_{c}"][i:i + batch] for c in "wxyz"]).astype(np.float64)
        r = to_rpy(q)
        for j, c in enumerate("xyz"):
            out[f"rpy_{c}"][i:i + batch] = r[:, j]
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


def _window(t, start_ns, end_ns):
    """The mask of times ``t`` within [start_ns, end_ns] (either may be None), or None for all."""
    if start_ns is None and end_ns is None:
        return None
    m = np.ones(len(t), bool)
    if start_ns is not None:
        m &= t >= start_ns
    if end_ns is not None:
        m &= t <= end_ns
    return m
