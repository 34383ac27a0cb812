"""A small writer of Axivity .cwa files (AX3: accelerometer, packed or unpacked; AX6:
gyroscope + accelerometer), for tests and benchmarks: the layout of OpenMovement's
``cwa.h`` as :mod:`headmon.ingest.formats.cwa` reads it (a 1024-byte "MD" header, then
512-byte "AX" sectors whose 16-bit words sum to zero).

>>> w = CwaWriter("rec.cwa", rate_hz=100, gyro=True, start_s=1_700_000_000)
>>> w.write(accel_g, gyro_dps)      # (N, 3) each, any number of calls
>>> w.close()

Time stamps: each sector carries the RTC's whole second, the index (``timestampOffset``)
of the sample at which it holds, and, with ``fractional=True``, the fraction of that second
in the top-bit-flagged device-id field (with the firmware's backward-compatible shim of
the offset). ``clock_ppm`` runs the device's clock fast or slow against the nominal rate.
Without ``fractional``, the start must be a whole second and the rate a divisor of whole
seconds' samples, so that a whole second falls on a sample (as readers that ignore the
fraction, such as scikit-digital-health's, then time each sample exactly).
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

SECTOR = 512
RATE_CODES = {3200 / (1 << (15 - c)): c for c in range(6, 16)}   # 6.25 .. 3200 Hz


def pack_time(unix_s: np.ndarray) -> np.ndarray:
    """Whole Unix seconds -> the packed RTC value (YYYYYYMM MMDDDDDh hhhhmmmm mmssssss)."""
    s = np.asarray(unix_s, np.int64)
    dt = s.astype("datetime64[s]")
    month0 = dt.astype("datetime64[M]")
    y = month0.astype(np.int64) // 12 + 1970
    mo = month0.astype(np.int64) % 12 + 1
    d = (dt.astype("datetime64[D]") - month0.astype("datetime64[D]")).astype(np.int64) + 1
    sod = s % 86400
    return ((((y - 2000) & 0x3F) << 26) | (mo << 22) | (d << 17) | ((sod // 3600) << 12)
            | (((sod // 60) % 60) << 6) | (sod % 60)).astype(np.uint32)


class CwaWriter:
    """Write a .cwa file (module docstring); samples in g and deg/s."""

    def __init__(self, path, rate_hz: float = 100.0, gyro: bool = False, packed: bool = False,
                 start_s: float = 1_700_000_000.0, device_id: int = 12345, session_id: int = 4321,
                 accel_range_g: int | None = None, gyro_range_dps: int = 2000, fractional: bool = True,
                 clock_ppm: float = 0.0, annotation: str = "_sc=S01&_p=head"):
        if rate_hz not in RATE_CODES:
            raise ValueError(f"rate {rate_hz} Hz: a .cwa rate is 3200/2^k Hz ({sorted(RATE_CODES)})")
        if packed and gyro:
            raise ValueError("packed sectors hold three axes (AX3 accelerometer) only")
        self.path, self.rate, self.gyro, self.packed = Path(path), float(rate_hz), gyro, packed
        self.start_s, self.fractional, self.ppm = float(start_s), fractional, float(clock_ppm)
        self.device_id, self.session_id = int(device_id), int(session_id)
        self.channels = 6 if gyro else 3
        self.spb = 120 if packed else 480 // (2 * self.channels)
        accel_range_g = accel_range_g or (16 if gyro else 8)      # as the AX6 and AX3 ship
        range_bits = {16: 0, 8: 1, 4: 2, 2: 3}[accel_range_g]
        self.rate_code = (range_bits << 6) | RATE_CODES[self.rate]
        self.gyro_n = {2000: 2, 1000: 3, 500: 4, 250: 5, 125: 6}[gyro_range_dps]
        # AX6: 16-bit accel at 1/2048 g (scale bits 3) and the gyro range in the light word's bits
        self.accel_unit = 256 if not gyro else 2048
        self.light_hi = (((3 if gyro else 0) << 13) | ((self.gyro_n if gyro else 0) << 10))
        self.gyro_unit = 32768.0 / gyro_range_dps
        self.f = open(self.path, "wb")
        self.f.write(self._header(annotation))
        self.pending_a = np.empty((0, 3))
        self.pending_g = np.empty((0, 3))
        self.seq = 0
        self.samples = 0

    def _header(self, annotation: str) -> bytes:
        h = bytearray(b"\xff" * 1024)
        hw = 0x64 if self.gyro else 0x17
        struct.pack_into("<2sHBHIHIII", h, 0, b"MD", 1020, hw, self.device_id & 0xFFFF, self.session_id,
                         (self.device_id >> 16) & 0xFFFF, 0, 0xFFFFFFFF, 0)
        h[26] = 0
        h[35] = self.gyro_n if self.gyro else 0xFF
        h[36] = self.rate_code
        struct.pack_into("<I", h, 37, int(pack_time(np.array([int(self.start_s)]))[0]))
        h[41] = 47
        ann = annotation.encode("ascii")[:448]
        h[64:512] = ann + b" " * (448 - len(ann))
        return bytes(h)

    def sample_time_s(self, index) -> np.ndarray:
        """The true time (s) of sample ``index`` by the device's clock model."""
        return self.start_s + np.asarray(index, np.float64) / self.rate * (1.0 - self.ppm * 1e-6)

    def write(self, accel_g, gyro_dps=None) -> None:
        a = np.asarray(accel_g, np.float64).reshape(-1, 3)
        self.pending_a = np.concatenate([self.pending_a, a])
        if self.gyro:
            self.pending_g = np.concatenate([self.pending_g, np.asarray(gyro_dps, np.float64).reshape(-1, 3)])
        n_full = len(self.pending_a) // self.spb
        if n_full:
            k = n_full * self.spb
            self._sectors(self.pending_a[:k], self.pending_g[:k] if self.gyro else None, self.spb)
            self.pending_a = self.pending_a[k:]
            self.pending_g = self.pending_g[k:] if self.gyro else self.pending_g

    def close(self) -> None:
        if len(self.pending_a):
            n = len(self.pending_a)
            pad = self.spb - n
            a = np.concatenate([self.pending_a, np.zeros((pad, 3))])
            g = np.concatenate([self.pending_g, np.zeros((pad, 3))]) if self.gyro else None
            self._sectors(a, g, self.spb, last_count=n)
            self.pending_a = np.empty((0, 3))
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- encoding ---------------------------------------------------------------------------------

    def _counts(self, a, g):
        spb = self.spb
        n_sec = len(a) // spb
        if self.packed:
            v = np.rint(a * 256).astype(np.int64)
            e = np.zeros(len(v), np.int64)
            for k in range(1, 4):     # the smallest exponent at which all three axes fit 10 bits
                big = np.any((v >> (k - 1)) > 511, axis=1) | np.any((v >> (k - 1)) < -512, axis=1)
                e += big
            m = np.clip(v >> e[:, None], -512, 511) & 0x3FF
            word = (m[:, 0] | (m[:, 1] << 10) | (m[:, 2] << 20) | (e << 30)).astype(np.uint32)
            return word.reshape(n_sec, spb).view(np.uint8).reshape(n_sec, 480)
        acc = np.clip(np.rint(a * self.accel_unit), -32768, 32767).astype("<i2")
        if self.gyro:
            gyr = np.clip(np.rint(g * self.gyro_unit), -32768, 32767).astype("<i2")
            vals = np.concatenate([gyr, acc], axis=1)      # AX6 order: gyro, then accel
        else:
            vals = acc
        out = np.zeros((n_sec, 480), np.uint8)
        body = vals.reshape(n_sec, spb * self.channels).view(np.uint8)
        out[:, :body.shape[1]] = body
        return out

    def _sectors(self, a, g, spb, last_count=None):
        n_sec = len(a) // spb
        payload = self._counts(a, g)
        seq = self.seq + np.arange(n_sec, dtype=np.int64)
        first = seq * spb
        # the RTC's time at each sector's first sample (the anchor); whole second + fraction
        t = self.sample_time_s(first)
        if self.fractional:
            whole = np.floor(t).astype(np.int64)
            frac16 = np.minimum(np.rint((t - whole) * 65536).astype(np.int64), 65535) & 0xFFFE
            dev = (0x8000 | (frac16 >> 1)).astype(np.uint16)
            offset = -((frac16 * int(self.rate)) >> 16)            # the firmware's backward-compatible shim
        else:
            if self.start_s != int(self.start_s) or self.ppm:
                raise ValueError("without fractional time stamps the clock must be ideal from a whole second")
            per_s = int(self.rate)
            near = np.rint(first / per_s).astype(np.int64) * per_s       # the nearest whole-second sample
            whole = int(self.start_s) + near // per_s
            offset = near - first
            dev = np.full(n_sec, self.device_id & 0x7FFF, np.uint16)
        counts = np.full(n_sec, spb, np.uint16)
        if last_count is not None:
            counts[-1] = last_count
        sec = np.zeros((n_sec, SECTOR), np.uint8)
        hdr = np.zeros(n_sec, dtype=np.dtype([
            ("h", "<u2"), ("len", "<u2"), ("dev", "<u2"), ("sess", "<u4"), ("seq", "<u4"), ("ts", "<u4"),
            ("light", "<u2"), ("temp", "<u2"), ("ev", "u1"), ("bat", "u1"), ("rate", "u1"), ("axbps", "u1"),
            ("off", "<i2"), ("count", "<u2")]))
        hdr["h"], hdr["len"], hdr["dev"], hdr["sess"] = 0x5841, 508, dev, self.session_id
        hdr["seq"], hdr["ts"] = seq.astype(np.uint32), pack_time(whole)
        hdr["light"] = self.light_hi | (300 + (seq % 50))
        hdr["temp"], hdr["bat"], hdr["rate"] = 260, 190, self.rate_code
        hdr["axbps"] = (self.channels << 4) | (0 if self.packed else 2)
        hdr["off"], hdr["count"] = offset.astype(np.int16), counts
        sec[:, :30] = hdr.view(np.uint8).reshape(n_sec, 30)
        sec[:, 30:510] = payload
        words = sec.view("<u2")
        total = words[:, :255].sum(axis=1, dtype=np.uint16)
        words[:, 255] = (-total.astype(np.int64)) & 0xFFFF
        self.f.write(sec.tobytes())
        self.seq += n_sec
        self.samples += n_sec * spb if last_count is None else (n_sec - 1) * spb + last_count


def write_cwa(path, n_samples: int = 6000, gyro: bool = True, packed: bool = False, rate_hz: float = 100.0,
              seed: int = 0, **kw) -> CwaWriter:
    """A head-like recording (gravity on a slowly turning head, noise, a gyro that agrees) of
    ``n_samples`` into ``path``; returns the (closed) writer, whose fields tell how it was made."""
    rng = np.random.default_rng(seed)
    w = CwaWriter(path, rate_hz=rate_hz, gyro=gyro, packed=packed, **kw)
    step = 1 << 16
    for s in range(0, n_samples, step):
        n = min(step, n_samples - s)
        a, g = head_motion(s, n, rate_hz, rng)
        w.write(a, g if gyro else None)
    w.close()
    return w


def head_motion(first: int, n: int, rate_hz: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """``n`` samples from ``first`` of a head nodding and turning: accel in g, gyro in deg/s."""
    t = (first + np.arange(n)) / rate_hz
    pitch = 0.3 * np.sin(2 * np.pi * 0.2 * t)
    roll = 0.2 * np.sin(2 * np.pi * 0.07 * t + 1.0)
    a = np.stack([-np.sin(pitch), np.sin(roll) * np.cos(pitch), np.cos(roll) * np.cos(pitch)], axis=1)
    a += rng.normal(0, 0.01, a.shape)
    g = np.stack([np.degrees(0.2 * 2 * np.pi * 0.07 * np.cos(2 * np.pi * 0.07 * t + 1.0)),
                  np.degrees(0.3 * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t)),
                  5.0 * np.sin(2 * np.pi * 0.03 * t)], axis=1) + rng.normal(0, 0.3, (n, 3))
    return a, g


def from_mcap(raw_mcap, out, gyro: bool = True, **kw) -> CwaWriter:
    """The /imu of a raw.mcap (SI) written as an AX6 (``gyro``) or AX3 .cwa, timed from its
    first sample (rounded down to a whole second): a simulated session as an Axivity file."""
    from headmon.mcapio import StageFile
    f = StageFile(raw_mcap)
    w: CwaWriter | None = None
    for b in f.iter_batches("/imu", batch_size=1 << 18):
        if w is None:
            w = CwaWriter(out, gyro=gyro, start_s=float(int(b["log_time"][0]) // 10**9), **kw)
        w.write(b["accel"] / 9.80665, np.degrees(b["gyro"]) if gyro else None)
    if w is None:
        raise ValueError(f"{raw_mcap}: /imu holds no samples: no .cwa written")
    w.close()
    return w


if __name__ == "__main__":   # python -m headmon.ingest.cwa_writer raw.mcap out.cwa [--ax3]
    import sys
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if len(args) != 2:
        sys.exit("usage: python -m headmon.ingest.cwa_writer RAW.mcap OUT.cwa [--ax3] [--packed]")
    w = from_mcap(args[0], args[1], gyro="--ax3" not in sys.argv, packed="--packed" in sys.argv)
    print(f"{args[1]}: {w.samples} samples, {w.seq} sectors")
