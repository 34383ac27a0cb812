"""The device description shared by the SD-card log header and the DEVICE_INFO packet.

Layout (88 bytes, little-endian; ``schemas/device-protocol.md`` section "Device descriptor"):

====== ====== ===================== =================================================
offset size   field                 meaning
====== ====== ===================== =================================================
0      16     device_id             ASCII, NUL-padded (e.g. the STM32 unique id in hex)
16     16     firmware_version      ASCII, NUL-padded
32     2      protocol_version      u16, packet protocol version (1)
34     2      log_format_version    u16, SD-log format version (1)
36     4      sample_rate_mhz       u32, sample rate in millihertz (100000 = 100 Hz)
40     2      accel_range_g         u16, accelerometer full scale, g
42     2      mag_range_mgauss      u16, magnetometer full scale, milligauss
44     6      gyro_range_dps        3 x u16, gyroscope full scale per axis, deg/s
50     2      reserved              zero
52     12     accel_sens            3 x f32, m/s^2 per LSB
64     12     gyro_sens             3 x f32, rad/s per LSB
76     12     mag_sens              3 x f32, microtesla per LSB
====== ====== ===================== =================================================

The nominal sensitivities of the thesis's board (iNEMO STEVAL-MKI062V2, thesis §2.2.2):
LSM303DLH accelerometer at +-8 g, 3.9 mg/LSB (12-bit data); LPR430AL (roll, pitch,
+-1200 deg/s) and LPR430AH (yaw, +-300 deg/s; the thesis's names for the two gyroscopes)
analog gyroscopes on the STM32F103's 12-bit ADC centred at zero, so full scale over 2048
counts; LSM303DLH magnetometer at +-1.3 gauss, 1100 LSB/gauss (x, y) and 980 LSB/gauss (z).
Calibration (headmon calibrate) corrects what the nominal values get wrong.

Resolution: the thesis (§2.2.2 and Table 2.2, citing the iNEMO data brief [24]) gives the
accelerometer "14-bit fixed point accuracy" and the gyroscopes 14 bits. We use 12 bits for
both, as the parts give them: the LSM303DLH datasheet's sensitivity at +-8 g is 3.9 mg/digit,
i.e. 4096 levels over 16 g, delivered left-justified in 16-bit output registers (the low 4
bits are zero; the firmware shifts them out), and the analog gyroscopes are read by the
microcontroller's 12-bit ADC. The thesis's 14 is the board brief's figure, not what a sample
holds; the counts in a log and these sensitivities are the 12-bit ones.
"""
from __future__ import annotations

import struct
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from headmon.errors import InputError

DESCRIPTOR_STRUCT = struct.Struct("<16s16sHHIHH3HH3f3f3f")
DESCRIPTOR_SIZE = DESCRIPTOR_STRUCT.size  # 88
assert DESCRIPTOR_SIZE == 88

G = 9.80665
DEG = np.pi / 180.0


def _f32(*values):
    return tuple(float(np.float32(v)) for v in values)


@dataclass(frozen=True)
class DeviceDescriptor:
    """What a recording needs to be self-describing (see module docstring for the bytes)."""

    device_id: str = "HM-0001"
    firmware_version: str = "headmon-fw 0.1.0"
    protocol_version: int = 1
    log_format_version: int = 1
    sample_rate_hz: float = 100.0
    accel_range_g: int = 8
    mag_range_gauss: float = 1.3
    gyro_range_dps: tuple = (1200, 1200, 300)
    # Stored as float32 on the device; rounded here so that a descriptor survives pack/unpack.
    accel_sens: tuple = _f32(0.0039 * G, 0.0039 * G, 0.0039 * G)  # m/s^2 per LSB
    gyro_sens: tuple = _f32(1200 / 2048 * DEG, 1200 / 2048 * DEG, 300 / 2048 * DEG)  # rad/s per LSB
    mag_sens: tuple = _f32(100 / 1100, 100 / 1100, 100 / 980)  # uT per LSB (1 gauss = 100 uT)
    extra: dict = field(default_factory=dict, compare=False)

    def pack(self) -> bytes:
        return DESCRIPTOR_STRUCT.pack(
            self.device_id.encode("ascii")[:16],
            self.firmware_version.encode("ascii")[:16],
            self.protocol_version,
            self.log_format_version,
            int(round(self.sample_rate_hz * 1000)),
            int(self.accel_range_g),
            int(round(self.mag_range_gauss * 1000)),
            *[int(v) for v in self.gyro_range_dps],
            0,
            *self.accel_sens,
            *self.gyro_sens,
            *self.mag_sens,
        )

    @classmethod
    def unpack(cls, data: bytes) -> "DeviceDescriptor":
        if len(data) < DESCRIPTOR_SIZE:
            raise InputError(f"device descriptor needs {DESCRIPTOR_SIZE} bytes, got {len(data)}")
        v = DESCRIPTOR_STRUCT.unpack_from(data)
        return cls(
            device_id=v[0].rstrip(b"\0").decode("ascii", "replace"),
            firmware_version=v[1].rstrip(b"\0").decode("ascii", "replace"),
            protocol_version=v[2],
            log_format_version=v[3],
            sample_rate_hz=v[4] / 1000.0,
            accel_range_g=v[5],
            mag_range_gauss=v[6] / 1000.0,
            gyro_range_dps=tuple(v[7:10]),
            accel_sens=tuple(float(x) for x in v[11:14]),
            gyro_sens=tuple(float(x) for x in v[14:17]),
            mag_sens=tuple(float(x) for x in v[17:20]),
        )

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("extra", None)
        for k in ("gyro_range_dps", "accel_sens", "gyro_sens", "mag_sens"):
            d[k] = list(d[k])
        d["units"] = {"accel_sens": "m/s^2/LSB", "gyro_sens": "rad/s/LSB", "mag_sens": "uT/LSB"}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "DeviceDescriptor":
        keys = {f for f in cls.__dataclass_fields__ if f != "extra"}
        kw: dict[str, Any] = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in keys}
        return cls(**kw)

    @property
    def sensitivities(self) -> np.ndarray:
        """(9,) SI-per-LSB factors in the order of a raw sample."""
        return np.array(self.accel_sens + self.gyro_sens + self.mag_sens, dtype=np.float64)

    @property
    def full_scale_si(self) -> np.ndarray:
        """(9,) full-scale values in SI units (m/s^2, rad/s, uT)."""
        return np.array([self.accel_range_g * G] * 3 + [r * DEG for r in self.gyro_range_dps]
                        + [self.mag_range_gauss * 100.0] * 3)


DEFAULT_DESCRIPTOR = DeviceDescriptor()


def counts_to_si(raw, desc: DeviceDescriptor = DEFAULT_DESCRIPTOR):
    """Nominal SI values of raw samples.

    raw: (N, 9) int16 counts (accel xyz, gyro xyz, mag xyz). Returns ``(accel, gyro, mag)``,
    each (N, 3) float64 in m/s^2, rad/s and microtesla.
    """
    x = np.asarray(raw, dtype=np.float64) * desc.sensitivities
    return x[:, 0:3], x[:, 3:6], x[:, 6:9]


def si_to_counts(accel, gyro, mag, desc: DeviceDescriptor = DEFAULT_DESCRIPTOR):
    """Raw int16 counts (N, 9) of SI values: rounded, and saturated at the sensor's full scale.

    This is the device's quantisation and saturation; use it last in a sensor model.
    Works sensor by sensor into one output array (no (N, 9) float temporaries).
    """
    sens = desc.sensitivities
    limit = np.minimum(np.floor(desc.full_scale_si / sens), 32767)
    accel = np.asarray(accel, dtype=float)
    out = np.empty((len(accel), 9), np.int16)
    for k, x in ((0, accel), (3, gyro), (6, mag)):
        c = np.divide(np.asarray(x, dtype=float), sens[k:k + 3])
        np.rint(c, out=c)
        np.clip(c, -limit[k:k + 3] - 1, limit[k:k + 3], out=c)
        out[:, k:k + 3] = c
    return out
