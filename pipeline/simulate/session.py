"""The simulation engine: a scenario's motion -> physics -> sensor errors -> device counts, in
fixed-size chunks, and the writer of a session directory in the device's own formats.

A :class:`Session` is lazy: its arrays (``t_ns``, ``raw``, ``truth`` ...) are generated on first
access and kept; :func:`write_session` streams the chunks straight to disk instead, so a
24-hour session never holds more than one chunk (131 220 samples) of every signal.

Determinism: every random draw comes from ``numpy.random.SeedSequence([seed, stream, ...])``
with fixed stream numbers and a fixed chunk size, so the same seed and options give the same
bytes, whatever is accessed first. The *device* (its error parameters) depends on the seed
only, not on the scenario: ``simulate("calibration", seed=7)`` and ``simulate("skate",
seed=7)`` are recordings of the same board, so a calibration fitted on the first applies to
the second.
"""
from __future__ import annotations

import json
import os
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np

from headmon.device import DeviceDescriptor, si_to_counts
from headmon.errors import ConfigError
from headmon.simulate.kinematics import Categorical, magnetic_field, specific_force
from headmon.simulate.sensor import SensorModel
from headmon.jsonvalues import jsonable

if TYPE_CHECKING:
    from headmon.mcapio import TableWriter

CHUNK = 131_220            # samples per chunk: a multiple of 27 (SD block) and 10 (radio packet)
PACKET_SAMPLES = 10        # the thesis's 10 Hz transmit task at 100 Hz
PACKET_BYTES = 2 + 4 + 5 + PACKET_SAMPLES * 18 + 2   # sync, head, samples head, samples, crc = 193
DEVICE_STREAM = 0xDE71CE   # seed stream of the device's error parameters
START_TIME_NS = 1_296_554_400_000_000_000  # 2011-02-01T10:00:00Z, the thesis's era

VECTOR_TRUTH = ("quat", "gyro", "specific_force", "mag", "accel_world", "position", "velocity", "gyro_bias")
TRUTH_COLUMNS = {  # truth key -> parquet column names
    "quat": ["quat_w", "quat_x", "quat_y", "quat_z"],
    "gyro": ["gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s"],
    "specific_force": ["specific_force_x_m_s2", "specific_force_y_m_s2", "specific_force_z_m_s2"],
    "mag": ["mag_x_uT", "mag_y_uT", "mag_z_uT"],
    "accel_world": ["accel_world_e_m_s2", "accel_world_n_m_s2", "accel_world_u_m_s2"],
    "position": ["position_e_m", "position_n_m", "position_u_m"],
    "velocity": ["velocity_e_m_s", "velocity_n_m_s", "velocity_u_m_s"],
    "gyro_bias": ["gyro_bias_x_rad_s", "gyro_bias_y_rad_s", "gyro_bias_z_rad_s"],
}
EXTRA_UNITS = {"speed": "speed_mps", "track_position": "track_position_m", "reference_rate": "reference_rate_rad_s"}


def si_to_counts_fast(accel, gyro, mag, desc):
    """The device's quantisation and saturation (``headmon.device.si_to_counts``, vectorised there)."""
    return si_to_counts(accel, gyro, mag, desc)


def _seq(*parts):
    return np.random.default_rng(np.random.SeedSequence([int(p) & 0xFFFFFFFF for p in parts]))


def scenario_code(name: str) -> int:
    return zlib.crc32(name.encode())


from headmon.simulate.limits import RATE_MAX_HZ, RATE_MIN_HZ  # noqa: E402  (u32 millihertz in the header)


def check_rate(rate_hz):
    """Refuse a sample rate the device header (u32 millihertz) cannot carry exactly."""
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise ConfigError(f"--rate must be a number of Hz (got {rate_hz!r})") from None
    if not RATE_MIN_HZ <= r <= RATE_MAX_HZ:  # also NaN
        raise ConfigError(f"--rate {rate_hz!r} Hz is outside what the device header carries "
                          f"({RATE_MIN_HZ:g} to {RATE_MAX_HZ:.3f} Hz, a u32 in millihertz); the thesis's board: 100")
    if abs(r * 1000 - round(r * 1000)) > 1e-6 * max(1.0, r):
        raise ConfigError(f"--rate {rate_hz!r} Hz is not a whole number of millihertz, which the device header "
                          "stores; round it to 0.001 Hz")


class Session:
    """A simulated recording. See :func:`headmon.simulate.simulate` for the attributes.

    ``t_ns``, ``sample_index``, ``raw`` and ``truth`` are generated on first access and kept
    (a 24 h session's truth is ~2 GB in memory); :meth:`iter_chunks` and :func:`write_session`
    stream instead, one 131 220-sample chunk at a time, in bounded memory.
    """

    def __init__(self, scenario, seed: int, noise: bool = True, errors: bool = True,
                 packet_loss: float = 0.0, loss_burst: float = 2.0, corrupt_rate: float = 0.0,
                 start_time_ns: int | None = None, descriptor: DeviceDescriptor | None = None,
                 samples_per_file: int | None = None):
        self.scenario = scenario
        self.seed = int(seed)
        check_rate(scenario.rate_hz)
        self.descriptor = descriptor or DeviceDescriptor(device_id=f"SIM-{self.seed & 0xFFFFFFFF:08X}"[:16],
                                                          firmware_version="headmon-sim 0.1",
                                                          sample_rate_hz=float(scenario.rate_hz))
        if abs(self.descriptor.sample_rate_hz - scenario.rate_hz) > 1e-9:
            raise ConfigError(f"descriptor rate {self.descriptor.sample_rate_hz} Hz differs from the scenario's "
                              f"{scenario.rate_hz} Hz")
        self.sensor = SensorModel.draw(_seq(self.seed, DEVICE_STREAM), noise=noise, errors=errors)
        self.start_time_ns = int(START_TIME_NS if start_time_ns is None else start_time_ns)
        self.session_id = zlib.crc32(f"{scenario.name}:{self.seed}".encode()) & 0xFFFFFFFF
        if not 0 <= packet_loss < 1:
            raise ConfigError(f"--packet-loss (packet_loss) must be a fraction in [0, 1) (got {packet_loss!r})")
        if not 0 <= corrupt_rate < 0.1:
            raise ConfigError(f"--corrupt-rate (corrupt_rate) must be in [0, 0.1) per byte (got {corrupt_rate!r})")
        if not loss_burst >= 1:
            raise ConfigError(f"--loss-burst (loss_burst) must be >= 1 packet (got {loss_burst!r})")
        self.link = {"packet_loss": float(packet_loss), "loss_burst_packets": float(loss_burst),
                     "corrupt_byte_rate": float(corrupt_rate), "samples_per_packet": PACKET_SAMPLES}
        rate = scenario.rate_hz
        self.samples_per_file = int(samples_per_file or round(3600 * rate))
        self._cache: dict[str, Any] | None = None

    # ------------------------------------------------------------------ generation
    @property
    def n(self) -> int:
        return int(self.scenario.n_samples)

    def iter_chunks(self):
        """Yield dicts per chunk: ``i0, sample_index, t_ns, raw, truth`` (dict) and ``link``."""
        sc, sens = self.scenario, self.sensor
        rate = sc.rate_hz
        dt = 1.0 / rate
        code = scenario_code(sc.stream_name)
        state = np.zeros(3)
        earth = np.asarray(sc.earth_field, float)
        for ci, i0 in enumerate(range(0, self.n, CHUNK)):
            i1 = min(self.n, i0 + CHUNK)
            m = i1 - i0
            rng = _seq(self.seed, code, ci)
            idx = np.arange(i0, i1, dtype=np.int64)
            jit = rng.standard_normal(m) * sens.jitter_rms_ns
            t_rel = np.rint(idx * (dt * 1e9 * (1 + sens.clock_drift_ppm * 1e-6)) + jit).astype(np.int64)
            mo = sc.evaluate(t_rel / 1e9)
            q = mo["quat"]
            field = earth + (mo["field"] if mo.get("field") is not None else 0.0)
            if m > 1 and not np.any(mo["acc"]) and np.ndim(field) == 1 and (q == q[0]).all():
                # still for the whole chunk (static recordings): rotate once
                f = np.tile(specific_force(q[:1], mo["acc"][:1]), (m, 1))
                b = np.tile(magnetic_field(q[:1], field[None]), (m, 1))
            else:
                f = specific_force(q, mo["acc"])
                b = magnetic_field(q, np.broadcast_to(field, (m, 3)))
            bias, state = sens.bias_path(rng, m, dt, state)
            ma, mg, mm = sens.measure(f, mo["gyro"], b, bias, rng, rate)
            raw = si_to_counts_fast(ma, mg, mm, self.descriptor)
            link = self._link_chunk(ci, m)
            truth = {"quat": q, "gyro": mo["gyro"], "specific_force": f, "mag": b, "accel_world": mo["acc"],
                     "position": mo["pos"], "velocity": mo["vel"], "gyro_bias": bias}
            for k, v in mo.get("extra", {}).items():
                truth[k] = v
            truth["serial_received"] = link["received"]
            yield {"i0": i0, "sample_index": (idx & 0xFFFFFFFF).astype(np.uint32),
                   "t_ns": self.start_time_ns + t_rel, "raw": raw, "truth": truth, "link": link}

    def _link_chunk(self, ci, m):
        """Radio losses (whole packets, bursty) and corrupted bytes of one chunk."""
        rng = _seq(self.seed, scenario_code(self.scenario.stream_name), ci, 7)
        npk = -(-m // PACKET_SAMPLES)
        lost = np.zeros(npk, bool)
        p, burst = self.link["packet_loss"], self.link["loss_burst_packets"]
        if p > 0:
            starts = np.flatnonzero(rng.random(npk) < p / burst)
            lengths = rng.geometric(1.0 / burst, starts.size)
            for s, L in zip(starts, lengths):
                lost[s:s + L] = True
        sizes = np.full(npk, PACKET_BYTES)
        sizes[-1] = PACKET_BYTES - (npk * PACKET_SAMPLES - m) * 18
        nbytes = int(sizes.sum())
        pos = np.zeros(0, np.int64)
        val = np.zeros(0, np.uint8)
        if self.link["corrupt_byte_rate"] > 0:
            k = rng.binomial(nbytes, self.link["corrupt_byte_rate"])
            pos = np.sort(rng.choice(nbytes, size=k, replace=False)) if k else pos
            val = rng.integers(1, 256, size=pos.size).astype(np.uint8)  # XOR mask, never 0
        ends = np.cumsum(sizes)
        pk_of = np.searchsorted(ends, pos, side="right")
        corrupted = np.zeros(npk, bool)
        corrupted[pk_of] = True
        corrupted &= ~lost
        ok = ~lost & ~corrupted
        received = np.repeat(ok, PACKET_SAMPLES)[:m]
        return {"lost": lost, "corrupted": corrupted, "pos": pos, "val": val, "received": received,
                "sizes": sizes}

    def _materialise(self):
        if self._cache is not None:
            return self._cache
        parts = list(self.iter_chunks())
        cat: dict[str, Any] = {}
        cat["t_ns"] = np.concatenate([c["t_ns"] for c in parts])
        cat["sample_index"] = np.concatenate([c["sample_index"] for c in parts])
        cat["raw"] = np.concatenate([c["raw"] for c in parts])
        truth = {}
        for k, v0 in parts[0]["truth"].items():
            if isinstance(v0, Categorical):
                truth[k] = Categorical(np.concatenate([c["truth"][k].codes for c in parts]), v0.categories).to_numpy()
            else:
                truth[k] = np.concatenate([c["truth"][k] for c in parts])
        cat["truth"] = truth
        cat["link_stats"] = _link_stats([c["link"] for c in parts])
        self._cache = cat
        return cat

    # ------------------------------------------------------------------ public view
    @property
    def t_ns(self):
        return self._materialise()["t_ns"]

    @property
    def sample_index(self):
        return self._materialise()["sample_index"]

    @property
    def raw(self):
        return self._materialise()["raw"]

    @property
    def truth(self):
        return self._materialise()["truth"]

    @property
    def rate_hz(self):
        return self.scenario.rate_hz

    @property
    def truth_meta(self) -> dict:
        meta = {
            "format": "headmon-simulate-truth/1",
            "scenario": self.scenario.name,
            "seed": self.seed,
            "n_samples": self.n,
            "rate_hz": self.scenario.rate_hz,
            "start_time_ns": self.start_time_ns,
            "session_id": self.session_id,
            "device": self.descriptor.to_dict(),
            "frames": {"body": "FLU (x forward, y left, z up)", "world": "ENU", "quat": "sensor-to-ENU, w,x,y,z",
                       "gravity_enu_m_s2": [0.0, 0.0, -9.80665]},
            "time": {"t_ns": "true sample instants (reference clock); the device's files assume "
                             "start_time_ns + sample_index / rate_hz (nominal)",
                     "clock_drift_ppm": self.sensor.clock_drift_ppm,
                     "jitter_rms_ns": self.sensor.jitter_rms_ns},
            "earth_field_enu_uT": list(map(float, self.scenario.earth_field)),
            "sensor": self.sensor.to_meta(self.scenario.rate_hz),
            "inverse_model": {
                "doc": "f = S_a^-1 (accel - o_a); w = S_g^-1 (gyro - gyro_bias(t)); B = S_m^-1 (mag - h_m), "
                       "with accel, gyro, mag = headmon.device.counts_to_si(raw, descriptor) and gyro_bias(t) "
                       "the truth column; headmon.simulate.sensor.invert(truth_meta['sensor'], ...) does it",
                "residual": "white noise (sensor.*.noise_sd), quantisation (+-0.5 LSB) and saturation at full scale",
            },
            "link": dict(self.link),
        }
        if self._cache is not None:
            meta["link"].update(self._cache["link_stats"])
        meta.update(_with_times(self.scenario.meta, self.start_time_ns, self.scenario.rate_hz,
                                self.sensor.clock_drift_ppm))
        return meta


def _with_times(x, start_ns, rate, drift_ppm):
    """Copy of scenario meta where every ``t_start_s``/``t_end_s`` also appears as ``*_ns``
    (true time) and ``sample_start``/``sample_end`` (first sample at or after it)."""
    if isinstance(x, dict):
        out = {k: _with_times(v, start_ns, rate, drift_ppm) for k, v in x.items()}
        for key in ("t_start", "t_end"):
            if f"{key}_s" in x:
                ts = float(x[f"{key}_s"])
                out[f"{key}_ns"] = int(start_ns + round(ts * 1e9))
                out["sample_" + key[2:]] = int(np.ceil(ts * rate / (1 + drift_ppm * 1e-6) - 1e-9))
        return out
    if isinstance(x, list):
        return [_with_times(v, start_ns, rate, drift_ppm) for v in x]
    return x


def _link_stats(links):
    sent = sum(len(l["lost"]) for l in links)
    lost = sum(int(l["lost"].sum()) for l in links)
    corr = sum(int(l["corrupted"].sum()) for l in links)
    nbytes = sum(int(len(l["pos"])) for l in links)
    return {"packets_sent": sent, "packets_lost": lost, "packets_corrupted": corr,
            "bytes_corrupted_total": nbytes}


# ---------------------------------------------------------------------- writing
class _Atomic:
    """Files written under temporary names in their target folder, renamed at commit() (the
    temporary files and the rename are :mod:`headmon.mcapio.outputs`'s, as for every stage)."""

    def __init__(self):
        self.pending = []

    def open(self, path: Path) -> tuple[BinaryIO, Path]:
        from headmon.mcapio import temporary_beside
        tmp = temporary_beside(path)
        fh = open(tmp, "wb")
        self.pending.append((tmp, path))
        return fh, tmp

    def commit(self):
        from headmon.mcapio import publish
        for tmp, path in self.pending:
            publish(tmp, path)
        self.pending = []

    def abort(self):
        for tmp, _ in self.pending:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        self.pending = []


class _SdWriter:
    """Streams the SD-card log: one 512-byte header per file, then 512-byte blocks; a new file
    every ``samples_per_file`` samples (block sequence numbers continue across files) —
    byte-identical to ``headmon.device.sdlog.encode_log(raw, ..., samples_per_file=...)``."""

    def __init__(self, sd_dir: Path, atomic: _Atomic, desc, start_time_ns, session_id, samples_per_file):
        from headmon.device import sdlog
        self.sdlog = sdlog
        self.dir, self.atomic, self.desc = sd_dir, atomic, desc
        self.start_time_ns, self.session_id = start_time_ns, session_id
        per = samples_per_file
        self.per = max(sdlog.SAMPLES_PER_BLOCK, -(-per // sdlog.SAMPLES_PER_BLOCK) * sdlog.SAMPLES_PER_BLOCK)
        self.fh: BinaryIO | None = None
        self.in_file = 0
        self.file_index = -1
        self.seq = 0
        self.names: list[str] = []

    def _next_file(self) -> BinaryIO:
        """Close the log file being written and open the next, with its header; return it."""
        if self.fh:
            self.fh.close()
        self.file_index += 1
        name = f"log{self.file_index:04d}.hmlog"
        self.names.append(name)
        fh, _ = self.atomic.open(self.dir / name)
        self.fh = fh
        hdr = self.sdlog.LogHeader(descriptor=self.desc, session_id=self.session_id, file_index=self.file_index,
                                   start_time_ns=self.start_time_ns, first_block_seq=self.seq,
                                   flags=self.sdlog.FLAG_TIME_SYNCED)
        fh.write(hdr.pack())
        self.in_file = 0
        return fh

    def write(self, raw, first_index):
        pos = 0
        while pos < len(raw):
            fh = self._next_file() if self.fh is None or self.in_file >= self.per else self.fh
            take = min(len(raw) - pos, self.per - self.in_file)
            part = raw[pos:pos + take]
            fh.write(self.sdlog.encode_blocks(part, first_index + pos, self.seq))
            self.seq += -(-take // self.sdlog.SAMPLES_PER_BLOCK)
            self.in_file += take
            pos += take

    def close(self):
        fh = self._next_file() if self.fh is None else self.fh   # an empty session still has its header
        fh.close()


def encode_samples_fast(raw, first_sample_index=0, seq_start=0):
    """SAMPLES packets of 10 samples (``headmon.device.protocol.encode_sample_stream``, vectorised there)."""
    from headmon.device.protocol import encode_sample_stream
    return encode_sample_stream(raw, first_sample_index, seq_start, PACKET_SAMPLES)


def _prefetch(iterator, depth=2):
    """Iterate ``iterator`` in a background thread, ``depth`` items ahead: the next chunk is
    simulated while this one is encoded and written (numpy, zstd and file I/O release the
    GIL, so the two overlap on a 2-core machine). Order and content are unchanged."""
    import queue
    import threading
    q: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def run():
        try:
            for item in iterator:
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as e:  # re-raised in the consumer
            q.put(e)

    th = threading.Thread(target=run, name="headmon-simulate", daemon=True)
    th.start()
    try:
        while True:
            item = q.get()
            if item is done:
                break
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        th.join(timeout=5)


def _serial_bytes(chunk, seq_start):
    """The chunk's SAMPLES packets as the host captured them: lost packets missing, corrupted
    bytes XOR-ed."""
    link = chunk["link"]
    data = np.frombuffer(encode_samples_fast(chunk["raw"], first_sample_index=int(chunk["i0"]),
                                             seq_start=seq_start), dtype=np.uint8).copy()
    if link["pos"].size:
        data[link["pos"]] ^= link["val"]
    if link["lost"].any():
        keep = np.repeat(~link["lost"], link["sizes"])
        data = data[keep]
    return data.tobytes()


def truth_table(chunk, float32=False):
    """A pyarrow Table of one chunk's per-sample truth (``float32``: store floats as float32)."""
    import pyarrow as pa
    cols = {"t_ns": pa.array(chunk["t_ns"], pa.int64()),
            "sample_index": pa.array(chunk["sample_index"], pa.uint32())}
    tr = chunk["truth"]
    for key in VECTOR_TRUTH:
        v = tr[key]
        for j, name in enumerate(TRUTH_COLUMNS[key]):
            cols[name] = pa.array(np.ascontiguousarray(v[:, j], dtype=np.float32 if float32 else np.float64))
    for key, v in tr.items():
        if key in TRUTH_COLUMNS:
            continue
        name = EXTRA_UNITS.get(key, key)
        if isinstance(v, Categorical):
            cols[name] = pa.DictionaryArray.from_arrays(pa.array(v.codes, pa.int32()),
                                                        pa.array(v.categories or [""], pa.string()))
            continue
        v = np.asarray(v)
        if float32 and v.dtype == np.float64:
            v = v.astype(np.float32)
        cols[name] = pa.array(v)
    return pa.table(cols)


UNITS_META = {
    "t_ns": "ns since the Unix epoch (true sample instant)", "quat": "sensor-to-ENU unit quaternion (w,x,y,z)",
    "gyro": "rad/s, sensor frame (FLU)", "specific_force": "m/s^2, sensor frame", "mag": "uT, sensor frame",
    "accel_world": "m/s^2, ENU, gravity-free", "position": "m, ENU", "velocity": "m/s, ENU",
    "gyro_bias": "rad/s, the sensor's true gyro bias (measured frame, nominal SI)",
    "speed_mps": "m/s along the track", "track_position_m": "m along the skating line from the start line",
    "reference_rate_rad_s": "rad/s, turntable reference (rate about the table axis)",
    "serial_received": "true when the sample's radio packet reached serial.cap intact",
}


def write_session(sess: Session, out_dir, csv: bool = False, truth_float32: bool = False) -> dict:
    """Write ``sess`` to ``out_dir``: ``sd/log*.hmlog`` (SD-card log), ``serial.cap`` (radio
    capture), ``truth.parquet`` (per-sample truth), ``truth.json`` (``truth_meta``) and, with
    ``csv=True``, ``session.csv`` (x-io style columns, nominal SI; slow for long sessions).
    ``truth_float32`` halves truth.parquet (floats as float32). Streams chunk by chunk;
    every file appears only when complete. Returns ``{"files": [...], "n_samples": ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    atomic = _Atomic()
    try:
        w = _SessionFiles(sess, out, atomic, csv, truth_float32)
        for chunk in _prefetch(sess.iter_chunks()):
            w.write(chunk)
        w.close()
        meta = sess.truth_meta
        meta["link"].update(_link_stats(w.links))
        meta["files"] = {"sd": [f"sd/{n}" for n in w.sd.names], "serial": "serial.cap", "truth": "truth.parquet"}
        if w.ref_fh is not None:
            meta["files"]["reference"] = "reference.csv"
        jf, _ = atomic.open(out / "truth.json")
        jf.write((json.dumps(jsonable(meta), indent=1, sort_keys=True) + "\n").encode())
        jf.close()
        w.remove_stale()
        atomic.commit()
    except BaseException:
        atomic.abort()
        raise
    files = [str(out / f) for f in meta["files"]["sd"]] + [str(out / "serial.cap"), str(out / "truth.parquet"),
                                                          str(out / "truth.json")]
    if csv:
        files.append(str(out / "session.csv"))
    if w.ref_fh is not None:
        files.append(str(out / "reference.csv"))
    return {"files": files, "n_samples": sess.n, "duration_s": sess.n / sess.rate_hz, "link": meta["link"]}


class _SessionFiles:
    """The files of one session as :func:`write_session` streams it, chunk by chunk, each through
    ``atomic``: the SD log, serial.cap (opening with the device-info packet), truth.parquet,
    session.csv (``csv``) and a turntable's reference.csv (opened at its first chunk); and the
    radio link's losses per chunk (``links``)."""

    def __init__(self, sess: Session, out: Path, atomic: _Atomic, csv: bool, truth_float32: bool):
        from headmon.device.protocol import PacketType, device_info_payload, encode_packet

        self.sess, self.out, self.atomic, self.truth_float32 = sess, out, atomic, truth_float32
        self.sd = _SdWriter(out / "sd", atomic, sess.descriptor, sess.start_time_ns, sess.session_id,
                            sess.samples_per_file)
        self.ser, _ = atomic.open(out / "serial.cap")
        self.ser.write(encode_packet(PacketType.DEVICE_INFO, device_info_payload(sess.descriptor, 0, 0x02), seq=0))
        self.tr_fh, _ = atomic.open(out / "truth.parquet")
        self.csv_fh = atomic.open(out / "session.csv")[0] if csv else None
        self.ref_fh: BinaryIO | None = None
        self.writer: TableWriter | None = None   # the truth table's, made at the first chunk
        self.links: list[dict] = []

    def write(self, chunk: dict) -> None:
        """One chunk of :meth:`Session.iter_chunks` into every file."""
        import pyarrow as pa
        from headmon.mcapio import TableWriter

        self.sd.write(chunk["raw"], chunk["i0"])
        self.ser.write(_serial_bytes(chunk, 1 + chunk["i0"] // PACKET_SAMPLES))
        table = truth_table(chunk, float32=self.truth_float32)
        if self.writer is None:
            self.writer = TableWriter(
                self.tr_fh, UNITS_META, {"headmon": "simulate truth"},
                use_dictionary=lambda s: [f.name for f in s if pa.types.is_dictionary(f.type)],
                use_byte_stream_split=lambda s: [f.name for f in s if pa.types.is_floating(f.type)])
        self.writer.write({name: table[name] for name in table.column_names})
        if self.csv_fh is not None:
            _write_csv(self.csv_fh, chunk, self.sess, header=chunk["i0"] == 0)
        if "turntable" in self.sess.scenario.meta:
            if self.ref_fh is None:
                self.ref_fh = self.atomic.open(self.out / "reference.csv")[0]
                self.ref_fh.write(b"t_ns,sample_index,reference_rate_rad_s,reference_axis\n")
            _write_reference(self.ref_fh, chunk)
        self.links.append({k: chunk["link"][k] for k in ("lost", "corrupted", "pos")})

    def close(self) -> None:
        """Every file finished (still under its temporary name)."""
        if self.writer is not None:
            self.writer.close()
        self.tr_fh.close()
        self.sd.close()
        self.ser.close()
        if self.csv_fh is not None:
            self.csv_fh.close()
        if self.ref_fh is not None:
            self.ref_fh.close()

    def remove_stale(self) -> None:
        """A shorter rerun into the same folder must not leave stale log files behind, nor a
        session.csv or reference.csv this session does not write."""
        for old in (self.out / "sd").glob("log*.hmlog"):
            if old.name not in self.sd.names:
                old.unlink()
        for name, written in (("session.csv", self.csv_fh is not None), ("reference.csv", self.ref_fh is not None)):
            if not written and (self.out / name).exists():
                (self.out / name).unlink()


def _write_csv(fh, chunk, sess, header):
    from headmon.device import counts_to_si
    a, g, m = counts_to_si(chunk["raw"], sess.descriptor)
    t = chunk["sample_index"].astype(np.float64) / sess.rate_hz
    if header:
        fh.write(b"Time (s),Gyroscope X (deg/s),Gyroscope Y (deg/s),Gyroscope Z (deg/s),"
                 b"Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g),"
                 b"Magnetometer X (uT),Magnetometer Y (uT),Magnetometer Z (uT)\n")
    arr = np.column_stack([t, np.degrees(g), a / 9.80665, m])
    lines = "\n".join(",".join(f"{x:.6g}" for x in row) for row in arr)
    fh.write(lines.encode() + b"\n")


def _write_reference(fh, chunk):
    tr = chunk["truth"]
    ax = tr["reference_axis"]
    axis = np.array(ax.categories)[ax.codes] if isinstance(ax, Categorical) else np.asarray(ax)
    rows = zip(chunk["t_ns"].tolist(), chunk["sample_index"].tolist(), tr["reference_rate"].tolist(), axis.tolist())
    fh.write("".join(f"{t},{i},{r:.9g},{a}\n" for t, i, r, a in rows).encode())


def read_reference(out_dir):
    """The turntable reference of a written calibration session folder:
    ``(t_ns (N,) int64, sample_index (N,) uint32, rate (N,) rad/s, axis (N,) str)``, where
    ``axis`` names the sensor axis on the table axis ("" when the table is still)."""
    import pyarrow.parquet as pq
    tab = pq.read_table(Path(out_dir) / "truth.parquet",
                        columns=["t_ns", "sample_index", "reference_rate_rad_s", "reference_axis"])
    axis = tab.column("reference_axis")
    axis = axis.cast(axis.type.value_type) if hasattr(axis.type, "value_type") else axis
    return (tab.column("t_ns").to_numpy(), tab.column("sample_index").to_numpy(),
            tab.column("reference_rate_rad_s").to_numpy(), axis.to_numpy(zero_copy_only=False))


def read_truth(out_dir):
    """``(truth, truth_meta)`` of a written session folder: truth as in ``Session.truth``
    (vectors stacked back to (N, 3)/(N, 4)) plus ``t_ns`` and ``sample_index``."""
    import pyarrow.parquet as pq
    out = Path(out_dir)
    tab = pq.read_table(out / "truth.parquet")
    truth = {"t_ns": tab.column("t_ns").to_numpy(), "sample_index": tab.column("sample_index").to_numpy()}
    for key, names in TRUTH_COLUMNS.items():
        truth[key] = np.column_stack([tab.column(n).to_numpy() for n in names])
    inv = {v: k for k, v in EXTRA_UNITS.items()}
    done = {"t_ns", "sample_index"} | {n for v in TRUTH_COLUMNS.values() for n in v}
    for name in tab.column_names:
        if name in done:
            continue
        col = tab.column(name)
        if hasattr(col.type, "value_type"):
            col = col.cast(col.type.value_type)
        truth[inv.get(name, name)] = col.to_numpy(zero_copy_only=False)
    meta = json.loads((out / "truth.json").read_text())
    return truth, meta
