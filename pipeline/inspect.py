"""Summaries of headmon files (``headmon info``) and table exports (``headmon export``)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from headmon.errors import InputError
from headmon.jsonvalues import jsonable
from headmon.mcapio import MAGIC, StageFile, TableWriter, atomic_path, format_of, write_table


def _gaps(t_ns: np.ndarray, sample_index: np.ndarray | None, rate_hz: float | None) -> dict:
    """Gaps in a sample stream: from the device's sample counter when known, else time."""
    if sample_index is not None and len(sample_index) > 1:
        d = np.diff(sample_index.astype(np.int64))
        where = np.flatnonzero(d > 1)
        return {"count": int(len(where)), "missing_samples": int((d[where] - 1).sum()),
                "first": [{"after_sample_index": int(sample_index[i]), "missing": int(d[i] - 1),
                           "log_time": int(t_ns[i])} for i in where[:10]]}
    if rate_hz and len(t_ns) > 1:
        steps = np.diff(t_ns).astype(np.float64) * rate_hz / 1e9   # in sample periods
        where = np.flatnonzero(steps > 1.5)
        return {"count": int(len(where)), "missing_samples": int(np.round(steps[where] - 1).sum()), "first": []}
    return {"count": 0, "missing_samples": 0, "first": []}


def summarize(path) -> dict:
    """A JSON-able summary of any headmon file (MCAP, Parquet, JSON), or of a raw input of
    ``headmon ingest`` whose format offers one (:func:`_summarize_raw`)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a directory; give a file (MCAP, Parquet or JSON)")
    with open(path, "rb") as f:
        head = f.read(8)
    if head[:4] == b"PAR1":
        return _summarize_parquet(path)
    if head == MAGIC or path.suffix == ".mcap":
        return _summarize_mcap(path)
    if head[:1] in (b"{", b"["):
        try:
            data = json.loads(path.read_text())
        except ValueError as e:
            raise InputError(f"{path}: not valid JSON ({e})") from None
        return {"path": str(path), "kind": "json", "format": data.get("format") if isinstance(data, dict) else None,
                "keys": sorted(data)[:50] if isinstance(data, dict) else None}
    if path.stat().st_size == 0:
        raise InputError(f"{path}: empty file (0 bytes)")
    return _summarize_raw(path)


def _summarize_raw(path) -> dict:
    """A raw input of ``headmon ingest`` (any format of :mod:`headmon.ingest.formats`): its
    format's summary (device, times, sensors, rate), without reading every sample."""
    from headmon.ingest import formats
    try:
        form = formats.detect(path)
    except formats.UnrecognisedInput:
        raise InputError(f"{path}: byte 0: not a headmon file (expected MCAP, Parquet, JSON, or a raw input of "
                         f"headmon ingest: {', '.join(formats.names())})") from None
    s = form.summary(path) if form.summary is not None else None
    if s is None:
        raise InputError(f"{path}: {form.title} (--format {form.name}): a raw input, not a headmon file, and "
                         f"`info` has no summary of this format; ingest it: `headmon ingest {path} -o raw.mcap` "
                         f"(then `headmon info raw.mcap`)")
    s.setdefault("input_format", form.name)
    return s


def _summarize_sdlog(path) -> dict:
    """Header and block accounting of one device SD-card log file (read in chunks)."""
    from headmon.device import sdlog
    size = path.stat().st_size
    with open(path, "rb") as f:
        header = sdlog.LogHeader.unpack(f.read(sdlog.HEADER_SIZE), str(path))
        stats = sdlog.LogStats(bytes_in=size)
        first = last = None
        seq_first = seq_last = None
        offset = sdlog.HEADER_SIZE
        while True:
            buf = f.read(sdlog.BLOCK_SIZE * 8192)
            if not buf:
                break
            seq, fi, counts, _samples, stats = sdlog.decode_blocks(buf, offset, stats)
            if len(seq):
                first = int(fi[0]) if first is None else first
                last = int(fi[-1]) + int(counts[-1]) - 1
                seq_first = int(seq[0]) if seq_first is None else seq_first
                seq_last = int(seq[-1])
            offset += len(buf)
    d = header.descriptor
    rate = d.sample_rate_hz
    return {"path": str(path), "kind": "sdlog", "bytes": size, "format_version": header.format_version,
            "session_id": header.session_id, "file_index": header.file_index,
            "start_time_ns": header.start_time_ns, "device": d.to_dict(),
            "first_sample_index": first, "last_sample_index": last, "block_seq": [seq_first, seq_last],
            "duration_s": (last - first + 1) / rate if first is not None and last is not None else 0.0,
            "stats": stats.to_dict()}


def _summarize_serial(path, limit=64 << 20):
    """Frame accounting of a serial capture (first 64 MB), or None if no frame decodes."""
    from headmon.device import protocol
    with open(path, "rb") as f:
        data = f.read(limit)
    frames, stats = protocol.decode_stream(data)
    if not frames:
        return None
    idx, _raw = protocol.samples_from_frames(frames)
    names = {}
    for t, c in stats.by_type.items():
        try:
            names[protocol.PacketType(t).name] = c
        except ValueError:
            names[f"0x{t:02x}"] = c
    return {"path": str(path), "kind": "serial", "bytes": path.stat().st_size, "bytes_read": len(data),
            "samples": int(len(idx)), "first_sample_index": int(idx[0]) if len(idx) else None,
            "last_sample_index": int(idx[-1]) if len(idx) else None, "frames_by_type": names,
            "stats": {k: v for k, v in stats.to_dict().items() if k != "by_type"}}


def _summarize_mcap(path) -> dict:
    f = StageFile(path)
    topics = {}
    device = f.metadata.get("device", {})
    rate = device.get("sample_rate_hz")
    for topic, (schema, count) in f.topics.items():
        entry = {"schema": schema, "messages": count}
        from headmon.mcapio import msgdefs
        try:
            lay = msgdefs.layout(schema)
        except KeyError:
            lay = None
        try:
            if f.is_linked(topic):
                f.linked_file(topic)
        except InputError as e:   # a linked topic whose file is gone: the rest of the file still summarised
            entry["unreadable"] = str(e).split(": ", 1)[-1]
            topics[topic] = entry
            continue
        if lay is not None and count and "sample_index" in lay.api:
            t0 = t1 = None
            prev_idx = prev_t = None
            gap_count = missing = 0
            first: list[dict] = []
            for b in f.iter_batches(topic, batch_size=2_000_000):
                t, idx = b["log_time"], b["sample_index"].astype(np.int64)
                if prev_idx is not None:
                    idx = np.concatenate([[prev_idx], idx])
                    t = np.concatenate([[prev_t], t])
                g = _gaps(t, idx, rate)
                gap_count += g["count"]
                missing += g["missing_samples"]
                first += g["first"][: 10 - len(first)]
                t0 = int(t[0]) if t0 is None else t0
                t1 = int(t[-1])
                prev_idx, prev_t = int(idx[-1]), int(t[-1])
            entry.update({"start_ns": t0, "end_ns": t1,
                          "duration_s": (t1 - t0) / 1e9 if t0 is not None and t1 is not None else 0,
                          "gaps": {"count": gap_count, "missing_samples": missing, "first": first}})
            if count > 1 and t0 is not None and t1 is not None and t1 > t0:
                entry["rate_hz"] = round((count - 1) / ((t1 - t0) / 1e9), 3)
        topics[topic] = entry
    tr = f.time_range
    return {"path": str(path), "kind": "mcap", "bytes": f.size, "topics": topics,
            "start_ns": tr[0] if tr else None, "end_ns": tr[1] if tr else None,
            "duration_s": (tr[1] - tr[0]) / 1e9 if tr else 0.0,
            "metadata": f.metadata, "events": _event_counts(f)}


def _event_counts(f: StageFile) -> dict:
    counts: dict[str, int] = {}
    for e in f.events():
        counts[e["kind"]] = counts.get(e["kind"], 0) + 1
    return counts


def _summarize_parquet(path) -> dict:
    import pyarrow.parquet as pq
    try:
        pf = pq.ParquetFile(path)
    except Exception as e:
        raise InputError(f"{path}: unreadable Parquet file ({e})") from None
    md = pf.schema_arrow.metadata or {}
    meta = {}
    for k, v in md.items():
        k = k.decode()
        if k == "ARROW:schema":
            continue
        try:
            meta[k] = json.loads(v)
        except ValueError:
            meta[k] = v.decode(errors="replace")
    return {"path": str(path), "kind": "parquet", "rows": pf.metadata.num_rows,
            "columns": [f.name for f in pf.schema_arrow], "metadata": meta}


def _value(v, width=100):
    """One value for the text view, for people: floats to 6 significant digits, yes/no, "-"
    for nothing, lists joined with commas, a list of records as its count, a record as
    ``key value`` pairs; long text cut with an ellipsis (``--json`` has every value in full,
    as JSON)."""
    if isinstance(v, bool):
        text = "yes" if v else "no"
    elif v is None:
        text = "-"
    elif isinstance(v, float):
        text = f"{v:.6g}"
    elif isinstance(v, (list, tuple)):
        if not v:
            text = "none"
        elif all(isinstance(x, (dict, list, tuple)) for x in v):
            text = f"{len(v)} record(s) (headmon info --json lists them)"
        else:
            text = ", ".join(str(_value(x, width)) for x in v)
    elif isinstance(v, dict):
        text = ", ".join(f"{k} {_value(x, width)}" for k, x in v.items()) if v else "none"
    else:
        return v
    return text if len(text) <= width else text[:width - 1] + "…"


def format_summary(s: dict) -> str:
    """Human-readable text of :func:`summarize`'s result: a head line, then the lines of its
    kind (:data:`_SUMMARY_LINES`; a JSON file's otherwise)."""
    return "\n".join([_summary_head(s), *_SUMMARY_LINES.get(s["kind"], _json_lines)(s)])


def _summary_head(s: dict) -> str:
    """The path and what it is (a raw input: its format too)."""
    if s["kind"] == "raw":
        return f"{s['path']}  (raw input, --format {s['input_format']}: {s.get('title', '')})"
    return f"{s['path']}  ({s['kind']})"


def _mcap_lines(s: dict) -> list[str]:
    """A stage file: size and time, device, topics, link statistics, events, the fusion's
    self-check, the other metadata records."""
    lines = [f"  {s['bytes']:,} bytes, {s['duration_s']:.2f} s" +
             (f", from {np.datetime64(s['start_ns'], 'ns')} UTC" if s.get("start_ns") else "")]
    dev = s["metadata"].get("device")
    if dev:
        lines.append(f"  device {dev.get('device_id', '?')}  firmware {dev.get('firmware_version', '?')}  "
                     f"{_value(dev.get('sample_rate_hz', '?'))} Hz")
    lines.append("  topics:")
    lines += [_topic_line(t, e) for t, e in s["topics"].items()]
    ls = s["metadata"].get("link_stats")
    if ls:
        lines.append("  link/log statistics:")
        lines += [f"    {k}: {_value(v)}" for k, v in ls.items()]
    if s.get("events"):
        lines.append("  events: " + ", ".join(f"{k} {v}" for k, v in sorted(s["events"].items())))
    fusion = s["metadata"].get("fusion")
    if isinstance(fusion, dict):  # a fused file: its self-check (headmon.fuse.quality), or that it has none
        lines += _fusion_quality_lines(fusion)
    others = [k for k in s["metadata"] if k not in ("device", "link_stats")]
    if others:
        lines.append("  metadata: " + ", ".join(others))
    return lines


def _topic_line(t: str, e: dict) -> str:
    """One topic: messages, schema, rate, gaps, or why it is unreadable."""
    extra = ""
    if "rate_hz" in e:
        extra = f"  {e['rate_hz']} Hz"
    if e.get("gaps", {}).get("count"):
        extra += f"  gaps {e['gaps']['count']} ({e['gaps']['missing_samples']} samples missing)"
    if e.get("unreadable"):
        extra += f"  UNREADABLE: {e['unreadable']}"
    return f"    {t:<16} {e['messages']:>10,}  {e['schema']}{extra}"


def _fusion_quality_lines(fusion: dict) -> list[str]:
    """A fused file's self-check line (or that it has none) and its warnings."""
    from headmon.fuse.quality import quality_line

    q = fusion.get("quality")
    lines = [f"  {quality_line(q)}"]
    lines += [f"    warning: {w}" for w in ((q.get("warnings") or []) if isinstance(q, dict) else [])]
    return lines


def _sdlog_lines(s: dict) -> list[str]:
    """An SD-card log: header, device, samples and block accounting."""
    dev, st = s["device"], s["stats"]
    return [f"  SD-card log v{s['format_version']}, session {s['session_id']}, file {s['file_index']}, "
            f"{s['bytes']:,} bytes",
            f"  device {dev['device_id']}  firmware {dev['firmware_version']}  {dev['sample_rate_hz']} Hz",
            f"  samples {st['samples']:,} (index {s['first_sample_index']} .. {s['last_sample_index']}), "
            f"{s['duration_s']:.2f} s",
            f"  blocks {st['blocks']:,} good, {st['bad_blocks']} bad, {st['empty_blocks']} empty, "
            f"{st['truncated_bytes']} truncated bytes"]


def _serial_lines(s: dict) -> list[str]:
    """A serial capture: bytes read, frames by type, samples, decoder errors."""
    st = s["stats"]
    return [f"  serial capture, {s['bytes']:,} bytes" + (f" (first {s['bytes_read']:,} read)" if s["bytes_read"] < s["bytes"] else ""),
            f"  frames {st['frames']:,}: " + ", ".join(f"{k} {v}" for k, v in sorted(s["frames_by_type"].items())),
            f"  samples {s['samples']:,} (index {s['first_sample_index']} .. {s['last_sample_index']})",
            f"  skipped {st['skipped_bytes']:,} bytes in {st['resyncs']} resyncs; CRC errors {st['crc_errors']}, "
            f"length errors {st['length_errors']}, unknown types {st['unknown_type']}"]


def _parquet_lines(s: dict) -> list[str]:
    """A Parquet table: rows and columns."""
    return [f"  {s['rows']:,} rows; columns: {', '.join(s['columns'])}"]


def _raw_lines(s: dict) -> list[str]:
    """A raw input of another format: its summary's fields, in order."""
    return [f"  {k}: {_value(v)}" for k, v in s.items() if k not in ("path", "kind", "input_format", "title")]


def _json_lines(s: dict) -> list[str]:
    """A JSON file: its format and keys."""
    return [f"  format {s.get('format')}; keys: {', '.join(s.get('keys') or [])}"]


# summarize()'s "kind" -> the lines format_summary writes after the head line
_SUMMARY_LINES: dict[str, Callable[[dict], list[str]]] = {
    "mcap": _mcap_lines, "sdlog": _sdlog_lines, "serial": _serial_lines, "parquet": _parquet_lines, "raw": _raw_lines}


# --- export ------------------------------------------------------------------------------------

def _flatten(batch: dict) -> dict:
    cols = {"log_time_ns": batch["log_time"]}
    for k, v in batch.items():
        if k in ("log_time", "stamp"):
            continue
        if v.ndim == 1:
            cols[k] = v
        else:
            names = "wxyz" if v.shape[1] == 4 else ("xyz" if v.shape[1] == 3 else [str(i) for i in range(v.shape[1])])
            for i, c in enumerate(names):
                cols[f"{k}_{c}"] = v[:, i]
    return cols


UNITS = {"accel": "m/s^2", "gyro": "rad/s", "mag": "uT", "rpy": "rad", "gyro_bias": "rad/s", "log_time_ns": "ns",
         "speed": "m/s", "speed_variance": "(m/s)^2", "track_position": "m", "forward_accel": "m/s^2"}


def table_to_csv(src, out, batch_rows: int = 65536) -> dict:
    """One of our Parquet tables (laps, activities, stats, an export) -> CSV with the units of
    the schema metadata (``units``: a JSON object column -> unit) in the header, ``name (unit)``
    as the CSV import reads them. Streamed by row groups (memory flat in the table's length)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq
    try:
        pf = pq.ParquetFile(src)
    except (pa.ArrowException, OSError) as e:
        raise InputError(f"{src}: not a readable Parquet table ({str(e).splitlines()[0][:120]})") from None
    meta = pf.schema_arrow.metadata or {}
    try:
        units = json.loads(meta.get(b"units", b"{}"))
    except ValueError:
        units = {}
    if not isinstance(units, dict):
        units = {}
    names = pf.schema_arrow.names
    header = [f"{c} ({units[c]})" if units.get(c) not in (None, "", "1") else c for c in names]
    rows = 0
    with atomic_path(out) as tmp:
        with open(tmp, "wb") as fh:
            w = None
            for batch in pf.iter_batches(batch_size=batch_rows):
                cols = []
                for c in batch.columns:   # nested (list/struct) values as JSON text, dictionaries as strings
                    if pa.types.is_list(c.type) or pa.types.is_struct(c.type) or pa.types.is_large_list(c.type):
                        c = pa.array([None if v is None else json.dumps(v) for v in c.to_pylist()], pa.string())
                    elif pa.types.is_dictionary(c.type):
                        c = c.cast(c.type.value_type)
                    cols.append(c)
                b = pa.record_batch(cols, names=header)
                if w is None:
                    w = pacsv.CSVWriter(fh, b.schema)
                w.write_batch(b)
                rows += b.num_rows
            if w is None:   # no rows: the header alone
                fh.write((",".join(header) + "\n").encode())
            else:
                w.close()
    return {"topic": None, "table": str(src), "rows": rows, "output": str(out), "units": units}


def export_mcap(path, out, topic: str | None = None) -> dict:
    """An MCAP stage file (any format version) -> an MCAP with one message per sample (every
    topic, or ``topic``), its metadata records copied: for Foxglove's Plot panel, which plots a
    value per message (stage files keep 100 samples a message, README Formats). Topics linked
    to or derived from another are written out as stored topics, so the copy stands alone."""
    from headmon.mcapio import msgdefs
    from headmon.mcapio import StageWriter
    f = StageFile(path)
    topics = f.topics
    if topic is not None and topic not in topics:
        raise InputError(f"{path}: no topic {topic} (topics: {', '.join(topics) or 'none'})")
    samples = 0
    with StageWriter(out, command=f"headmon export {path}", inputs=[path], blocks=False) as w:
        for name, (schema, _count) in topics.items():
            if topic is not None and name != topic:
                continue
            msgtype = msgdefs.short_name(schema)
            if msgtype == "Event":
                evs = f.events(name)
                w.write_events(name, [e["log_time"] for e in evs], [e["sample_index"] for e in evs],
                               [e["kind"] for e in evs], [e["detail"] for e in evs])
                continue
            try:
                api = set(msgdefs.fixed_layout(msgtype).api) | set(msgdefs.DERIVED.get(msgtype, {}))
            except KeyError:
                raise InputError(f"{path}: topic {name} has schema {schema}, not a headmon message; export it "
                                 "to Parquet or CSV instead") from None
            for b in f.iter_batches(name, batch_size=1_000_000):
                w.write(name, msgtype, b["log_time"], **{k: v for k, v in b.items() if k in api and k != "stamp"})
                samples += len(b["log_time"])
        for name, data in f.metadata.items():
            if name not in ("provenance", "format"):
                w.add_metadata(name, data)
    return {"topic": topic, "rows": samples, "unit": "samples", "output": str(out),
            "table": "every topic" if topic is None else None}


def export(path, out, topic: str | None = None, fmt: str | None = None) -> dict:
    """Write one topic of an MCAP as Parquet or CSV (one row per sample), or one of our
    Parquet tables as CSV (:func:`table_to_csv`), or an MCAP as an MCAP of a message per sample
    (:func:`export_mcap`). Returns a summary.

    The CSV of an MCAP topic starts with a ``# headmon {...}`` comment holding the recording's
    ``device`` metadata (device id, rate, start time, descriptor), so that ``headmon ingest``
    of the CSV gives the recording back as it was."""
    from headmon.mcapio.tables import is_parquet
    out = Path(out)
    fmt = fmt or format_of(out) or out.suffix.lstrip(".").lower()
    if is_parquet(path):
        return _export_table(path, out, topic, fmt)
    if fmt == "mcap":
        return export_mcap(path, out, topic)
    f = StageFile(path)
    topic = _export_topic(f, path, topic)
    if fmt not in ("parquet", "csv"):
        raise InputError(f"{out}: unknown export format {fmt!r}; use a .parquet, .csv or .mcap output (or --format)")
    with atomic_path(out) as tmp:
        if topic in f.topics and f.topics[topic][0].endswith("/Event"):
            rows = _export_events(f, path, topic, tmp, fmt)
        elif fmt == "parquet":
            rows = _export_samples_parquet(f, path, topic, tmp)
        else:
            rows = _export_samples_csv(f, topic, tmp)
    return {"topic": topic, "rows": rows, "output": str(out)}


def _export_table(path, out: Path, topic: str | None, fmt: str) -> dict:
    """One of our Parquet tables: to CSV only, whole (:func:`table_to_csv`)."""
    if fmt != "csv":
        raise InputError(f"{path}: a Parquet table exports to CSV only; name the output "
                         f"{out.with_suffix('.csv').name}")
    if topic is not None:
        raise InputError(f"{path}: --topic applies to an MCAP; a Parquet table is exported whole")
    return table_to_csv(path, out)


def _export_topic(f: StageFile, path, topic: str | None) -> str:
    """The topic to export: ``topic``, else /imu, else the file's first."""
    if topic is not None:
        return topic
    topics = list(f.topics)
    if "/imu" in topics:
        return "/imu"
    if topics:
        return topics[0]
    raise InputError(f"{path}: no topics to export")


def _export_events(f: StageFile, path, topic: str, tmp: Path, fmt: str) -> int:
    """An Event topic as a table (details as JSON text) in ``tmp``; its row count."""
    import pyarrow as pa
    evs = f.events(topic)
    table = pa.table({"log_time_ns": [e["log_time"] for e in evs], "sample_index": [e["sample_index"] for e in evs],
                      "kind": [e["kind"] for e in evs], "detail": [json.dumps(e["detail"]) for e in evs]})
    if fmt == "parquet":
        write_table(tmp, {k: table[k] for k in table.column_names}, {"log_time_ns": "ns"},
                    {"topic": topic, "source": str(path)}, atomic=False)
    else:
        import pyarrow.csv as pacsv
        pacsv.write_csv(table, tmp)
    return table.num_rows


def _sample_columns(b: dict) -> tuple[dict, dict]:
    """(columns, their units) of a batch of samples (:func:`_flatten`, :data:`UNITS`)."""
    cols = _flatten(b)
    return cols, {c: UNITS.get(c.rsplit("_", 1)[0], UNITS.get(c, "")) for c in cols}


def _export_samples_parquet(f: StageFile, path, topic: str, tmp: Path) -> int:
    """A sample topic as a Parquet table in ``tmp``, batch by batch (an empty file when it has
    none); its row count."""
    rows = 0
    writer = None
    for b in f.iter_batches(topic, batch_size=1_000_000):
        cols, units = _sample_columns(b)
        if writer is None:
            writer = TableWriter(tmp, units, {"topic": topic, "source": str(path)})
        writer.write(cols)
        rows += len(cols["log_time_ns"])
    if writer is None:
        open(tmp, "w").close()
    else:
        writer.close()
    return rows


def _export_samples_csv(f: StageFile, topic: str, tmp: Path) -> int:
    """A sample topic as CSV in ``tmp``: a ``# headmon {...}`` line with the device metadata,
    the header with units, then the rows batch by batch (an empty file when it has none);
    its row count."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    rows = 0
    csvf = None
    w: Any = None   # pyarrow.csv.CSVWriter
    for b in f.iter_batches(topic, batch_size=1_000_000):
        cols, units = _sample_columns(b)
        batch = pa.record_batch([pa.array(v) for v in cols.values()],
                                names=[f"{c} ({units[c]})" if units[c] else c for c in cols])
        if csvf is None:
            csvf = open(tmp, "wb")
            facts: dict[str, Any] = {"format": "headmon-export", "topic": topic,
                                     "device": f.metadata.get("device") if isinstance(f.metadata.get("device"), dict) else {}}
            csvf.write(("# headmon " + json.dumps(jsonable(facts), separators=(",", ":")) + "\n").encode())
            csvf.write((",".join(batch.schema.names) + "\n").encode())   # Arrow would quote it
            # Arrow's writer, not csv.writer row by row (a day is 8.64 M rows); floats in
            # their shortest round-trip form, as Python's repr
            w = pacsv.CSVWriter(csvf, batch.schema, write_options=pacsv.WriteOptions(
                include_header=False, quoting_style="needed"))
        w.write_batch(batch)
        rows += len(cols["log_time_ns"])
    if csvf is None:
        open(tmp, "w").close()
    else:
        w.close()
        csvf.close()
    return rows
