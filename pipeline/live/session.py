"""``headmon live`` core: a streaming device -> orientation -> recording, views and Foxglove.

The thesis's real-time head view (§5.1, Appendix C: the DizzyFIX assistant replicated the
head motion on screen with Panda3D, for patients and physicians to see in real time) rebuilt
on the pipeline's own parts, imported, not copied:

- the link: :class:`headmon.ingest.device_session.DeviceSession` (the one ``headmon ingest
  --port`` runs: handshake, START retries, STOP and drain, reconnect with back-off, the
  TIME_SYNC time anchor) reading through
  :class:`headmon.ingest.serialcap.LinkReader` (frames, CRC errors, resyncs, lost packets,
  the ORIENTATION payloads of the device's compute-orientation mode);
- the recording: :class:`headmon.ingest.core.DeviceStream` (ordering, duplicates, gaps as
  events, nominal SI, /imu and /imu_raw exactly as ``headmon ingest --port`` writes them) and
  :class:`headmon.ingest.core.DeviceOrientationStream` (the device's own orientation as
  ``/device_orientation``, exactly as ``headmon ingest`` writes it from a capture), behind
  :class:`headmon.ingest.core.AsyncWriter`, so compression never stalls the view;
- the orientation: one :class:`headmon.fuse.Fuser` per session (the same code as
  ``headmon fuse``), fed each packet's samples as they arrive.

Session sequence: the device session's (its handshake with COMPUTE_ORIENTATION added: 0 =
raw samples, 1 = the device's own orientation), then per read: decode, fuse, hand the pose to
the sinks (terminal, Foxglove) at once; every ``flush_s`` hand the batch to the recorder
(bounded memory for a recording of any length).

Two paths, one stream:

- *live*: a :class:`~headmon.ingest.accounting.SequenceTracker` with a zero reorder window
  (unwraps the u32 counter, drops duplicates and late samples at once) feeds the Fuser and
  the sinks, so a pose is published within milliseconds of its packet's arrival;
- *recording*: DeviceStream's tracker holds back ``reorder_window`` samples to sort late
  ones in, as ingest does. /orientation and /accel_world hold the live path's rows (what
  the user saw). In device-orientation mode there is no host estimate: the file holds
  ``/device_orientation`` (Q14 / 16384 as the device sent it; /orientation is the pipeline's
  own estimate, docs/design.md "Frames"), and the views show the same estimate normalised.

Unplugging: a failed read ends the connection, not the session. What was received is kept
(pending rows are handed to the recorder at once, a ``disconnected`` event is written) and
the device session reopens the port with exponential back-off (``reconnect_min_s`` doubling to
``reconnect_max_s``; a pty re-created at the same path, a /dev/serial/by-id link that comes
back). A device that kept running continues its counter: the recording continues with a
``gap`` event for the samples lost meanwhile. A device that restarted (counter back to a
lower value, or another device id) starts a new time anchor from its new TIME_SYNC_REPLY
(kept strictly after what was already written, so every topic stays in time order).

The MCAP (atomic temp file + rename, see :func:`headmon.mcapio.atomic_path`) is finalised
when the session ends for any reason: ``should_stop()`` (the CLI sets it on Ctrl-C and
SIGTERM), ``duration_s``, or ``reconnect_timeout_s`` without a device.

Latency: for every published pose, the time from the read that delivered its sample's bytes
(``time.time_ns()`` right after the read) to the return of the last sink's publish call;
median, 95th percentile and maximum go into the ``live`` metadata and the status.
"""
from __future__ import annotations

import collections
import contextlib
import itertools
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from headmon import quat as Q
from headmon.device import counts_to_si
from headmon.fuse import Fuser, FuseParams
from headmon.ingest.accounting import EventLog, SequenceTracker, sample_times_ns
from headmon.ingest.device_session import DeviceSession, check_baud
from headmon.ingest.core import (AsyncWriter, DeviceOrientationStream, DeviceStream, IngestParams, _device_meta,
                                 _link_events, _serial_stats, device_identity, mount_rotation)
from headmon.ingest.serialcap import LinkReader
from headmon.device.protocol import PacketType
from headmon.jsonvalues import jsonable

if TYPE_CHECKING:
    from headmon.calibrate import Calibration
    from headmon.ingest.device_session import Connection, Read

Q14 = 16384.0


@dataclass(frozen=True)
class LiveParams:
    """What ``headmon live`` does (every field has the CLI option's default).

    device_orientation: ask the device to stream its own orientation (COMPUTE_ORIENTATION 1,
        the firmware's Appendix B Kalman filter) instead of raw samples fused on the host.
    fuse: the host filter (``headmon fuse``'s parameters).
    flush_s: seconds of data handed to the recorder per batch (bounded memory).
    status_s: seconds between status updates (terminal line, JSON line, /live/status).
    info_timeout_s: wait for DEVICE_INFO / TIME_SYNC_REPLY after opening the port.
    retry_s: repeat START_TRANSMIT (and GET_INFO/TIME_SYNC) while the device does not stream.
    open_timeout_s: the first open of the port may retry this long (a device appearing late).
    reconnect_min_s, reconnect_max_s: back-off between reopen attempts after an unplug.
    reconnect_timeout_s: end the session after this long without a device (None: wait).
    duration_s: end after this long (None: until ``should_stop()``).
    drain_timeout_s: after STOP_TRANSMIT, read frames still in flight for at most this long.
    ingest: recording options shared with ``headmon ingest`` (reorder window, /imu_raw, events).
    calibration: a :class:`headmon.calibrate.Calibration` (``headmon calibrate fit``) applied
        with :func:`headmon.calibrate.apply_calibration` to what is fused and shown; /imu stays
        as ``ingest`` writes it (nominal SI), so ``calibrate apply`` works on the recording as on
        any raw.mcap. A calibration made for another device id is not applied (a
        ``calibration_not_applied`` event says so): a wrong correction is worse than none.
    """

    baud: int = 115200
    device_orientation: bool = False
    fuse: FuseParams = FuseParams()
    flush_s: float = 1.0
    status_s: float = 0.25
    info_timeout_s: float = 1.0
    retry_s: float = 1.0
    open_timeout_s: float = 2.0
    reconnect_min_s: float = 0.1
    reconnect_max_s: float = 5.0
    reconnect_timeout_s: float | None = None
    duration_s: float | None = None
    drain_timeout_s: float = 0.5
    ingest: IngestParams = IngestParams()
    calibration: Calibration | None = None   # headmon.calibrate.Calibration applied before fusing (None: nominal SI)

    def __post_init__(self):
        # messages name the `headmon live` options (the field where there is none)
        from headmon.errors import ConfigError, check_number
        check_baud(self.baud)
        check_number("--flush-s", self.flush_s, above=0, unit="s")
        check_number("status_s (1 / --status-hz)", self.status_s, above=0, unit="s")
        if self.duration_s is not None:
            check_number("--duration", self.duration_s, above=0, unit="s", hint="; leave it out to record until Ctrl-C")
        if self.reconnect_timeout_s is not None:
            check_number("--reconnect-timeout", self.reconnect_timeout_s, above=0, unit="s",
                         hint="; leave it out to keep retrying")
        for name in ("info_timeout_s", "retry_s", "open_timeout_s", "reconnect_min_s", "reconnect_max_s",
                     "drain_timeout_s"):
            check_number(name, getattr(self, name), at_least=0, unit="s")
        if self.reconnect_max_s < self.reconnect_min_s:
            raise ConfigError(f"reconnect_max_s ({self.reconnect_max_s}) must be >= reconnect_min_s "
                              f"({self.reconnect_min_s})")


@dataclass
class PoseUpdate:
    """What the sinks get per read that brought samples (arrays in stream order)."""

    arrival_ns: int                 # host time right after the read that delivered the bytes
    t_ns: np.ndarray                # (n,) int64 sample times
    sample_index: np.ndarray        # (n,) int64 unwrapped device counter
    orientation: np.ndarray         # (n, 4) w, x, y, z sensor-to-ENU
    rpy: np.ndarray                 # (n, 3) rad (headmon.quat.to_rpy)
    gyro: np.ndarray | None         # (n, 3) rad/s (None in device-orientation mode)
    accel: np.ndarray | None        # (n, 3) m/s^2
    mag: np.ndarray | None          # (n, 3) uT
    flags: np.ndarray               # (n,) uint8 headmon.fuse FLAG_*
    source: str = "host"            # "host" (Fuser) or "device" (ORIENTATION packets)


@dataclass
class LiveResult:
    samples: int = 0                # /imu rows written
    orientations: int = 0           # /orientation (host fusion) or /device_orientation rows written
    reason: str = ""                # "stopped", "duration", "no_device"
    message: str = ""
    duration_s: float = 0.0
    connections: int = 0
    disconnects: int = 0
    start_retries: int = 0
    latency_ms: dict = field(default_factory=dict)
    link_stats: dict = field(default_factory=dict)
    device: dict = field(default_factory=dict)
    mode: str = ""                  # "device-orientation" (ORIENTATION frames came) or "host-fusion"


class _Latency:
    """Arrival -> publication delays (ns): a bounded reservoir of the newest ones plus totals."""

    def __init__(self, keep: int = 20000):
        self.recent: collections.deque[int] = collections.deque(maxlen=keep)
        self.count = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        self.recent.append(ns)
        self.count += 1
        self.max_ns = max(self.max_ns, ns)

    def summary(self) -> dict:
        if not self.recent:
            return {"count": 0}
        a = np.asarray(self.recent, dtype=float) / 1e6
        return {"count": self.count, "median": round(float(np.median(a)), 3),
                "p95": round(float(np.percentile(a, 95)), 3), "max": round(self.max_ns / 1e6, 3),
                "window": len(a)}


class LiveSession:
    """Run one live session (see the module docstring). ``sinks`` get ``pose(PoseUpdate)`` and
    ``status(dict)`` calls (either may be missing); ``on_event(kind, detail)`` is optional too."""

    def __init__(self, port: str, output, params: LiveParams = LiveParams(), sinks=(), command=None,
                 should_stop=lambda: False):
        self.port = port
        self.output = output
        self.p = params
        self.sinks = list(sinks)
        self.command = command
        self.should_stop = should_stop
        self.events = EventLog(params.ingest.max_events_per_kind)
        self.mount = mount_rotation(params.ingest)   # read once; every time anchor's stream applies it
        self.fuser = Fuser(params.fuse, rate_hz=None)
        self.latency = _Latency()
        self.result = LiveResult()
        self.session: DeviceSession | None = None
        self._checked: Connection | None = None   # the connection whose continuity with the previous one is decided
        self.streams: list[DeviceStream] = []   # one per time anchor (a restarted device starts another)
        self.stream: DeviceStream | None = None
        self.dev_streams: list[DeviceOrientationStream] = []   # /device_orientation, one per time anchor
        self.live_tracker: SequenceTracker | None = None
        self.anchor_src: str | None = None
        self.desc_src = "assumed default (no DEVICE_INFO reply)"
        self._pend_idx: list[np.ndarray] = []
        self._pend_raw: list[np.ndarray] = []
        self._pend_ori: list[dict[str, Any]] = []   # the Fuser's "orientation" outputs not yet recorded
        # ORIENTATION samples (u32, Q14) for the recorder
        self._pend_dev_idx: list[np.ndarray] = []
        self._pend_dev_q: list[np.ndarray] = []
        self._ori_last_t: int | None = None
        self._last_u32: int | None = None   # last live sample's raw counter (continuity across reconnects)
        self._device_id: str | None = None
        self._rate_mhz = 0                 # the current stream's (set with it)
        self._rate_win: collections.deque[tuple[float, int]] = collections.deque()   # (monotonic s, samples) of the last seconds
        self.last_pose: PoseUpdate | None = None
        self.live_count = 0              # samples (or device orientations) shown live
        self.cal_active: Calibration | None = None   # the calibration in use (None: nominal SI)
        self.connected = False
        self.t_start = time.monotonic()
        self.w: AsyncWriter | None = None   # the recorder, while run() records

    def _writer(self) -> AsyncWriter:
        """The recorder (set by :meth:`run` before any read is handled)."""
        assert self.w is not None, "LiveSession: recording before run() opened the file"
        return self.w

    @property
    def readers(self) -> list[LinkReader]:
        """One byte-stream reader per connection so far."""
        return self.session.readers if self.session is not None else []

    # ------------------------------------------------------------------ entry
    def run(self) -> LiveResult:
        from headmon.mcapio import StageWriter
        p = self.p
        self.session = DeviceSession(
            self.port, p.baud, should_stop=self.should_stop, duration_s=p.duration_s,
            open_timeout_s=p.open_timeout_s, info_timeout_s=p.info_timeout_s, retry_s=p.retry_s,
            drain_timeout_s=p.drain_timeout_s,
            commands=[(PacketType.COMPUTE_ORIENTATION, bytes([1 if p.device_orientation else 0]))],
            reconnect=True, reconnect_min_s=p.reconnect_min_s, reconnect_max_s=p.reconnect_max_s,
            reconnect_timeout_s=p.reconnect_timeout_s)
        reads = self.session.reads()
        first = next(reads)     # opens the port: InputError, and no file, if it never appears
        interrupted = False
        with contextlib.closing(reads), StageWriter(self.output, command=self.command) as sw:
            self.w = w = AsyncWriter(sw)
            try:
                self._loop(itertools.chain([first], reads))
            except KeyboardInterrupt:
                # a caller without a should_stop() hook: still finalise the recording, then re-raise
                interrupted = True
                self.result.reason = "interrupted"
            finally:
                try:
                    self._finalise()
                finally:
                    w.join()
            self._write_summary(sw)
        if interrupted:
            raise KeyboardInterrupt
        return self.result

    def _loop(self, reads: Iterable[Read]) -> None:
        """Decode, fuse and publish every read at once; hand batches to the recorder every
        ``flush_s``; note the unplugs and reconnects."""
        session = self.session
        assert session is not None   # run() opened it
        res = self.result
        last_flush = time.monotonic()
        for r in reads:
            conn = r.conn
            if conn is None:   # waiting for the port to come back (the only read without a connection)
                self._status()
            elif r.kind == "connected":
                res.connections = conn.number
                if conn.number > 1:
                    since = session.disconnected_since
                    down = time.monotonic() - since if since else 0.0
                    self._event("reconnected", port=self.port, downtime_s=round(down, 3), connection=res.connections)
                self.connected = True
                last_flush = time.monotonic()
            elif r.kind == "data":
                self._handle(conn, r.index, r.raw, r.arrival_ns)
                if time.monotonic() - last_flush >= self.p.flush_s:
                    self._flush()
                    last_flush = time.monotonic()
                self._status()
            elif r.kind == "closed":
                self.connected = False
                if self.stream is not None:
                    _link_events(conn.reader, self.events, self.stream, self.port, final=True)
                if r.unplugged:
                    res.disconnects += 1
                    self._flush()   # what was received is handed to the recorder now
                    self._event("disconnected", port=self.port, connection=res.connections,
                                message="the port read failed (unplugged?); reopening with back-off")
                    self._status(force=True)
            else:
                self._status()
        res.reason = session.reason
        res.message = res.message or session.message
        res.start_retries = session.start_retries

    def _handle(self, seg: Connection, idx: np.ndarray, raw: np.ndarray, arrival: int) -> int:
        """Decode, fuse, publish one read's samples (and device orientations) of connection
        ``seg``. Returns the number of new live samples."""
        oi, q14 = seg.reader.take_orientation()
        n = 0
        if len(idx):
            _note_first_arrival(seg, arrival, int(idx[-1]))
            self._ensure_stream(seg, int(idx[0]))
            self._pend_idx.append(idx)
            self._pend_raw.append(raw)
            n = self._live_samples(idx, raw, arrival)
        if len(oi):
            _note_first_arrival(seg, arrival, int(oi[-1]))
            self._ensure_stream(seg, int(oi[0]))
            n += self._live_orientation(oi, q14, arrival)
        if n:
            self.live_count += n
            now = time.monotonic()
            self._rate_win.append((now, n))
            while now - self._rate_win[0][0] > 2.0:
                self._rate_win.popleft()
        return n

    # ------------------------------------------------------------------ time anchor and streams
    def _anchor(self, seg: Connection, stream: DeviceStream) -> str:
        """Descriptor and start time for ``stream`` from this connection's replies."""
        r = seg.reader
        if r.descriptor is not None:
            stream.descriptor = r.descriptor
            self.desc_src = "DEVICE_INFO reply"
        ip = self.p.ingest
        if ip.start_time_ns is not None and not self.streams:
            stream.start_time_ns, src = ip.start_time_ns, "--start-time"
        else:
            start, anchor_src = seg.anchor(stream.rate_mhz)
            # a stream starts at the connection's first frame with samples, which anchors it
            assert start is not None and anchor_src is not None, "a stream starts only after a frame with samples"
            stream.start_time_ns, src = start, anchor_src
        return src

    def _ensure_stream(self, seg: Connection, first_u32: int) -> None:
        """Keep the current stream if the device simply continued; else start a new anchor."""
        if self._checked is seg:
            return
        self._checked = seg
        dev_id = seg.reader.descriptor.device_id if seg.reader.descriptor is not None else self._device_id
        if self.stream is not None:
            step = (first_u32 - self._last_u32) & 0xFFFFFFFF if self._last_u32 is not None else 1
            if 0 < step < (1 << 31) and dev_id == self._device_id:
                return
            # the device restarted (or another one answers): new anchor, after what was written
            self._flush()
            self.stream.close()
            self._event("device_restarted", previous_last_index=self._last_u32, first_index=first_u32,
                        device_id=dev_id)
        prev_last = self._last_t() if self.streams else None
        st = DeviceStream(self.w, self.p.ingest, self.events, mount=self.mount)
        src = self._anchor(seg, st)
        if prev_last is not None:
            first_t = st._t(first_u32)
            if first_t <= prev_last:
                shift = prev_last - first_t + int(1e9 / st.descriptor.sample_rate_hz)
                st.start_time_ns += shift
                src += f"; shifted {shift} ns to stay after the previous connection's samples"
        self.anchor_src = src
        self.stream = st
        self.streams.append(st)
        self.dev_streams.append(DeviceOrientationStream(self.w, st))
        self.live_tracker = SequenceTracker(window=0)
        self._device_id = dev_id
        self._rate_mhz = st.rate_mhz
        cal = self.p.calibration
        self.cal_active = None
        if cal is not None:
            if cal.device_id and dev_id and cal.device_id != dev_id:
                self._event("calibration_not_applied", calibration_device_id=cal.device_id, device_id=dev_id,
                            message="the calibration was made for another device; fusing nominal SI values")
            else:
                self.cal_active = cal

    # ------------------------------------------------------------------ live path
    def _live_samples(self, idx: np.ndarray, raw: np.ndarray, arrival: int) -> int:
        st, tracker = self.stream, self.live_tracker
        assert st is not None and tracker is not None   # _ensure_stream set them for this connection
        li, lr = tracker.feed(idx, raw)
        if len(li) == 0:
            return 0
        self._last_u32 = int(li[-1]) & 0xFFFFFFFF
        t = sample_times_ns(li, st.start_time_ns, self._rate_mhz)
        accel, gyro, mag = counts_to_si(lr, st.descriptor)
        if self.cal_active is not None:
            from headmon.calibrate import apply_calibration
            accel, gyro, mag = apply_calibration(accel, gyro, mag, self.cal_active)
        if self.fuser.rate_hz is None:
            self.fuser.rate_hz = st.descriptor.sample_rate_hz
        out = self.fuser.update(t, li, gyro, accel, mag)["orientation"]
        if len(out["log_time"]) == 0:
            return 0
        self._pend_ori.append(out)
        upd = PoseUpdate(arrival, out["log_time"], out["sample_index"], out["orientation"], out["rpy"],
                         gyro, accel, mag, out["flags"], "host")
        self._publish(upd)
        return len(li)

    def _live_orientation(self, oi: np.ndarray, q14: np.ndarray, arrival: int) -> int:
        """Show the device's own estimates (Q14 w, x, y, z) at once; keep them for the recorder,
        which writes them as ``headmon ingest`` does (/device_orientation, not renormalised)."""
        st, tracker = self.stream, self.live_tracker
        assert st is not None and tracker is not None   # _ensure_stream set them for this connection
        self._pend_dev_idx.append(oi)
        self._pend_dev_q.append(q14)
        packed = np.zeros((len(oi), 9), np.int16)   # the tracker carries 9 int16 per sample
        packed[:, :4] = q14
        li, lp = tracker.feed(oi, packed)
        if len(li) == 0:
            return 0
        self._last_u32 = int(li[-1]) & 0xFFFFFFFF
        t = sample_times_ns(li, st.start_time_ns, self._rate_mhz)
        q = Q.canonical(Q.normalize(lp[:, :4].astype(float) / Q14))   # the views need a unit quaternion
        n = len(li)
        self._publish(PoseUpdate(arrival, t, li, q, Q.to_rpy(q), None, None, None, np.zeros(n, np.uint8), "device"))
        return n

    def _publish(self, upd: PoseUpdate):
        self.last_pose = upd
        for s in self.sinks:
            f = getattr(s, "pose", None)
            if f is not None:
                f(upd)
        self.latency.add(time.time_ns() - upd.arrival_ns)

    # ------------------------------------------------------------------ recording
    def _flush(self):
        st = self.stream
        if st is not None and self._pend_idx:
            st.push(np.concatenate(self._pend_idx), np.concatenate(self._pend_raw))
        self._pend_idx.clear()
        self._pend_raw.clear()
        if self._pend_dev_idx:
            dev = self.dev_streams[-1]
            before = dev.written
            dev.push(np.concatenate(self._pend_dev_idx), np.concatenate(self._pend_dev_q))
            self.result.orientations += dev.written - before
            self._pend_dev_idx.clear()
            self._pend_dev_q.clear()
        if st is not None:   # the link's events so far (in either mode), so none piles up in the reader
            for r in self.readers[-1:]:
                _link_events(r, self.events, st, self.port)
        if self._pend_ori:
            parts = self._pend_ori
            self._pend_ori = []
            o = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if parts[0][k] is not None}
            t = o["log_time"]
            if self._ori_last_t is not None:
                keep = t > self._ori_last_t   # time order per topic (a restart anchored later, see above)
                o = {k: v[keep] for k, v in o.items()}
                t = o["log_time"]
            if len(t):
                w = self._writer()
                idx32 = (o["sample_index"] & 0xFFFFFFFF).astype(np.uint32)
                w.write("/orientation", "Orientation", t, sample_index=idx32, orientation=o["orientation"],
                             rpy=o["rpy"], gyro_bias=o["gyro_bias"], flags=o["flags"])
                if "accel_world" in o:
                    w.write("/accel_world", "AccelWorld", t, sample_index=idx32, accel=o["accel_world"])
                self._ori_last_t = int(t[-1])
                self.result.orientations += len(t)

    def _finalise(self):
        self._flush()
        for s in self.streams:
            if s is self.stream:
                s.close()
        res = self.result
        res.samples = sum(s.written for s in self.streams)
        res.duration_s = time.monotonic() - self.t_start
        self.events.finalise(self._last_t())
        t, idx, kinds, details = self.events.sorted_arrays()
        self._writer().write_events("/events", t, idx, kinds, details)

    def _last_t(self) -> int:
        """Time of the newest row written to any sample topic so far (0: none)."""
        ts = [s.last_t for s in self.streams + self.dev_streams if s.last_t is not None]
        return max(ts + [self._ori_last_t or 0])

    def _write_summary(self, w):
        res = self.result
        st = self.stream or DeviceStream(None, self.p.ingest, self.events, mount=self.mount)
        ls = _serial_stats(self.readers, [self.port] * len(self.readers), st)
        ls.update(_merge_trackers(self.streams) if self.streams else {})
        ls["source_format"] = "live"
        ls["device_orientation_written"] = sum(d.written for d in self.dev_streams)
        ls["device_orientation_out_of_order"] = sum(d.out_of_order for d in self.dev_streams)
        ls["connections"] = res.connections
        ls["disconnects"] = res.disconnects
        ls["events_by_kind"] = dict(sorted(self.events.counts.items()))
        res.latency_ms = self.latency.summary()
        ls["capture"] = {"port": self.port, "baud": self.p.baud, "end_reason": res.reason,
                         "duration_s": round(res.duration_s, 3), "start_retries": res.start_retries}
        res.link_stats = ls
        # --device-id and --mount recorded as `ingest --port` records them (the mount rotated /imu)
        res.device = device_identity(_device_meta(st.descriptor, self.desc_src, st.start_time_ns,
                                                  self.anchor_src or "none (no samples)", end_time_ns=st.last_t,
                                                  time_anchors=len(self.streams)), self.p.ingest, self.mount)
        w.add_metadata("device", res.device)
        w.add_metadata("link_stats", ls)
        w.add_metadata("source", {"format": "live", "port": self.port, "baud": self.p.baud, "files": [],
                                  "bytes": sum(r.dec.stats.bytes_in for r in self.readers)})
        dev_frames = sum(r.orientation_frames for r in self.readers)
        res.mode = "device-orientation" if dev_frames else "host-fusion"
        w.add_metadata("live", {"mode": res.mode,
                                "device_orientation_requested": self.p.device_orientation,
                                "latency_ms": res.latency_ms, "orientation_rows": res.orientations,
                                "fuser_restarts": [list(r) for r in self.fuser.restarts[:100]]})
        if not self.p.device_orientation:
            cal = self.cal_active
            w.add_metadata("fusion", {"params": jsonable(self.p.fuse.to_dict()), "source": "headmon live",
                                      "input": "nominal SI (uncalibrated device counts)" if cal is None else
                                      f"calibrated ({cal.method}, device {cal.device_id})"})
            if cal is not None:
                # not "calibration": /imu is uncalibrated, and `calibrate apply` must still accept the file
                w.add_metadata("live_calibration", {"applied_to": "/orientation, /accel_world and the live views "
                                                             "(not /imu)", **jsonable(cal.to_dict())})
        if not res.message:
            res.message = {"duration": f"recorded {self.p.duration_s} s", "stopped": "stopped on request"
                           }.get(res.reason, "")

    # ------------------------------------------------------------------ status
    def _event(self, kind, **detail):
        """A session event at the host clock (the samples' time base, via TIME_SYNC), next to the
        newest sample shown."""
        lp = self.last_pose
        at = int(lp.sample_index[-1]) if lp is not None else 0
        self.events.add(kind, time.time_ns(), at, **detail)
        for s in self.sinks:
            f = getattr(s, "event", None)
            if f is not None:
                f(kind, detail)

    _last_status = 0.0

    def status(self) -> dict:
        """The numbers the views show (JSON-able)."""
        now = time.monotonic()
        while self._rate_win and now - self._rate_win[0][0] > 2.0:
            self._rate_win.popleft()
        rate = 0.0
        w = self._rate_win
        if len(w) >= 2:   # samples after the first entry over the time they took (decays when stalled)
            span = max(w[-1][0] - w[0][0], now - w[0][0] - 0.25)
            rate = (sum(n for _, n in w) - w[0][1]) / span if span > 0 else 0.0
        crc = sum(r.dec.stats.crc_errors for r in self.readers)
        lost = sum(r.lost_frames for r in self.readers)
        skipped = sum(r.dec.stats.skipped_bytes for r in self.readers)
        gaps = sum(s.tracker.gaps for s in self.streams)
        missing = sum(s.tracker.missing_samples for s in self.streams)
        d = {"time_ns": time.time_ns(), "elapsed_s": round(now - self.t_start, 3),
             "connected": self.connected, "connections": self.result.connections,
             "samples": self.live_count,
             "sample_rate_hz": round(rate, 2), "crc_errors": crc, "lost_frames": lost, "bytes_skipped": skipped,
             "gaps": gaps, "missing_samples": missing,
             "latency_ms": self.latency.summary()}
        lp = self.last_pose
        if lp is not None:
            r = np.rad2deg(lp.rpy[-1])
            q = lp.orientation[-1]
            d.update(sample_index=int(lp.sample_index[-1]), t_ns=int(lp.t_ns[-1]),
                     roll_deg=round(float(r[0]), 2), pitch_deg=round(float(r[1]), 2), yaw_deg=round(float(r[2]), 2),
                     quat_wxyz=[round(float(x), 6) for x in q], flags=int(lp.flags[-1]), source=lp.source)
            if lp.gyro is not None:
                g = np.rad2deg(lp.gyro[-1])
                d["gyro_dps"] = [round(float(x), 2) for x in g]
        return d

    def _status(self, force=False):
        now = time.monotonic()
        if not force and now - self._last_status < self.p.status_s:
            return
        self._last_status = now
        if not any(getattr(s, "status", None) for s in self.sinks):
            return
        d = self.status()
        for s in self.sinks:
            f = getattr(s, "status", None)
            if f is not None:
                f(d)


def _note_first_arrival(seg: Connection, arrival: int, newest_u32: int) -> None:
    """Keep (host ns, newest index u32) of the connection's first frame with samples, once."""
    if seg.first_arrival is None:
        seg.first_arrival = (arrival, newest_u32)


def _merge_trackers(streams) -> dict:
    ds = [s.tracker.to_dict() for s in streams]
    out = dict(ds[-1])
    for k in ("samples_received", "samples_written", "sequence_gaps", "missing_samples", "duplicates",
              "out_of_order", "out_of_window"):
        out[k] = sum(d[k] for d in ds)
    out["first_sample_index"] = ds[0]["first_sample_index"]
    gl = [g for d in ds for g in d["gap_list"]]
    out["gap_list"] = gl[:100]
    out["gap_list_truncated"] = any(d["gap_list_truncated"] for d in ds) or len(gl) > 100
    out["time_anchors"] = len(ds)
    return out


def run_live(port, output, params: LiveParams = LiveParams(), sinks=(), command=None,
             should_stop=lambda: False) -> LiveResult:
    """Run a live session on ``port`` recording into ``output`` (see the module docstring)."""
    return LiveSession(port, output, params, sinks, command, should_stop).run()
