"""A fake headmon device on a pseudo-terminal, for tests of ``headmon ingest --port`` and ``headmon live``.

It speaks ``schemas/device-protocol.md`` and answers every command as the firmware does
(``firmware/device/src/lib.rs``, ``Device::handle``; the same command sequence is checked on
both in ``tests/firmware/test_emulator_agrees.py``): ACK for 0x00-0x04, DEVICE_INFO for
GET_INFO, TIME_SYNC_REPLY for TIME_SYNC; ERROR 1 (unknown command) for a type that is not a
command, ERROR 2 (bad payload) for a command whose payload is malformed (wrong length,
COMPUTE_ORIENTATION other than 0/1), ERROR 3 (SD failure) for START_RECORD without a card
(``has_card=False``, the default, as host-sim without ``--sd-dir``). With ``has_card=True``
START_RECORD is acknowledged and the recording state bit set, but nothing is written.

After START_TRANSMIT it streams SAMPLES packets of ``samples_per_packet`` samples at the
descriptor's rate (10 samples every 100 ms at 100 Hz, as the thesis's 10 Hz transmit task),
and a STATUS packet after every 100 samples, paced in real time or ``speed`` times faster,
until STOP_TRANSMIT. After COMPUTE_ORIENTATION 1 it streams ORIENTATION packets instead,
computed by the device's filter (``schemas/kalman.md``, :class:`headmon.fuse.methods.KalmanEstimator`)
on the nominal SI values of its samples, restarted when the mode is switched on. Its sample
counter runs from power-on (:meth:`start`) like the device's.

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
from typing import TYPE_CHECKING, Callable, ClassVar

import numpy as np

from headmon.device import protocol
from headmon.device import DEFAULT_DESCRIPTOR, DeviceDescriptor
from headmon.device.protocol import Frame, PacketType, StreamDecoder, encode_packet

if TYPE_CHECKING:
    from headmon.fuse.methods import KalmanEstimator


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
                 answer_commands: bool = True, max_samples: int | None = None, boot_delay_s: float = 0.0,
                 has_card: bool = False, status_every: int = 100):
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
        self.has_card = bool(has_card)
        self.recording = False
        self.orientation_mode = False
        self._kf: KalmanEstimator | None = None       # the orientation filter, while in that mode
        self.status_every = int(status_every)         # samples between STATUS packets (0: never)
        self._since_status = 0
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
        self._next_idx: int | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._thread: threading.Thread | None = None
        self._quit = threading.Event()
        self._unplug = threading.Event()
        self._lock = threading.Lock()
        self.error: BaseException | None = None

    # -- lifecycle -----------------------------------------------------------------------
    def start(self):
        # the orientation filter's modules load here, not in the protocol thread (an import of
        # scipy there would hold every answer back for seconds)
        from headmon.fuse import fir as F
        from headmon.fuse.methods import KalmanEstimator
        self._kalman, self._taps = KalmanEstimator, F.kaiser_taps(rate_hz=self.rate_hz)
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
        return ((protocol.STATE_RECORDING if self.recording else 0)
                | (protocol.STATE_TRANSMITTING if self.transmitting else 0)
                | (protocol.STATE_ORIENTATION_MODE if self.orientation_mode else 0))

    def _send(self, ptype: int, payload: bytes = b"", faults: bool = False) -> bool:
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
        master = self._master
        assert master is not None, "the emulator sends only while its pty is open (start() .. close())"
        view = memoryview(pkt)
        while view:
            n = os.write(master, view)
            view = view[n:]
        return True

    def _ack(self, f: Frame) -> None:
        self._send(PacketType.ACK, struct.pack("<BH", f.type, f.seq))

    def _error(self, code: int, f: Frame) -> None:
        self._send(PacketType.ERROR, struct.pack("<BBH", code, f.type, f.seq))

    def _handle(self, f: Frame) -> None:
        """Answer one command as ``Device::handle`` of the firmware does."""
        self.commands.append((f.type, f.seq))
        if not self.answer_commands:
            return
        t = f.type
        if t > PacketType.TIME_SYNC or t not in protocol.KNOWN_TYPES:   # not a command (0x00-0x06)
            return self._error(protocol.ErrorCode.UNKNOWN_COMMAND, f)
        try:
            fields = protocol.decode_payload(t, f.payload)   # checks the payload's length
        except ValueError:
            return self._error(protocol.ErrorCode.BAD_PAYLOAD, f)
        answer = self._ANSWERS.get(t)
        if answer is not None:
            answer(self, f, fields)

    def _on_get_info(self, f: Frame, fields: dict) -> None:
        """GET_INFO: DEVICE_INFO with the descriptor, the sample counter and the state."""
        self._send(PacketType.DEVICE_INFO,
                   protocol.device_info_payload(self.descriptor, self.current_index() & 0xFFFFFFFF, self.state()))

    def _on_time_sync(self, f: Frame, fields: dict) -> None:
        """TIME_SYNC: TIME_SYNC_REPLY with the host's time and the sample counter."""
        self._send(PacketType.TIME_SYNC_REPLY,
                   struct.pack("<qI", fields["host_time_ns"], self.current_index() & 0xFFFFFFFF))

    def _on_start_record(self, f: Frame, fields: dict) -> None:
        """START_RECORD: ERROR 3 without a card, else the recording bit set (nothing written)."""
        if not self.has_card:
            return self._error(protocol.ErrorCode.SD_FAILURE, f)
        self.recording = True
        self._ack(f)

    def _on_stop_record(self, f: Frame, fields: dict) -> None:
        """STOP_RECORD: the recording bit cleared."""
        self.recording = False
        self._ack(f)

    def _on_start_transmit(self, f: Frame, fields: dict) -> None:
        """START_TRANSMIT: stream from the sample counter now (a stream already going goes on)."""
        if not self.transmitting:
            self._next_idx = self.current_index()
            self._since_status = 0
        self.transmitting = True
        self.start_received.set()
        self._ack(f)

    def _on_stop_transmit(self, f: Frame, fields: dict) -> None:
        """STOP_TRANSMIT: as the firmware, what is batched goes out, then the ACK."""
        if self.transmitting:
            self._stream(flush=True)
        self.transmitting = False
        self.stop_received.set()
        self._ack(f)

    def _on_compute_orientation(self, f: Frame, fields: dict) -> None:
        """COMPUTE_ORIENTATION 0/1 (else ERROR 2): the orientation mode off or on."""
        if fields["enable"] not in (0, 1):
            return self._error(protocol.ErrorCode.BAD_PAYLOAD, f)
        on = fields["enable"] == 1
        if on and not self.orientation_mode:
            self._kf = self._new_filter()     # the firmware restarts FIR and filter here
        self.orientation_mode = on
        self._ack(f)

    # command type -> its answer (every command of protocol.KNOWN_TYPES up to TIME_SYNC)
    _ANSWERS: ClassVar[dict[int, Callable[[DeviceEmulator, Frame, dict], None]]] = {
        PacketType.GET_INFO: _on_get_info,
        PacketType.TIME_SYNC: _on_time_sync,
        PacketType.START_RECORD: _on_start_record,
        PacketType.STOP_RECORD: _on_stop_record,
        PacketType.START_TRANSMIT: _on_start_transmit,
        PacketType.STOP_TRANSMIT: _on_stop_transmit,
        PacketType.COMPUTE_ORIENTATION: _on_compute_orientation,
    }

    def _new_filter(self) -> KalmanEstimator:
        return self._kalman(1.0 / self.rate_hz, taps=self._taps)

    def _orientation_payload(self, i0: int, rows: np.ndarray) -> bytes:
        from headmon.device import counts_to_si
        accel, gyro, mag = counts_to_si(rows, self.descriptor)
        assert self._kf is not None, "orientation packets are sent only in orientation mode, which starts the filter"
        q = self._kf.update(gyro, accel, mag)["q"]
        return protocol.orientation_payload(i0 & 0xFFFFFFFF, q)

    def _stream(self, flush: bool = False) -> None:
        """Send the packets that are due; ``flush``: also the short one of the samples so far."""
        if not self.transmitting or self._next_idx is None:
            return
        now = self.current_index()
        while self.transmitting and (now >= self._next_idx + self.k or (flush and now > self._next_idx)):
            if self.max_samples is not None and self.samples_sent >= self.max_samples:
                return
            i0 = self._next_idx
            n = min(self.k, now - i0)
            pos = (i0 - self.first_sample_index) % len(self.raw)
            rows = np.take(self.raw, np.arange(pos, pos + n), axis=0, mode="wrap")
            if self.orientation_mode:
                sent = self._send(PacketType.ORIENTATION, self._orientation_payload(i0, rows), faults=True)
            else:
                sent = self._send(PacketType.SAMPLES, protocol.samples_payload(i0 & 0xFFFFFFFF, rows), faults=True)
            self._next_idx += n
            self.packets_sent += 1
            if sent:
                self.samples_sent += n
            self._since_status += n
            if self.status_every and self._since_status >= self.status_every:
                self._since_status = 0
                self._send(PacketType.STATUS, protocol.STATUS_STRUCT.pack(
                    # dropped/SD counters are the device's own: packets the link loses are not among them
                    (i0 + n) & 0xFFFFFFFF, self.state(), 0, 0, 0, 0, 0))

    def _run(self) -> None:
        dec = StreamDecoder()
        period = self.k / (self.rate_hz * self.speed)
        try:
            while not self._quit.is_set():
                if self._unplug.is_set():
                    self._close_fds()
                    self.unplugged = True
                    return
                master = self._master
                assert master is not None, "the pty is closed only by unplug (which returns here) or after the loop"
                r, _, _ = select.select([master], [], [], min(0.01, period / 2))
                if r:
                    try:
                        data = os.read(master, 4096)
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
