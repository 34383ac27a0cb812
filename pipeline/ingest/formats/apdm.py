"""APDM Opal recordings (Mobility Lab's HDF5 ``.h5`` export) as ``headmon ingest`` input.

What is read, per sensor (an Opal is one "case" of the file), in slices of ``CHUNK_ROWS`` rows
(h5py dataset slicing: memory does not grow with the recording):

- the current layout (``FileFormatVersion`` 5 and later, a root attribute):
  ``/Sensors/<caseId>/Accelerometer`` (N, 3) m/s^2, ``Gyroscope`` rad/s, ``Magnetometer`` uT,
  ``Time`` (N,) uint64 microseconds since 1970-01-01 UTC, ``Configuration`` (a group whose
  attributes hold ``Label 0``: the sensor's place, "Head", "Lumbar", and ``Sample Rate``), and
  ``/Processed/<caseId>/Orientation`` (N, 4) quaternions, scalar first;
- the older layout (versions 3 and 4): root attributes ``CaseIdList`` and ``MonitorLabelList``
  (the labels), ``/<caseId>`` with the attribute ``SampleRate``, ``/<caseId>/Time`` and
  ``/<caseId>/Calibrated/Accelerometers``, ``Gyroscopes``, ``Magnetometers``, ``Orientation``.

A dataset's own ``Units`` attribute, when it has one, is read (g, deg/s, gauss, mT ... are
converted to SI; a unit we do not know is refused naming it); without one the units above,
APDM's, are taken. The values are APDM's factory-calibrated ones (``calibrated`` in the device
metadata says so). Temperature, barometer, button annotations and the other sensors of the
file are not read.

Sensors are named by their labels; a file of several sensors is refused naming them unless
``--sensor LABEL`` (or the case id) picks one.

Times are the file's own microsecond clock (``Time``), not sample index / rate: a step of more
than 1.5 sample periods is a ``gap`` event (the estimated missing samples counted, nothing
filled). A time that goes back is kept and counted (``time_backwards`` event, link_stats
``rows_time_backwards``): an MCAP's log times cannot decrease, so such a row is stamped with the
latest time before it. Rows with a NaN in any sensor are kept as they are (NaN) and counted
(``nan_rows`` event per run, ``rows_with_nan``). ``--strict`` refuses either, naming the row.

The device's own orientation estimate (APDM's fusion of its accelerometer, gyroscope and
magnetometer) is kept as ``/device_orientation`` (schema DeviceOrientation, w, x, y, z as the
file holds them, not renormalised), timed like ``/imu``. APDM documents it as the rotation of
the sensor frame into its Earth frame ("Using orientation estimates to convert from sensor
frame to Earth frame": ``RotateVector(gyro, orientation)`` gives Earth-frame rates), the Earth
frame being x magnetic north, y west, z up (NWU). /device_orientation is sensor -> ENU for every
source (schemas/msg/DeviceOrientation.msg), so APDM's quaternion is turned into ENU by the
+90 deg rotation about up that takes north (x of NWU) to y of ENU: ``q_ENU = q_z(90 deg) * q_NWU``;
tilt is unchanged, heading is then ours (counter-clockwise from east). The conversion is
recorded in the device metadata (``device_orientation_frame``). ``--mount``
rotates /imu only; /device_orientation stays the sensor's.

A truncated HDF5 file (a copy cut short) is refused: HDF5 keeps its index at places the cut may
have removed, so no part of it can be read reliably; copy or export the recording again.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from headmon.errors import CorruptInput, InputError
from headmon.ingest.accounting import EventLog
from headmon.ingest.formats.base import SI_UNITS, InputFormat, one_file, si_claims

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
CHUNK_ROWS = 1 << 16       # rows read per slice (65,536 x 13 float64: 7 MB)
GAP_FACTOR = 1.5           # a time step above this many sample periods is a gap
G = 9.80665

# dataset "Units" attribute -> factor to SI, per sensor
_UNITS = {
    "accel": {"m/s^2": 1.0, "m/s/s": 1.0, "m/s2": 1.0, "m s^-2": 1.0, "g": G},
    "gyro": {"rad/s": 1.0, "rad s^-1": 1.0, "deg/s": np.pi / 180, "dps": np.pi / 180},
    "mag": {"ut": 1.0, "µt": 1.0, "microtesla": 1.0, "mt": 1000.0, "t": 1e6, "gauss": 100.0, "g": 100.0},
}
FRAME = ("sensor -> ENU, converted from APDM's Earth frame (x magnetic north, y west, z up: NWU, as APDM "
         "documents its Orientation) by q_ENU = q_z(+90 deg) * q_NWU")
# NWU -> ENU: north (x of NWU) is y of ENU, west (y of NWU) is -x of ENU: +90 deg about up
NWU_TO_ENU = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])


def _h5py():
    try:
        import h5py
    except ImportError:   # pragma: no cover (a dependency of headmon)
        raise InputError("reading APDM .h5 files needs h5py (pip install h5py)") from None
    return h5py


def _hdf5_at(head: bytes) -> int | None:
    """Byte offset of the HDF5 superblock signature (0, 512, 1024, 2048 ...: a user block before it)."""
    off = 0
    while off + 8 <= len(head):
        if head[off:off + 8] == HDF5_SIGNATURE:
            return off
        off = 512 if off == 0 else off * 2
    return None


def _text(v) -> str:
    if isinstance(v, np.ndarray):
        v = v.item() if v.size == 1 else v.tolist()
    if isinstance(v, (bytes, np.bytes_)):
        v = bytes(v).decode("utf-8", "replace")
    return str(v).replace("\x00", "").strip()


def _open(path: Path, fileobj=None):
    """h5py.File of ``path`` (read through ``fileobj`` when given: ingest's hashing file), or
    InputError naming the file (a truncated or damaged HDF5 file)."""
    h5py = _h5py()
    try:
        return h5py.File(fileobj if fileobj is not None else path, "r")
    except OSError as e:
        why = str(e)
        if "truncated" in why:
            raise InputError(f"{path}: a truncated HDF5 file ({path.stat().st_size:,} bytes; HDF5 says: {why}): an "
                             f"HDF5 file cannot be read reliably in part (its index may be in the missing bytes); "
                             f"copy the file again, or export the recording from Mobility Lab again") from None
        raise InputError(f"{path}: a damaged HDF5 file that HDF5 cannot open ({why}); copy the file again, or export "
                         f"the recording from Mobility Lab again") from None


class Sensor:
    """One Opal of the file: where its datasets are."""

    def __init__(self, case_id: str, label: str, layout: str, acc: str | None, gyro: str | None, mag: str | None,
                 time: str | None, orient: str | None, rate: float | None):
        self.case_id, self.label, self.layout = case_id, label, layout
        self.paths: dict[str, str | None] = {"accel": acc, "gyro": gyro, "mag": mag, "time": time,
                                             "orientation": orient}
        self.rate = rate

    def describe(self) -> str:
        return f"{self.label!r} (case {self.case_id})" if self.label else f"case {self.case_id}"


def _rate(v) -> float | None:
    """A Sample Rate attribute (a number, or an array of one) as a float; None: none."""
    return None if v is None else float(np.asarray(v).ravel()[0])


def _current_sensors(f) -> list[Sensor]:
    """The sensors of the current layout: /Sensors/<caseId> (and /Processed/<caseId>/Orientation)."""
    sensors = []
    for cid in f["Sensors"].keys():
        g = f["Sensors"][cid]
        if not hasattr(g, "keys"):
            continue
        conf = g["Configuration"].attrs if "Configuration" in g else {}
        label = _text(conf.get("Label 0", "")) if "Label 0" in conf else ""
        base = f"/Sensors/{cid}"
        acc, gyro, mag, time = (f"{base}/{n}" if n in g else None
                                for n in ("Accelerometer", "Gyroscope", "Magnetometer", "Time"))
        orient = f"/Processed/{cid}/Orientation" if f"Processed/{cid}/Orientation" in f else None
        sensors.append(Sensor(cid, label, "current", acc, gyro, mag, time, orient, _rate(conf.get("Sample Rate"))))
    return sensors


def _legacy_sensors(f) -> list[Sensor]:
    """The sensors of the older layout: root CaseIdList/MonitorLabelList, /<caseId>/Calibrated/..."""
    sensors = []
    cases = [_text(c) for c in np.atleast_1d(f.attrs.get("CaseIdList", []))]
    labels = [_text(c) for c in np.atleast_1d(f.attrs.get("MonitorLabelList", []))]
    for k, cid in enumerate(cases):
        if cid not in f:
            cid = next((c for c in f.keys() if c.startswith(cid[:9])), cid)   # padded ids
        if cid not in f:
            continue
        g = f[cid]
        cal = g["Calibrated"] if "Calibrated" in g else {}
        acc, gyro, mag = (f"/{cid}/Calibrated/{n}" if n in cal else None
                          for n in ("Accelerometers", "Gyroscopes", "Magnetometers"))
        sensors.append(Sensor(cid, labels[k] if k < len(labels) else "", "legacy", acc, gyro, mag,
                              f"/{cid}/Time" if "Time" in g else None,
                              f"/{cid}/Calibrated/Orientation" if "Orientation" in cal else None,
                              _rate(g.attrs.get("SampleRate"))))
    return sensors


def _layout(f) -> tuple[str | None, object, list[Sensor]]:
    """(layout, FileFormatVersion, sensors) of an open file; layout None: not an APDM file."""
    version = f.attrs.get("FileFormatVersion")
    if version is None and "FileFormatVersion" in f:   # version 2 kept it as a dataset
        version = f["FileFormatVersion"][()]
    version = None if version is None else (version.item() if isinstance(version, np.ndarray) else version)
    if "Sensors" in f and hasattr(f["Sensors"], "keys"):
        return "current", version, _current_sensors(f)
    if "CaseIdList" in f.attrs or "MonitorLabelList" in f.attrs:
        return "legacy", version, _legacy_sensors(f)
    return None, version, []


def _what_it_is(f) -> str:
    keys = list(f.keys())[:8]
    attrs = list(f.attrs.keys())[:8]
    return (f"top-level {'groups/datasets' if keys else 'objects: none'} {', '.join(keys)}"
            + (f"; root attributes {', '.join(attrs)}" if attrs else "; no root attributes"))


def detect(path: Path, head: bytes) -> bool:
    """An HDF5 file (its signature at byte 0, or after a user block) laid out as APDM's.
    An HDF5 file that is not APDM's is refused here, naming what it holds (nothing else reads
    HDF5); a truncated one is refused naming the file."""
    if _hdf5_at(head) is None:
        return False
    with _open(Path(path)) as f:
        layout, _v, sensors = _layout(f)
        if layout is None or not sensors:
            raise InputError(f"{path}: an HDF5 file, but not an APDM Opal (Mobility Lab) recording: no /Sensors group "
                             f"and no CaseIdList/MonitorLabelList attributes ({_what_it_is(f)}); headmon reads "
                             f"APDM's .h5 layout only")
    return True


def _pick(path, sensors: list[Sensor], want: str | None) -> Sensor:
    names = ", ".join(s.describe() for s in sensors)
    if want is None:
        if len(sensors) == 1:
            return sensors[0]
        labels = ", ".join(s.label or s.case_id for s in sensors)
        raise InputError(f"{path}: holds {len(sensors)} sensors ({names}); pick one with --sensor LABEL "
                         f"(one of {labels}), one recording per output")
    w = want.strip().lower()
    hit = [s for s in sensors if s.label.lower() == w] or [s for s in sensors if s.case_id.lower() == w]
    if not hit:
        raise InputError(f"{path}: --sensor {want}: no such sensor; the file holds {names}")
    if len(hit) > 1:
        raise InputError(f"{path}: --sensor {want}: {len(hit)} sensors have that label ({', '.join(s.describe() for s in hit)}); "
                         f"give the case id instead")
    return hit[0]


def sensor_names(path) -> list[str]:
    """The value ``--sensor`` takes for each sensor of the file: its label, or its case id where
    the label is empty or shared (``ingest --split-by sensor``)."""
    with _open(Path(path)) as f:
        _layout_name, _v, sensors = _layout(f)
    labels = [s.label.lower() for s in sensors]
    return [s.label if s.label and labels.count(s.label.lower()) == 1 else s.case_id for s in sensors]


def _factor(path: Path, f, ds_path: str | None, q: str) -> tuple[float, str]:
    """Factor to SI from a dataset's Units attribute, and where the unit came from."""
    unit = f[ds_path].attrs.get("Units")
    if unit is None:
        return 1.0, f"{SI_UNITS[q]} (APDM's, no Units attribute)"
    u = _text(unit)
    key = u.lower().replace(" ", "").replace("²", "^2").replace("μ", "µ")
    table = {k.replace(" ", ""): v for k, v in _UNITS[q].items()}
    if key not in table:
        raise InputError(f"{path}: {ds_path}: Units '{u}' is not a unit headmon knows for this sensor (expected "
                         f"{SI_UNITS[q]} or one of {', '.join(_UNITS[q])})")
    return table[key], u


def prepare(sources, params) -> list[Path]:
    one_file(sources, "the APDM .h5 file")
    with open(sources[0], "rb") as fh:
        head = fh.read(1 << 16)
    if _hdf5_at(head) is None:     # --format apdm on another kind of file
        raise InputError(f"{sources[0]}: not an HDF5 file (no HDF5 signature at byte 0 or after a user block), so "
                         f"not an APDM .h5 recording; leave --format out to detect what it is")
    return [Path(sources[0])]


def _claims():
    names = {"accel": "accelerometer", "gyro": "gyroscope", "mag": "magnetometer"}
    return si_claims({"accel": "Accelerometer", "gyro": "Gyroscope", "mag": "Magnetometer"},
                     lambda q: (f"the file's {names[q]} dataset is not in the unit its Units attribute says; "
                                f"--trust-units keeps it"),
                     lambda axes: f"the gyroscope axis {axes} looks mirrored; --trust-units keeps it as the file has it")


@dataclass
class _Streams:
    """The picked sensor's open datasets (``accel``, ``time`` and what else it has), their factors
    to SI and where the unit came from, the rows read and the orientation rows read."""
    ds: dict[str, Any]            # quantity -> h5py.Dataset
    factors: dict[str, float]
    units: dict[str, str]
    n: int                        # rows read (the shortest of Time and the sensors)
    n_or: int                     # orientation rows read (0: none)

    def read(self, a: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rows ``a:b``: time (ns), accel, gyro, mag in SI (NaN for a sensor the Opal has not)."""
        ds, factors = self.ds, self.factors
        t_us = np.asarray(ds["time"][a:b]).astype(np.int64)
        t = t_us * 1000
        acc = np.asarray(ds["accel"][a:b], float) * factors["accel"]
        gyr = np.asarray(ds["gyro"][a:b], float) * factors["gyro"] if "gyro" in ds else np.full((b - a, 3), np.nan)
        mag = np.asarray(ds["mag"][a:b], float) * factors["mag"] if "mag" in ds else np.full((b - a, 3), np.nan)
        return t, acc, gyr, mag

    def bad_rows(self, acc: np.ndarray, gyr: np.ndarray, mag: np.ndarray) -> np.ndarray:
        """Rows with a NaN in a sensor the Opal has (a missing sensor's NaN does not count)."""
        bad = ~np.isfinite(acc).all(1)
        for q, x in (("gyro", gyr), ("mag", mag)):
            if q in self.ds:
                bad |= ~np.isfinite(x).all(1)
        return bad


def _choose_sensor(path: Path, f, want: str | None) -> tuple[str, object, list[Sensor], Sensor]:
    """(layout, FileFormatVersion, sensors, the one to read) of an open file; InputError if it is
    not APDM's, ``want`` names none, or the sensor has no Accelerometer or Time."""
    layout, version, sensors = _layout(f)
    if layout is None or not sensors:
        raise InputError(f"{path}: not an APDM Opal recording ({_what_it_is(f)})")
    s = _pick(path, sensors, want)
    if s.paths["accel"] is None or s.paths["time"] is None:
        raise InputError(f"{path}: sensor {s.describe()}: has no "
                         f"{'Accelerometer' if s.paths['accel'] is None else 'Time'} dataset; nothing to read")
    return layout, version, sensors, s


def _open_streams(path: Path, f, s: Sensor, where: str, messages: list) -> _Streams:
    """The sensor's datasets, checked: (N, 3) sensors (units from their Units attribute), an
    (N, 4) orientation (another shape is not read, said in ``messages``); rows beyond the
    shortest of them are not read (said too)."""
    time_path = s.paths["time"]
    assert time_path is not None     # _choose_sensor refuses a sensor without Time
    n = int(f[time_path].shape[0])
    ds = {q: f[p] for q, p in s.paths.items() if p is not None}
    units: dict[str, str] = {}
    factors: dict[str, float] = {}
    for q in ("accel", "gyro", "mag"):
        if q in ds:
            factors[q], units[q] = _factor(path, f, s.paths[q], q)
            if ds[q].ndim != 2 or ds[q].shape[1] != 3:
                raise InputError(f"{where}: {s.paths[q]} has shape {ds[q].shape}, expected (N, 3)")
            if ds[q].shape[0] != n:
                messages.append(f"{where}: {s.paths[q]} has {ds[q].shape[0]:,} rows, Time {n:,}: the "
                                f"first {min(n, ds[q].shape[0]):,} are read")
    n_or = 0
    if "orientation" in ds:
        o = ds["orientation"]
        if o.ndim != 2 or o.shape[1] != 4:
            messages.append(f"{where}: {s.paths['orientation']} has shape {o.shape}, not (N, 4): not read")
            del ds["orientation"]
        else:
            n_or = min(int(o.shape[0]), n)
    n = min([n] + [int(ds[q].shape[0]) for q in ("accel", "gyro", "mag") if q in ds])
    return _Streams(ds, factors, units, n, n_or)


@dataclass
class _Clock:
    """The pass over the rows, slice after slice: NaN rows, the file's Time (times going back,
    gaps) and what was written, counted for the messages and link_stats."""
    path: Path
    sensor: Sensor
    strict: bool
    events: EventLog              # the /events of the output
    period_ns: float | None       # 1 / the file's Sample Rate (None: no gaps are looked for)
    last_t: int | None = None     # the last time written
    first_t: int | None = None
    gaps: int = 0
    gap_missing: int = 0
    backwards: int = 0
    back_max: int = 0
    first_back: int | None = None
    nan_rows: int = 0
    first_nan: int | None = None
    prev_nan: bool = False        # the last row of the slice before was a NaN row
    good: tuple[int, int] | None = None    # (row, time) of the last row whose time is the clock's
    written: int = 0
    or_written: int = 0

    def count_nan_rows(self, bad: np.ndarray, t: np.ndarray, a: int) -> None:
        """NaN rows of the slice starting at row ``a``: kept, counted, one event per run of them
        (--strict refuses the first)."""
        if bad.any():
            if self.strict:
                r = a + int(np.flatnonzero(bad)[0])
                raise CorruptInput(self.path, 0, f"sensor {self.sensor.describe()} row {r}: NaN sensor values",
                                   hint="rerun without --strict to keep and count such rows")
            self.nan_rows += int(bad.sum())
            starts = np.flatnonzero(bad & ~np.concatenate([[self.prev_nan], bad[:-1]]))
            for k in starts:
                end = k + int(np.argmin(bad[k:])) if not bad[k:].all() else len(bad)
                self.events.add("nan_rows", int(max(t[k], self.last_t or 0)), int(a + k), file=str(self.path),
                                row=int(a + k), rows=int(end - k), note="rows with NaN sensor values, kept as NaN")
            self.first_nan = a + int(np.flatnonzero(bad)[0]) if self.first_nan is None else self.first_nan
        self.prev_nan = bool(bad[-1])

    def stamp(self, t: np.ndarray, a: int) -> tuple[np.ndarray, np.ndarray]:
        """(times written, the time written before each row) of the slice: a time that goes back
        is kept, stamped with the latest time before it, and counted (--strict refuses it)."""
        tw = np.maximum.accumulate(np.concatenate([[self.last_t if self.last_t is not None else t[0]], t]))[1:]
        prev = np.concatenate([[self.last_t if self.last_t is not None else t[0]], tw[:-1]])   # the time written before
        d = t - prev
        back = np.flatnonzero(d < 0)
        if len(back):
            if self.strict:
                r = a + int(back[0])
                raise CorruptInput(self.path, 0, f"sensor {self.sensor.describe()} row {r}: Time goes back by "
                                                 f"{-int(d[back[0]]) / 1e9:.6g} s",
                                   hint="rerun without --strict to keep and count such rows")
        restamped = np.flatnonzero(tw != t)
        if len(restamped):
            self.backwards += len(restamped)
            self.back_max = max(self.back_max, int((tw - t).max()))
            self.first_back = a + int(restamped[0]) if self.first_back is None else self.first_back
            for k in back:
                self.events.add("time_backwards", int(tw[k]), int(a + k), file=str(self.path), row=int(a + k),
                                went_back_ns=int(-d[k]), note="the file's Time went back; the row is kept, stamped "
                                                              "with the latest time before it")
        return tw, prev

    def count_gaps(self, t: np.ndarray, tw: np.ndarray, prev: np.ndarray, idx: np.ndarray, a: int) -> None:
        """Gaps between rows whose times are the clock's (not restamped): the time between two
        such rows beyond what the rows between them take, in sample periods; a ``gap`` event
        each (counted, nothing filled)."""
        period_ns = self.period_ns
        if not period_ns:
            return
        good = self.good
        gi = np.flatnonzero(tw == t)
        ri = np.concatenate([[good[0]], idx[gi]]) if good is not None else idx[gi]
        rt = np.concatenate([[good[1]], t[gi]]) if good is not None else t[gi]
        if len(ri) > 1:
            excess = np.diff(rt) - np.diff(ri) * period_ns
            for k in np.flatnonzero(excess > (GAP_FACTOR - 1) * period_ns):
                miss = int(round(excess[k] / period_ns))
                r = int(ri[k + 1])
                self.gaps += 1
                self.gap_missing += miss
                self.events.add("gap", int(prev[r - a]), r, row=r, estimated_missing_samples=miss,
                                duration_s=float((rt[k + 1] - rt[k]) / 1e9), note="from the file's Time (microseconds)")
        if len(ri):
            self.good = (int(ri[-1]), int(rt[-1]))

    def start(self, tw: np.ndarray, where: str) -> None:
        """The first time written (refused before 1970: an MCAP cannot hold it)."""
        if self.first_t is None:
            self.first_t = int(tw[0])
            if self.first_t < 0:
                raise InputError(f"{where}: Time starts before 1970 ({self.first_t} ns); an MCAP cannot hold it")

    def messages(self, where: str) -> list[str]:
        """The notes on NaN rows and times going back, for the CLI."""
        out = []
        if self.nan_rows:
            out.append(f"{where}: {self.nan_rows:,} row(s) with NaN sensor values (first at row {self.first_nan}) "
                       f"were kept as NaN and counted (--strict refuses them)")
        if self.backwards:
            out.append(f"{where}: the file's Time goes back at {self.backwards:,} row(s) (first at row "
                       f"{self.first_back}, by up to {self.back_max / 1e9:.6g} s); they were kept, stamped with the "
                       f"latest time before them (--strict refuses them)")
        return out


def _write_orientation(w, st: _Streams, a: int, b: int, tw: np.ndarray, idx: np.ndarray) -> int:
    """/device_orientation of rows ``a:b`` (those within the orientation's rows), APDM's
    sensor -> NWU made sensor -> ENU: ``q_ENU = q_z(90 deg) * q_NWU``; the rows written."""
    if "orientation" not in st.ds or a >= st.n_or:
        return 0
    from headmon.quat import mul as qmul
    e = min(b, st.n_or)
    q = qmul(NWU_TO_ENU, np.asarray(st.ds["orientation"][a:e], float))
    w.write("/device_orientation", "DeviceOrientation", tw[:e - a],
            sample_index=(idx[:e - a] & 0xFFFFFFFF).astype(np.uint32), orientation=q)
    return e - a


def ingest(files, w, params, events, report, mount) -> None:
    """Read the one sensor of ``files[0]`` (``params.sensor`` picks it in a file of several)."""
    from headmon.ingest import hashing
    from headmon.ingest.core import UnitCheck
    from headmon.ingest.mount import apply as apply_mount
    path = Path(files[0])
    # HDF5 reads where its index points, mostly out of file order; the hashing file hashes what
    # is read in order as it is read, and the rest (out-of-order reads, other sensors, free
    # space: about 3/4 of a small one-sensor file) in a catch-up pass at the end
    with hashing.open_input(path) as raw, _open(path, raw) as f:
        layout, version, sensors, s = _choose_sensor(path, f, params.sensor)
        where = f"{path}: sensor {s.describe()}"
        size = path.stat().st_size
        st = _open_streams(path, f, s, where, report.messages)
        n = st.n
        claims = {q: c for q, c in _claims().items() if q in st.ds}
        check = UnitCheck(where, claims, s.rate, params.trust_units, report.messages)
        clock = _Clock(path, s, params.strict, events, 1e9 / s.rate if s.rate else None)
        for a in range(0, n, CHUNK_ROWS):
            b = min(n, a + CHUNK_ROWS)
            t, acc, gyr, mag = st.read(a, b)
            idx = np.arange(a, b, dtype=np.int64)
            bad = st.bad_rows(acc, gyr, mag)
            clock.count_nan_rows(bad, t, a)
            tw, prev = clock.stamp(t, a)
            clock.count_gaps(t, tw, prev, idx, a)
            clock.start(tw, where)
            ok = ~bad
            check.feed(acc[ok], gyr[ok], mag[ok])
            am, gm, mm = apply_mount(mount, acc, gyr, mag)
            w.write("/imu", "Imu", tw, sample_index=(idx & 0xFFFFFFFF).astype(np.uint32), accel=am, gyro=gm, mag=mm)
            clock.written += b - a
            clock.or_written += _write_orientation(w, st, a, b, tw, idx)
            clock.last_t = int(tw[-1])
            report.progress(int(size * (b - a) / max(n, 1)))
        check.finish()
    report.messages.extend(clock.messages(where))
    _describe(report, layout, version, sensors, s, st, clock)


def _describe(report, layout: str, version: object, sensors: list[Sensor], s: Sensor, st: _Streams,
              clock: _Clock) -> None:
    """The report's samples, link_stats and device metadata of the sensor read (its rate from
    the file's Sample Rate, else estimated from Time)."""
    n, first_t, last_t = st.n, clock.first_t, clock.last_t
    rate = s.rate
    if rate is None and n > 1 and last_t is not None and first_t is not None and last_t > first_t:
        rate = (n - 1) / ((last_t - first_t) / 1e9)
    others = [x.describe() for x in sensors if x is not s]
    report.samples = clock.written
    report.orientation_samples = clock.or_written
    report.link_stats = {"source_format": "apdm", "layout": layout, "file_format_version": _jsonable(version),
                         "sensor": s.label or s.case_id, "case_id": s.case_id, "rows": n,
                         "samples_written": clock.written, "time_gaps": clock.gaps,
                         "time_gap_estimated_missing_samples": clock.gap_missing,
                         "rows_with_nan": clock.nan_rows, "rows_time_backwards": clock.backwards,
                         "time_backwards_max_ns": clock.back_max, "device_orientation_written": clock.or_written,
                         "other_sensors_not_read": others}
    report.device = {"device_id": f"apdm:{s.case_id}", "model": "APDM Opal", "case_id": s.case_id,
                     "sensor_label": s.label, "sample_rate_hz": rate,
                     "sample_rate_source": "the file's Sample Rate attribute" if s.rate else "estimated from Time",
                     "start_time_ns": first_t, "end_time_ns": last_t,
                     "start_time_source": "the file's Time (microseconds since 1970-01-01 UTC)",
                     "units": dict(SI_UNITS), "units_in_file": st.units,
                     "has_gyro": "gyro" in st.ds, "has_mag": "mag" in st.ds,
                     "calibrated": "yes: APDM's factory calibration (the file's calibrated values)",
                     "file_layout": layout, "file_format_version": _jsonable(version),
                     "sensors_in_file": [{"case_id": x.case_id, "label": x.label} for x in sensors]}
    if clock.or_written:
        report.device["device_orientation_frame"] = FRAME


def _jsonable(v):
    if isinstance(v, (np.generic,)):
        return v.item()
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return v


def summary(path) -> dict:
    """The file's sensors (labels, case ids, rows, rate, first and last time) without reading the samples."""
    path = Path(path)
    with _open(path) as f:
        layout, version, sensors = _layout(f)
        if layout is None:
            raise InputError(f"{path}: not an APDM Opal recording ({_what_it_is(f)})")
        out = []
        for s in sensors:
            d = {"label": s.label, "case_id": s.case_id, "sample_rate_hz": s.rate,
                 "sensors": [q for q in ("accel", "gyro", "mag") if s.paths[q]],
                 "device_orientation": s.paths["orientation"] is not None}
            if s.paths["time"]:
                t = f[s.paths["time"]]
                d["rows"] = int(t.shape[0])
                if t.shape[0]:
                    d["start_time_ns"] = int(t[0]) * 1000
                    d["end_time_ns"] = int(t[-1]) * 1000
                    d["duration_s"] = (int(t[-1]) - int(t[0])) / 1e6
            out.append(d)
    def line(d):
        when = ""
        if "start_time_ns" in d:
            iso = np.datetime_as_string(np.datetime64(d["start_time_ns"], "ns"), unit="s")
            when = f", {d['duration_s']:.1f} s from {iso}Z"
        rate = f", {d['sample_rate_hz']:g} Hz" if d["sample_rate_hz"] else ""
        what = " ".join(d["sensors"] + (["orientation"] if d["device_orientation"] else []))
        return f"case {d['case_id']}, {d.get('rows', 0):,} rows{rate}{when}; {what}"
    res = {"path": str(path), "kind": "raw", "title": FORMAT.title, "layout": layout,
           "file_format_version": _jsonable(version), "bytes": path.stat().st_size}
    res.update({f"sensor {d['label'] or d['case_id']}": line(d) for d in out})
    if len(out) > 1:
        res["select"] = "--sensor LABEL (one), --split-by sensor -o NAME_{value}.mcap (each)"
    res["sensors"] = out
    return res


FORMAT = InputFormat(
    name="apdm", title="APDM Opal (Mobility Lab .h5)",
    sensors="accel, gyro, mag, device orientation (one sensor of the file: --sensor)",
    suffixes=(".h5", ".hdf5"), detect=detect, ingest=ingest, prepare=prepare, summary=summary,
    options=("strict", "device_id", "trust_units", "mount", "sensor", "max_events_per_kind"),
    priority=20)
