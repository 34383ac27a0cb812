"""One device on a serial port: connect, handshake, stream, stop, reconnect on unplug.

The session both ``headmon ingest --port`` (:mod:`headmon.ingest.livecap`) and ``headmon
live`` (:mod:`headmon.live.session`) run. Sequence per connection
(``schemas/device-protocol.md``):

1. open the port (the first time retrying for ``open_timeout_s``, so a pty or USB device
   that appears a moment late is found);
2. GET_INFO and TIME_SYNC (and the caller's ``commands``, e.g. COMPUTE_ORIENTATION), then
   read for up to ``info_timeout_s`` until DEVICE_INFO and TIME_SYNC_REPLY came;
3. START_TRANSMIT, and read until ``should_stop()`` turns true or ``duration_s`` passes
   (counted from the session's first START_TRANSMIT); while the device neither
   acknowledges nor streams, GET_INFO/TIME_SYNC/START_TRANSMIT are repeated every
   ``retry_s`` (a device still booting, QEMU, a USB adapter that enumerated first);
4. STOP_TRANSMIT, and read the frames still in flight until its ACK or ``drain_timeout_s``.

A failed read (the device was unplugged) ends the connection. With ``reconnect`` the port is
reopened with exponential back-off (``reconnect_min_s`` doubling to ``reconnect_max_s``) until
it comes back, ``should_stop()``, ``duration_s`` or ``reconnect_timeout_s`` without a device;
without it the session ends (``reason == "unplugged"``, :attr:`message` says so).

The session decodes (:class:`headmon.ingest.serialcap.LinkReader`, or the caller's subclass)
and hands every read to the caller as a :class:`Read` from :meth:`DeviceSession.reads`; what
to do with the samples (record, fuse, show) is the caller's. Link statistics are the
readers' (one per connection, :attr:`DeviceSession.readers`).

Time stamps: :meth:`Connection.anchor` gives the host time of sample index 0: the TIME_SYNC
reply's index at the midpoint of its round trip, or without a reply the host clock when the
first SAMPLES packet arrived, taken for the newest sample of that packet.
"""
from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field

import numpy as np

from headmon.errors import ConfigError, InputError
from headmon.ingest.accounting import sample_times_ns
from headmon.ingest.serialcap import LinkReader
from headmon.device.protocol import PacketType, encode_packet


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


def check_baud(baud) -> None:
    """ConfigError naming --baud unless ``baud`` is a positive whole number (pyserial's own
    refusal would surface only after the port-open retries, as "cannot open the port")."""
    if isinstance(baud, bool) or not isinstance(baud, int) or baud < 1:
        raise ConfigError(f"--baud must be a positive whole number of bit/s (got {baud!r}); the device's "
                          "default is 115200")


class Connection:
    """One open port: the byte stream's reader, the host's packet sequence counter and what the
    device told about itself on this connection."""

    def __init__(self, ser, reader: LinkReader, number: int):
        self.ser = ser
        self.reader = reader
        self.number = number          # 1 for the first connection of the session
        self.seq = 0
        self.opened_ns = time.time_ns()
        self.first_sync: tuple[int, int, int] | None = None   # (host time echoed, device index u32, host time at arrival)
        self.first_arrival: tuple[int, int] | None = None     # (host ns, newest index u32) of the first frame with samples
        self.start_seq: int | None = None
        self.last_start = 0.0
        self.start_retries = 0        # START_TRANSMIT repeated because the device did not answer
        self.stop_sent = False
        self.stop_acked = False

    def send(self, ptype, payload=b"") -> int:
        seq = self.seq
        self.ser.write(encode_packet(ptype, payload, seq))
        self.ser.flush()
        self.seq = (self.seq + 1) & 0xFFFF
        return seq

    def read(self) -> bytes:
        n = self.ser.in_waiting
        return self.ser.read(n if n else 1)

    def acked(self, ptype, seq) -> bool:
        return seq is not None and (int(ptype), seq) in self.reader.acks

    def streaming(self) -> bool:
        """The device has sent samples (or orientations) on this connection."""
        return self.reader.samples > 0 or getattr(self.reader, "orientation_frames", 0) > 0

    def anchor(self, rate_mhz: int) -> tuple[int, str] | tuple[None, None]:
        """``(start_time_ns, source)``: the host time of sample index 0 from this connection's
        TIME_SYNC reply (the round trip's midpoint: the device read its counter about half-way)
        or, without one, from the first frame with samples; ``(None, None)`` before either."""
        if self.first_sync is not None:
            host, at, recv = self.first_sync
            mid = (host + recv) // 2
            return mid - int(sample_times_ns(np.array([at]), 0, rate_mhz)[0]), "TIME_SYNC round trip (midpoint)"
        if self.first_arrival is not None:
            host, at = self.first_arrival
            return (host - int(sample_times_ns(np.array([at]), 0, rate_mhz)[0]),
                    "host clock at the first SAMPLES packet (no TIME_SYNC_REPLY)")
        return None, None

    def close(self):
        try:
            self.ser.close()
        except Exception:
            pass


@dataclass
class Read:
    """One step of a session. ``kind``: ``"connected"`` (a connection opened, before its
    handshake), ``"data"`` (one read of the port: ``index`` (n,) u32 and ``raw`` (n, 9) int16
    sample frames decoded from it, possibly none; ``arrival_ns`` the host clock right after
    the read), ``"closed"`` (the connection ended; ``unplugged`` when its read failed), or
    ``"waiting"`` (a tick while the port is away, about every 20 ms)."""

    kind: str
    conn: Connection | None
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    raw: np.ndarray = field(default_factory=lambda: np.zeros((0, 9), np.int16))
    arrival_ns: int = 0
    unplugged: bool = False


class DeviceSession:
    """A device session on ``port`` (see the module docstring); iterate :meth:`reads`.

    After the iteration: :attr:`reason` (``"stopped"``, ``"duration"``, ``"unplugged"``
    (without ``reconnect``), ``"no_device"``), :attr:`message`, :attr:`connections`,
    :attr:`disconnects`, :attr:`start_retries` (over all connections) and :attr:`readers`."""

    def __init__(self, port: str, baud: int = 115200, *, should_stop=lambda: False, duration_s=None,
                 open_timeout_s=2.0, info_timeout_s=1.0, retry_s=1.0, drain_timeout_s=2.0, commands=(),
                 reconnect=False, reconnect_min_s=0.1, reconnect_max_s=5.0, reconnect_timeout_s=None,
                 reader_factory=LinkReader):
        check_baud(baud)
        self.port, self.baud = port, baud
        self.should_stop = should_stop
        self.duration_s = duration_s
        self.open_timeout_s, self.info_timeout_s = open_timeout_s, info_timeout_s
        self.retry_s, self.drain_timeout_s = retry_s, drain_timeout_s
        self.commands = list(commands)            # (PacketType, payload) sent after GET_INFO/TIME_SYNC
        self.reconnect = reconnect
        self.reconnect_min_s, self.reconnect_max_s = reconnect_min_s, reconnect_max_s
        self.reconnect_timeout_s = reconnect_timeout_s
        self.reader_factory = reader_factory
        self.connections: list[Connection] = []
        self.readers: list[LinkReader] = []
        self.reason = ""
        self.message = ""
        self.disconnects = 0
        self.t_start = time.monotonic()
        self.t_streaming: float | None = None     # monotonic time of the first START_TRANSMIT
        self.disconnected_since: float | None = None   # monotonic time of the last unplug

    @property
    def start_retries(self) -> int:
        return sum(c.start_retries for c in self.connections)

    @property
    def connection(self) -> Connection | None:
        return self.connections[-1] if self.connections else None

    def _duration_over(self) -> bool:
        return (self.duration_s is not None and self.t_streaming is not None
                and time.monotonic() - self.t_streaming >= self.duration_s)

    def reads(self):
        """Run the session, yielding a :class:`Read` per step. Opening the port the first time
        raises InputError if it never appears; later failures end or pause the session."""
        ser = open_port(self.port, self.baud, self.open_timeout_s)
        try:
            yield from self._connections(ser)
        finally:   # also when the caller stops iterating early
            if self.connection is not None:
                self.connection.close()

    def _connections(self, ser):
        base = 0
        while True:
            conn = Connection(ser, self.reader_factory(self.port, strict=False, base_offset=base),
                              len(self.connections) + 1)
            self.connections.append(conn)
            self.readers.append(conn.reader)
            yield Read("connected", conn)
            why, error = yield from self._run(conn)
            base = conn.reader.dec.base + len(conn.reader.dec.buf)   # byte offsets continue
            conn.close()
            idx, raw = conn.reader.finish()        # frames a false sync word hid at the end
            yield from self._data(conn, idx, raw, time.time_ns())
            yield Read("closed", conn, unplugged=why == "unplugged")
            if why != "unplugged":
                self.reason = why
                return
            self.disconnects += 1
            self.disconnected_since = time.monotonic()
            if not self.reconnect:
                self.reason = "unplugged"
                self.message = (f"{self.port}: the device vanished after {time.monotonic() - self.t_start:.1f} s "
                                f"({error}); kept the samples received up to then")
                return
            ser = yield from self._reopen()
            if ser is None:
                return

    def _data(self, conn, idx, raw, arrival):
        if len(idx) and conn.first_arrival is None:
            conn.first_arrival = (arrival, int(idx[-1]))
        yield Read("data", conn, idx, raw, arrival)

    def _take(self, conn):
        data = conn.read()
        arrival = time.time_ns()
        idx, raw = conn.reader.feed(data) if data else (np.zeros(0, np.uint32), np.zeros((0, 9), np.int16))
        if conn.first_sync is None and conn.reader.time_sync is not None:
            conn.first_sync = (*conn.reader.time_sync, arrival)
        yield from self._data(conn, idx, raw, arrival)

    def _hello(self, conn):
        if conn.reader.descriptor is None:
            conn.send(PacketType.GET_INFO)
        if conn.first_sync is None:
            conn.send(PacketType.TIME_SYNC, struct.pack("<q", time.time_ns()))

    def _run(self, conn):
        """One connection's handshake, stream and stop; returns ``(why, error)``."""
        import serial
        try:
            self._hello(conn)
            for ptype, payload in self.commands:
                conn.send(ptype, payload)
            deadline = time.monotonic() + self.info_timeout_s
            while (time.monotonic() < deadline and (conn.reader.descriptor is None or conn.first_sync is None)
                   and not self.should_stop()):
                yield from self._take(conn)
            why = "stopped"
            if not self.should_stop():
                conn.start_seq = conn.send(PacketType.START_TRANSMIT)
                conn.last_start = time.monotonic()
                if self.t_streaming is None:
                    self.t_streaming = conn.last_start
            while not self.should_stop():
                if self._duration_over():
                    why = "duration"
                    break
                yield from self._take(conn)
                now = time.monotonic()
                if (not conn.streaming() and now - conn.last_start >= self.retry_s
                        and not conn.acked(PacketType.START_TRANSMIT, conn.start_seq)):
                    self._hello(conn)
                    conn.start_seq = conn.send(PacketType.START_TRANSMIT)
                    conn.last_start = now
                    conn.start_retries += 1
            # stop the device and read what is still in flight
            stop_seq = conn.send(PacketType.STOP_TRANSMIT)
            conn.stop_sent = True
            deadline = time.monotonic() + self.drain_timeout_s
            while time.monotonic() < deadline:
                yield from self._take(conn)
                if conn.acked(PacketType.STOP_TRANSMIT, stop_seq):
                    conn.stop_acked = True
                    yield from self._take(conn)
                    break
            return why, None
        except (serial.SerialException, OSError) as e:
            return "unplugged", e

    def _reopen(self):
        """Reopen the port with back-off; the port, or None when the session ends meanwhile."""
        backoff = self.reconnect_min_s
        while True:
            if self.should_stop():
                self.reason = "stopped"
                return None
            if self._duration_over():
                self.reason = "duration"
                return None
            since = self.disconnected_since
            assert since is not None, "the port is reopened only after an unplug, which sets disconnected_since"
            if self.reconnect_timeout_s is not None and time.monotonic() - since >= self.reconnect_timeout_s:
                self.reason = "no_device"
                self.message = (f"{self.port}: no device for {self.reconnect_timeout_s:g} s after the unplug; "
                                "ended the session")
                return None
            t_wait = time.monotonic() + backoff
            while time.monotonic() < t_wait and not self.should_stop():
                time.sleep(0.02)
                yield Read("waiting", None)
            try:
                return open_port(self.port, self.baud, 0.0)
            except InputError:
                backoff = min(self.reconnect_max_s, backoff * 2)
