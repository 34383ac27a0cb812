"""Live capture from a serial port (``headmon ingest --port DEV``).

The device session (:class:`headmon.ingest.device_session.DeviceSession`, the one ``headmon
live`` runs too) opens the port, does the handshake (GET_INFO, TIME_SYNC), streams until
``duration_s`` passes or ``should_stop()`` turns true (the CLI sets it on Ctrl-C and
SIGTERM), sends STOP_TRANSMIT and reads the frames still in flight. This module records what
it reads: every ``batch_s`` the samples go through :class:`headmon.ingest.core.DeviceStream`,
the same accounting as a capture file. The MCAP is finalised in every case; a device that
vanishes (unplugged: the read fails) ends the capture with what was received and says so in
:attr:`CaptureResult.message`.

Time stamps: sample index ``i`` is at ``start_time_ns + i / rate``, anchored by
:meth:`~headmon.ingest.device_session.Connection.anchor` (the TIME_SYNC round trip's
midpoint, else the host clock at the first SAMPLES packet) unless ``params.start_time_ns``
is given.
"""
from __future__ import annotations

import contextlib
import itertools
import time
from dataclasses import dataclass, field

import numpy as np

from headmon.errors import CorruptInput
from headmon.ingest.accounting import EventLog
from headmon.ingest.core import (DeviceStream, IngestParams, _device_meta, _link_events, _Report, _serial_stats,
                                 mount_rotation, write_events_and_device)
from headmon.ingest.device_session import Connection, DeviceSession


@dataclass
class CaptureResult:
    samples: int = 0
    reason: str = ""              # "duration", "stopped", "unplugged"
    message: str = ""
    duration_s: float = 0.0
    stop_sent: bool = False
    stop_acked: bool = False
    start_retries: int = 0        # START_TRANSMIT repeated because the device did not answer
    link_stats: dict = field(default_factory=dict)
    device: dict = field(default_factory=dict)


def capture(port: str, output, baud: int = 115200, duration_s: float | None = None,
            params: IngestParams = IngestParams(), should_stop=lambda: False, command: str | None = None,
            open_timeout_s: float = 2.0, info_timeout_s: float = 1.0, drain_timeout_s: float = 2.0,
            batch_s: float = 0.5, retry_s: float = 1.0) -> CaptureResult:
    """Record a live device into the MCAP ``output`` (see the module docstring)."""
    from headmon.mcapio import StageWriter, provenance

    mount = mount_rotation(params)   # read once, before the port is opened
    session = DeviceSession(port, baud, should_stop=should_stop, duration_s=duration_s,
                            open_timeout_s=open_timeout_s, info_timeout_s=info_timeout_s, retry_s=retry_s,
                            drain_timeout_s=drain_timeout_s)
    events = EventLog(params.max_events_per_kind)
    res = CaptureResult()
    reads = session.reads()
    first = next(reads)         # opens the port: InputError, and no file, if it never appears
    with contextlib.closing(reads), StageWriter(output, command=command) as w:
        stream = DeviceStream(w, params, events, mount=mount)
        rec = _Recorder(stream, events, params, port)
        last_flush = time.monotonic()
        for r in itertools.chain([first], reads):
            if r.kind == "connected":
                rec.conn = r.conn
            elif r.kind == "data" and len(r.index):
                rec.pend_idx.append(r.index)
                rec.pend_raw.append(r.raw)
            if time.monotonic() - last_flush >= batch_s:
                rec.flush()
                last_flush = time.monotonic()
        rec.flush()
        conn = session.connection
        assert conn is not None, "the first read opened the port: a session has a connection from then on"
        _link_events(conn.reader, events, stream, port, final=True)
        stream.close()
        res.reason, res.message = session.reason, session.message
        res.stop_sent, res.stop_acked, res.start_retries = conn.stop_sent, conn.stop_acked, session.start_retries
        res.duration_s = time.monotonic() - session.t_start
        ls = _serial_stats([conn.reader], [port], stream)
        ls["source_format"] = "live"
        ls["capture"] = {"port": port, "baud": baud, "end_reason": res.reason, "duration_s": round(res.duration_s, 3),
                         "stop_sent": res.stop_sent, "stop_acked": res.stop_acked,
                         "start_retries": res.start_retries}
        report = _Report(format="live", link_stats=ls,
                         device=_device_meta(stream.descriptor, rec.desc_src, stream.start_time_ns,
                                             rec.start_src or "none (no samples)", end_time_ns=stream.last_t))
        write_events_and_device(w, events, report, params, mount)   # as every file source ends
        res.samples = stream.written
        res.link_stats, res.device = report.link_stats, report.device
        w.add_metadata("source", {"format": "live", "port": port, "baud": baud, "files": [],
                                  "bytes": conn.reader.dec.stats.bytes_in})
        w.add_metadata("provenance", provenance(command, ()))
    if not res.message:
        res.message = {"duration": f"recorded {duration_s} s", "stopped": "stopped on request"}.get(res.reason, "")
    if params.strict and conn.reader.dec.stats.corrupt:
        raise CorruptInput(port, conn.reader.dec.stats.first_problem_offset,
                           f"corrupt bytes on the link (the capture was written to {output} anyway)")
    return res


class _Recorder:
    """The samples read so far, handed to the DeviceStream per batch once the descriptor and
    the time anchor are known (they are fixed by the first sample written)."""

    def __init__(self, stream: DeviceStream, events: EventLog, params: IngestParams, port: str):
        self.stream, self.events, self.params, self.port = stream, events, params, port
        self.conn: Connection | None = None
        self.pend_idx: list[np.ndarray] = []
        self.pend_raw: list[np.ndarray] = []
        self.desc_src = "assumed default (no DEVICE_INFO reply)"
        self.start_src: str | None = None

    def _connection(self) -> Connection:
        """The connection the samples pending came on (a "connected" read comes before any data)."""
        assert self.conn is not None, "samples are read only on a connection"
        return self.conn

    def _anchor(self, conn: Connection) -> tuple[int, str]:
        """The connection's time anchor; called once it has one (a TIME_SYNC reply, or the samples
        pending: their arrival set ``first_arrival``)."""
        t0, src = conn.anchor(self.stream.rate_mhz)
        assert t0 is not None and src is not None, "anchored only after a TIME_SYNC reply or a frame with samples"
        return t0, src

    def apply_info(self) -> None:
        """Descriptor and start time, as long as no sample has been written."""
        st = self.stream
        if st._locked:
            return
        conn = self._connection()
        if conn.reader.descriptor is not None:
            st.descriptor = conn.reader.descriptor
            self.desc_src = "DEVICE_INFO reply"
        if self.params.start_time_ns is not None:
            st.start_time_ns, self.start_src = self.params.start_time_ns, "--start-time"
        elif conn.first_sync is not None:
            st.start_time_ns, self.start_src = self._anchor(conn)

    def flush(self) -> None:
        """Hand the samples read since the last flush to the stream (descriptor and anchor first)."""
        if not self.pend_idx:
            return
        self.apply_info()
        conn = self._connection()
        if self.start_src is None:   # no TIME_SYNC_REPLY: anchor on the host clock at the first arrival
            self.stream.start_time_ns, self.start_src = self._anchor(conn)
        self.stream.push(np.concatenate(self.pend_idx), np.concatenate(self.pend_raw))
        self.pend_idx.clear()
        self.pend_raw.clear()
        _link_events(conn.reader, self.events, self.stream, self.port)
