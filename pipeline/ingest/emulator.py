"""A fake headmon device on a pseudo-terminal, for tests of ``headmon ingest --port`` and ``headmon live``.

It speaks ``schemas/device-protocol.md``: every host command is answered (ACK for 0x00-0x04,
DEVICE_INFO for GET_INFO, TIME_SYNC_REPLY for TIME_SYNC, ERROR 1 for anything else), and
after START_TRANSMIT it streams SAMPLES packets of ``samples_per_packet`` samples at the
descriptor's rate (10 samples every 100 ms at 100 Hz, as the thesis's 10 Hz transmit task),
paced in real time or ``speed`` times faster, until STOP_TRANSMIT. Its sample counter runs
from power-on (:meth:`start`) like the device's.

>>> with DeviceEmulator(speed=5) as dev:          # dev.port is e.g. /dev/pts/7
...     subprocess.run(["headmon", "ingest", "--port", dev.port, "--duration", "2", "-o", "raw.mcap"])
...     dev.samples_sent, dev.commands

:meth:`unplug` closes the pty as a pulled USB cable does: the host's next read fails.
``boot_delay_s`` models a device that is still booting when the host opens the port (its
first commands are lost). Optional faults (``drop_prob``, ``corrupt_prob``, ``garbage_prob``, seeded) exercise the
host's resynchronisation; what was dropped or corrupted is counted.
"""
from __future__ import annotations

import os
import select
import struct
import threading
import time
import tty

import numpy as np

from headmon import protocol
from headmon.device import DEFAULT_DESCRIPTOR, DeviceDescriptor
from headmon.protocol import PacketType, StreamDecoder, encode_packet


def synthetic_counts(n: int, seed: int = 0) -> np.ndarray:
    """(n, 9) int16: a still device lying flat (accel z about +1 g) with sensor noise."""
    rng = np.random.default_rng(seed)
    raw = np.zeros((n, 9), np.int16)
    raw[:, 2] = 256
    raw[:, 6] = 220
    raw[:, 8] = -400
    raw += rng.integers(-3, 4, size=(n, 9)).astype(np.int16)
    return raw


class DeviceEmulator:
    """Pty-backed device (see module docstring). Use as a context manager or start()/close()."""

    def __init__(self, raw=None, descriptor: DeviceDescriptor = DEFAULT_DESCRIPTOR, speed: float = 1.0,
                 samples_per_packet: int = 10, first_sample_index: int = 0, streaming: bool = False,
                 drop_prob: float = 0.0, corrupt_prob: float = 0.0, garbage_prob: float = 0.0, seed: int = 0,
                 answer_commands: bool = True, max_samples: int | None = None, boot_delay_s: float = 0.0):
        self.descriptor = descriptor
        self.rate_hz = descriptor.sample_rate_hz
        self.speed = float(speed)
        self.k = int(samples_per_packet)
        self.raw = synthetic_counts(6000, seed) if raw is None else np.asarray(raw, np.int16).reshape(-1, 9)
        self.first_sample_index = int(first_sample_index)
        self.transmitting = bool(streaming)
        self.drop_prob, self.corrupt_prob, self.garbage_prob = drop_prob, corrupt_prob, garbage_prob
        self.answer_commands = answer_commands
        self.max_samples = max_samples
        self.boot_delay_s = float(boot_delay_s)   # bytes received before this (real) time are lost
        self.ignored_bytes = 0
        self.rng = np.random.default_rng(seed)
        self.port: str | None = None
        self.commands: list[tuple[int, int]] = []      # (type, seq) of every command received
        self.samples_sent = 0                           # samples in packets fully written to the pty
        self.packets_sent = 0
        self.dropped_packets = 0
        self.corrupted_packets = 0
        self.garbage_bursts = 0
        self.stop_received = threading.Event()
        self.start_received = threading.Event()
        self.unplugged = False
        self._seq = 0
        self._next_idx = None
        self._master = self._slave = None
        self._thread = None
        self._quit = threading.Event()
        self._unplug = threading.Event()
        self._lock = threading.Lock()
        self.error: BaseException | None = None

    # -- lifecycle -----------------------------------------------------------------------
    def start(self):
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)          # no echo, no line editing: the host sees bytes as sent
        self.port = os.ttyname(self._slave)
        self._t0 = time.monotonic()
        if self.transmitting:
            self._next_idx = self.current_index()
        self._thread = threading.Thread(target=self._run, name="headmon-device-emulator", daemon=True)
        self._thread.start()
        return self

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        self._quit.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._close_fds()

    def unplug(self, wait: bool = True):
        """Close the pty (master and slave) as a pulled cable would."""
        self._unplug.set()
        if wait:
            deadline = time.monotonic() + 5
            while not self.unplugged and time.monotonic() < deadline:
                time.sleep(0.01)

    def _close_fds(self):
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    # -- device model ----------------------------------------------------------------------
    def current_index(self) -> int:
        """The device's sample counter now (samples since power-on, at ``speed`` x real time)."""
        return self.first_sample_index + int((time.monotonic() - self._t0) * self.rate_hz * self.speed)

    def state(self) -> int:
        return protocol.STATE_TRANSMITTING if self.transmitting else 0

    def _send(self, ptype, payload=b"", faults=False):
        pkt = encode_packet(ptype, payload, self._seq)
        self._seq = (self._seq + 1) & 0xFFFF
        if faults:
            if self.drop_prob and self.rng.random() < self.drop_prob:
                self.dropped_packets += 1
                return False
            if self.corrupt_prob and self.rng.random() < self.corrupt_prob:
                b = bytearray(pkt)
                b[int(self.rng.integers(2, len(b)))] ^= 1 << int(self.rng.integers(8))
                pkt = bytes(b)
                self.corrupted_packets += 1
            if self.garbage_prob and self.rng.random() < self.garbage_prob:
                pkt = self.rng.integers(0, 256, int(self.rng.integers(1, 40)), dtype=np.uint8).tobytes() + pkt
                self.garbage_bursts += 1
        view = memoryview(pkt)
        while view:
            n = os.write(self._master, view)
            view = view[n:]
        return True

    def _handle(self, f):
        self.commands.append((f.type, f.seq))
        if not self.answer_commands:
            return
        t = f.type
        if t == PacketType.GET_INFO:
            self._send(PacketType.DEVICE_INFO,
                       protocol.device_info_payload(self.descriptor, self.current_index() & 0xFFFFFFFF, self.state()))
        elif t == PacketType.TIME_SYNC and len(f.payload) == 8:
            (host,) = struct.unpack("<q", f.payload)
            self._send(PacketType.TIME_SYNC_REPLY, struct.pack("<qI", host, self.current_index() & 0xFFFFFFFF))
        elif t in (PacketType.STOP_RECORD, PacketType.START_RECORD, PacketType.STOP_TRANSMIT,
                   PacketType.START_TRANSMIT, PacketType.COMPUTE_ORIENTATION):
            if t == PacketType.START_TRANSMIT:
                if not self.transmitting:
                    self._next_idx = self.current_index()
                self.transmitting = True
                self.start_received.set()
            elif t == PacketType.STOP_TRANSMIT:
                self.transmitting = False
                self.stop_received.set()
            self._send(PacketType.ACK, struct.pack("<BH", t, f.seq))
        else:
            self._send(PacketType.ERROR, struct.pack("<BBH", protocol.ErrorCode.UNKNOWN_COMMAND, t, f.seq))

    def _stream(self):
        if not self.transmitting or self._next_idx is None:
            return
        now = self.current_index()
        while self.transmitting and now >= self._next_idx + self.k:
            if self.max_samples is not None and self.samples_sent >= self.max_samples:
                return
            i0 = self._next_idx
            pos = (i0 - self.first_sample_index) % len(self.raw)
            rows = np.take(self.raw, np.arange(pos, pos + self.k), axis=0, mode="wrap")
            sent = self._send(PacketType.SAMPLES, protocol.samples_payload(i0 & 0xFFFFFFFF, rows), faults=True)
            self._next_idx += self.k
            self.packets_sent += 1
            if sent:
                self.samples_sent += self.k

    def _run(self):
        dec = StreamDecoder()
        period = self.k / (self.rate_hz * self.speed)
        try:
            while not self._quit.is_set():
                if self._unplug.is_set():
                    self._close_fds()
                    self.unplugged = True
                    return
                r, _, _ = select.select([self._master], [], [], min(0.01, period / 2))
                if r:
                    try:
                        data = os.read(self._master, 4096)
                    except OSError:
                        data = b""  # no host has the slave open right now (EIO): nothing to read
                        time.sleep(0.005)
                    if time.monotonic() - self._t0 < self.boot_delay_s:
                        self.ignored_bytes += len(data)   # still booting: the UART is not listening
                        continue
                    for f in dec.feed(data):
                        self._handle(f)
                self._stream()
        except BaseException as e:  # report in the test, do not die silently
            self.error = e


def main(argv=None):
    """``python -m headmon.ingest.emulator [--speed X] [--streaming]``: run a fake device, print its port."""
    import argparse
    ap = argparse.ArgumentParser(description="A fake headmon device on a pseudo-terminal (Ctrl-C to stop).")
    ap.add_argument("--speed", type=float, default=1.0, help="time factor (1 = real time, default)")
    ap.add_argument("--streaming", action="store_true", help="stream SAMPLES from power-on, unasked")
    ap.add_argument("--drop", type=float, default=0.0, help="probability of dropping a SAMPLES packet")
    ap.add_argument("--corrupt", type=float, default=0.0, help="probability of flipping a bit in a packet")
    a = ap.parse_args(argv)
    with DeviceEmulator(speed=a.speed, streaming=a.streaming, drop_prob=a.drop, corrupt_prob=a.corrupt) as dev:
        print(dev.port, flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
        print(f"sent {dev.samples_sent} samples in {dev.packets_sent} packets; commands {dev.commands}")


if __name__ == "__main__":
    main()
