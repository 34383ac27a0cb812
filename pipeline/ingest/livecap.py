"""Live capture from a serial port (``headmon ingest --port DEV``).

Sequence (``schemas/device-protocol.md``): open the port (retrying for ``open_timeout_s``,
so a pty or USB device that appears a moment late is found), send GET_INFO and TIME_SYNC and
wait up to ``info_timeout_s`` for DEVICE_INFO and TIME_SYNC_REPLY, send START_TRANSMIT, record
until ``duration_s`` passes or ``should_stop()`` turns true (the CLI sets it on Ctrl-C and
SIGTERM; START_TRANSMIT, GET_INFO and TIME_SYNC are repeated every ``retry_s`` while
the device neither acknowledges nor streams, for a device still booting), send STOP_TRANSMIT and keep reading until its ACK (the frames still in flight) or
``drain_timeout_s``. The MCAP is finalised in every case, through the same accounting as a
capture file; a device that vanishes (unplugged: the read fails) ends the capture with what
was received and says so in :attr:`CaptureResult.message`.

Time stamps: sample index ``i`` is at ``start_time_ns + i / rate`` where
``start_time_ns = host_time_at_reply - index_in_reply / rate``, the host time taken as the
midpoint of the TIME_SYNC round trip. Without a reply, the host clock when the first
SAMPLES packet arrives anchors the newest sample of that packet.
"""
from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field

import numpy as np

from headmon.errors import CorruptInput, InputError
from headmon.ingest.accounting import EventLog, sample_times_ns
from headmon.ingest.core import (DeviceStream, IngestParams, _device_meta, _link_events, _serial_stats,
                                 device_identity)
from headmon.ingest.serialcap import LinkReader
from headmon.protocol import PacketType, encode_packet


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


def open_port(port: str, baud: int, open_timeout_s: float = 2.0):
    """A pyserial port, retrying until ``open_timeout_s`` (InputError after that)."""
    import serial
    deadline = time.monotonic() + open_timeout_s
    while True:
        try:
            return serial.Serial(port, baudrate=baud, timeout=0.05, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as e:
            if time.monotonic() >= deadline:
                raise InputError(f"{port}: cannot open the serial port ({e}); check that the device is "
                                 f"plugged in and the path (e.g. /dev/ttyUSB0) is right") from None
            time.sleep(0.1)


class _Link:
    """The port plus the host's packet sequence counter."""

    def __init__(self, ser):
        self.ser = ser
        self.seq = 0

    def send(self, ptype, payload=b"") -> int:
        seq = self.seq
        self.ser.write(encode_packet(ptype, payload, seq))
        self.ser.flush()
        self.seq = (self.seq + 1) & 0xFFFF
        return seq

    def read(self) -> bytes:
        n = self.ser.in_waiting
        return self.ser.read(n if n else 1)


def capture(port: str, output, baud: int = 115200, duration_s: float | None = None,
            params: IngestParams = IngestParams(), should_stop=lambda: False, command: str | None = None,
            open_timeout_s: float = 2.0, info_timeout_s: float = 1.0, drain_timeout_s: float = 2.0,
            batch_s: float = 0.5, retry_s: float = 1.0, on_status=None, on_batch=None) -> CaptureResult:
    """Record a live device into the MCAP ``output`` (see module docstring).

    ``on_status(samples_written, reader)`` is called every ``batch_s``; ``on_batch(t_ns,
    sample_index, accel, gyro, mag, raw)`` with every batch as it is written (ordered,
    de-duplicated, nominal SI: what ``headmon live`` forwards to a viewer).
    """
    import serial
    from headmon.mcapio import StageWriter, provenance
    ser = open_port(port, baud, open_timeout_s)
    link = _Link(ser)
    reader = LinkReader(port, strict=False)
    events = EventLog(params.max_events_per_kind)
    res = CaptureResult()
    lost = (serial.SerialException, OSError)
    t_start = time.monotonic()
    with StageWriter(output, command=command) as w:
        stream = DeviceStream(w, params, events, tap=on_batch)
        pend_idx, pend_raw = [], []
        start_src = None
        desc_src = "assumed default (no DEVICE_INFO reply)"
        first_arrival = None
        first_sync = None   # (host time echoed, device index, host time of arrival) of the first reply

        def take(data):
            nonlocal first_arrival, first_sync
            idx, raw = reader.feed(data)
            if first_sync is None and reader.time_sync is not None:
                first_sync = (*reader.time_sync, time.time_ns())
            if len(idx):
                if first_arrival is None:
                    first_arrival = (time.time_ns(), int(idx[-1]))
                pend_idx.append(idx)
                pend_raw.append(raw)

        def apply_info():
            """Descriptor and start time, as long as no sample has been written."""
            nonlocal desc_src, start_src
            if stream._locked:
                return
            if reader.descriptor is not None:
                stream.descriptor = reader.descriptor
                desc_src = "DEVICE_INFO reply"
            if params.start_time_ns is not None:
                stream.start_time_ns, start_src = params.start_time_ns, "--start-time"
            elif first_sync is not None:
                host, at, recv = first_sync
                mid = (host + recv) // 2          # the device read its counter about half-way
                stream.start_time_ns = mid - int(sample_times_ns(np.array([at]), 0, stream.rate_mhz)[0])
                start_src = "TIME_SYNC round trip (midpoint)"

        def flush():
            nonlocal start_src
            if not pend_idx:
                return
            apply_info()
            if start_src is None:   # no TIME_SYNC_REPLY: anchor on the host clock at first arrival
                host, at = first_arrival
                stream.start_time_ns = host - int(sample_times_ns(np.array([at]), 0, stream.rate_mhz)[0])
                start_src = "host clock at the first SAMPLES packet (no TIME_SYNC_REPLY)"
            stream.push(np.concatenate(pend_idx), np.concatenate(pend_raw))
            pend_idx.clear()
            pend_raw.clear()
            _link_events(reader, events, stream, port)

        def hello():
            if reader.descriptor is None:
                link.send(PacketType.GET_INFO)
            if first_sync is None:
                link.send(PacketType.TIME_SYNC, struct.pack("<q", time.time_ns()))

        try:
            # 1. who are you, what time is it
            hello()
            deadline = time.monotonic() + info_timeout_s
            while time.monotonic() < deadline and (reader.descriptor is None or first_sync is None):
                if should_stop():
                    break
                take(link.read())
            apply_info()
            # 2. stream until told to stop; a device that is still booting (QEMU, a USB
            #    adapter that enumerated first) missed the commands: repeat them until it answers
            start_seq = None
            if not should_stop():
                start_seq = link.send(PacketType.START_TRANSMIT)
            t_loop = time.monotonic()
            last_flush = last_start = t_loop
            res.reason = "stopped"
            while not should_stop():
                now = time.monotonic()
                if duration_s is not None and now - t_loop >= duration_s:
                    res.reason = "duration"
                    break
                take(link.read())
                if (start_seq is not None and reader.samples == 0 and now - last_start >= retry_s
                        and (int(PacketType.START_TRANSMIT), start_seq) not in reader.acks):
                    hello()
                    start_seq = link.send(PacketType.START_TRANSMIT)
                    last_start = now
                    res.start_retries += 1
                if now - last_flush >= batch_s:
                    flush()
                    last_flush = time.monotonic()
                    if on_status:
                        on_status(stream.written, reader)
            # 3. stop, and read what is still in flight
            stop_seq = link.send(PacketType.STOP_TRANSMIT)
            res.stop_sent = True
            deadline = time.monotonic() + drain_timeout_s
            while time.monotonic() < deadline:
                take(link.read())
                if (int(PacketType.STOP_TRANSMIT), stop_seq) in reader.acks:
                    res.stop_acked = True
                    take(link.read())
                    break
        except lost as e:
            res.reason = "unplugged"
            res.message = (f"{port}: the device vanished after {time.monotonic() - t_start:.1f} s ({e}); "
                           f"kept the samples received up to then")
        finally:
            try:
                ser.close()
            except Exception:
                pass
        idx, raw = reader.finish()
        if len(idx):
            if first_arrival is None:
                first_arrival = (time.time_ns(), int(idx[-1]))
            pend_idx.append(idx)
            pend_raw.append(raw)
        flush()
        _link_events(reader, events, stream, port, final=True)
        stream.close()
        res.duration_s = time.monotonic() - t_start
        ls = _serial_stats([reader], [port], stream)
        ls["source_format"] = "live"
        ls["capture"] = {"port": port, "baud": baud, "end_reason": res.reason, "duration_s": round(res.duration_s, 3),
                         "stop_sent": res.stop_sent, "stop_acked": res.stop_acked,
                         "start_retries": res.start_retries}
        ls["events_by_kind"] = dict(sorted(events.counts.items()))
        events.finalise(stream.last_t or stream.start_time_ns)
        t, idx, kinds, details = events.sorted_arrays()
        w.write_events("/events", t, idx, kinds, details)
        res.samples = stream.written
        res.link_stats = ls
        res.device = device_identity(_device_meta(stream.descriptor, desc_src, stream.start_time_ns,
                                                  start_src or "none (no samples)", end_time_ns=stream.last_t), params)
        w.add_metadata("device", res.device)
        w.add_metadata("link_stats", ls)
        w.add_metadata("source", {"format": "live", "port": port, "baud": baud, "files": [],
                                  "bytes": reader.dec.stats.bytes_in})
        w.add_metadata("provenance", provenance(command, ()))
    if not res.message:
        res.message = {"duration": f"recorded {duration_s} s", "stopped": "stopped on request"}.get(res.reason, "")
    if params.strict and reader.dec.stats.corrupt:
        raise CorruptInput(port, reader.dec.stats.first_problem_offset,
                           f"corrupt bytes on the link (the capture was written to {output} anyway)")
    return res
