"""headmon.ingest: device recordings, link captures, a live port and CSV exports -> raw.mcap.

>>> from headmon.ingest import ingest, IngestParams
>>> result = ingest(["sess/sd/"], "raw.mcap", IngestParams(strict=False))   # an IngestResult
>>> result.samples, result.link_stats["sequence_gaps"]

Modules (one concept each):

- :mod:`~headmon.ingest.core`: format detection, :func:`ingest`, the device stream
  (tracker -> sample times -> nominal SI -> StageWriter), metadata;
- :mod:`~headmon.ingest.accounting`: :class:`SequenceTracker` (unwrap, reorder window,
  duplicates, gaps never filled) and the bounded :class:`EventLog`;
- :mod:`~headmon.ingest.sdcard`: SD log files, folders, card images and block devices;
- :mod:`~headmon.ingest.serialcap`: the packet stream (capture files and live bytes);
- :mod:`~headmon.ingest.csvin`: x-io style CSV exports (units in column names);
- :mod:`~headmon.ingest.device_session`: one device on a serial port (handshake, stream,
  stop, reconnect), run by ``ingest --port`` and ``live``;
- :mod:`~headmon.ingest.livecap`: recording a live serial port;
- :mod:`~headmon.ingest.emulator`: a pty-backed fake device for tests
  (``python -m headmon.ingest.emulator`` runs one and prints its port).
"""
from headmon.ingest.accounting import EventLog, SequenceTracker, gap_summary, sample_times_ns
from headmon.ingest.core import FORMATS, IngestParams, IngestResult, detect_format, ingest, parse_time

__all__ = ["ingest", "IngestParams", "IngestResult", "detect_format", "parse_time", "FORMATS", "SequenceTracker", "EventLog",
           "sample_times_ns", "gap_summary"]
