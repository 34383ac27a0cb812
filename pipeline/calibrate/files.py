"""File wrappers of headmon.calibrate: MCAP sessions in, calibration/noise JSON or MCAP out.

- :func:`fit_file` — fit one method on one or more sessions (``/imu`` of ``headmon ingest``),
  optionally merged into an existing calibration (``base``): each method replaces only the
  sensors it calibrates, so accel from six-pose, gyro from turntable and mag from the
  rotation session end in one file; methods that need another sensor's calibration (the
  mag heading check and mag-gyro's reference heading need the calibrated accel and gyro)
  take it from ``base``.
- :func:`apply_file` — calibrate ``/imu`` batch by batch (day-long files in constant memory),
  check the device id, copy every other topic and metadata record through, and add a
  ``calibration`` metadata record.
- :func:`noise_file` — noise figures of a still recording.
"""
from __future__ import annotations

import dataclasses
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from headmon.results import RecordResult
from headmon.calibrate.accel import FERRARIS_SECTIONS, ferraris, six_pose
from headmon.calibrate.fit import multi_pose
from headmon.calibrate.gyro import rezero_gyro, turntable
from headmon.calibrate.mag import heading_check, level_turn_heading, mag_fit, mag_gyro_fit
from headmon.calibrate.model import Calibration, apply_calibration, from_imucal, iso_from_ns, to_imucal, utc_now_iso
from headmon.calibrate.noise import noise
from headmon.calibrate.static import StaticParams
from headmon.errors import ConfigError, DegenerateInput, HeadmonWarning, InputError
from headmon.jsonvalues import jsonable, read_json
from headmon.params import check, param
from headmon.quat import GRAVITY
from headmon.rate import sample_rate_hz

# ----------------------------------------------------------------------------- reading

class Recording(dict):
    """``/imu`` of one stage file: accel, gyro, mag (N, 3), log_time, sample_index, plus
    ``path``, ``fs`` (Hz), ``device`` (metadata dict), ``descriptor`` (or None)."""


def read_imu(path, topic="/imu") -> Recording:
    from headmon.device import DeviceDescriptor
    from headmon.mcapio import StageFile

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    f = StageFile(path)
    if not f.has_topic(topic):
        raise InputError(f"{path}: no {topic} topic (topics: {', '.join(f.topics) or 'none'}); give the output of "
                         "`headmon ingest`")
    d = f.read(topic)
    rec = Recording(d)
    rec["path"] = str(path)
    meta = f.metadata
    rec["metadata"] = meta
    dev = meta.get("device") or {}
    rec["device"] = dev
    try:
        # only a device header says the sensor ranges and LSB sizes; a CSV export does not, and the
        # defaults (the thesis's board) would be a guess: no descriptor then
        rec["descriptor"] = DeviceDescriptor.from_dict(dev) if dev and _DESCRIPTOR_KEYS <= set(dev) else None
    except (TypeError, ValueError):
        rec["descriptor"] = None
    n = len(d["log_time"])
    if n < 2:
        raise DegenerateInput(f"{path}: {topic} has {n} samples; nothing to calibrate")
    rec["fs"] = sample_rate_hz({"device": dev}, d["log_time"], records=("device",))
    rec["t0_ns"] = int(d["log_time"][0])
    si = np.asarray(d["sample_index"], np.int64)
    gaps = np.flatnonzero(np.diff(si) > 1)
    if len(gaps):
        warnings.warn(f"{path}: {len(gaps)} gap(s) in the sample counter ({int((np.diff(si)[gaps] - 1).sum())} samples "
                      "missing); movements across a gap integrate wrongly", HeadmonWarning, stacklevel=2)
    return rec


_DESCRIPTOR_KEYS = {"accel_range_g", "gyro_range_dps", "mag_range_gauss", "accel_sens", "gyro_sens", "mag_sens"}


def _full_scale(rec, sensor):
    desc = rec.get("descriptor")
    if desc is None:
        return None
    fs = desc.full_scale_si
    return {"accel": fs[0:3], "gyro": fs[3:6], "mag": fs[6:9]}[sensor]


def _device_id(recs):
    ids = {r["device"].get("device_id") for r in recs if r["device"].get("device_id")}
    if len(ids) > 1:
        raise InputError("the sessions come from different devices (" + ", ".join(sorted(ids)) + "); a calibration "
                         "belongs to one device")
    return ids.pop() if ids else None


def _concat(recs, key):
    return np.concatenate([np.asarray(r[key], float) for r in recs])


def load_calibration(path) -> Calibration:
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(f"{path}: no such calibration file") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text (JSON) calibration file") from None
    return Calibration.from_json(text, str(path))


def save_json(obj, dst) -> None:
    from headmon.mcapio import atomic_path

    text = obj if isinstance(obj, str) else json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"
    with atomic_path(dst) as tmp:
        Path(tmp).write_text(text)


# ----------------------------------------------------------------------------- references

def load_reference(path, rec, gyro) -> np.ndarray:
    """Turntable reference rate (N, 3) rad/s in the sensor frame, aligned with ``rec``'s samples.

    ``path``: Parquet or CSV with ``sample_index`` (or ``t_ns``/``time_ns``) and either
    ``reference_rate_{x,y,z}_rad_s`` (a vector in the sensor frame) or ``reference_rate_rad_s``
    (the rate about the table axis, as headmon.simulate's truth.parquet and a single-axis
    reference gyro give it) with ``reference_axis`` naming the sensor axis on the table axis
    ("x", "-y", ...; empty where there is no reference, e.g. while remounting). Without an axis
    column, each run of non-zero reference is taken as one axis on the table, found as the
    gyro axis that correlates best with it (with its sign) — the thesis clamped one axis on
    the table at a time — and zero reference counts as no reference. Returns NaN rows where
    there is no reference.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such reference file")
    cols = _parquet_columns(path) if path.suffix == ".parquet" else _csv_columns(path)
    n = len(rec["log_time"])
    idx, matched = _match_reference(path, cols, rec)
    ref = np.full((n, 3), np.nan)
    vec = [f"reference_rate_{a}_rad_s" for a in "xyz"]
    if all(c in cols for c in vec):
        ref[matched] = np.stack([cols[c] for c in vec], axis=1)[idx[matched]]
        return ref
    if "reference_rate_rad_s" not in cols:
        raise InputError(f"{path}: no reference_rate_rad_s (or reference_rate_x/y/z_rad_s) column; columns: "
                         + ", ".join(cols))
    r = np.full(n, np.nan)
    r[matched] = np.asarray(cols["reference_rate_rad_s"], float)[idx[matched]]
    if "reference_axis" in cols:
        axis = np.full(n, "", dtype=object)
        axis[matched] = np.asarray(cols["reference_axis"], dtype=object)[idx[matched]]
        _put_on_named_axes(ref, r, axis)
    else:
        _put_on_found_axes(ref, r, gyro)
    return ref


def _parquet_columns(path: Path) -> dict[str, np.ndarray]:
    """The columns of a Parquet reference file (text columns as object arrays, None as "")."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    try:
        t = pq.read_table(path)
    except (pa.ArrowException, OSError) as e:
        raise InputError(f"{path}: not a readable Parquet reference file ({str(e).splitlines()[0][:120]}); give "
                         "a Parquet/CSV with sample_index and reference_rate_rad_s (e.g. a simulated session's "
                         "truth.parquet)") from None
    cols = {}
    for c in t.column_names:
        col = t.column(c)
        if pa.types.is_dictionary(col.type) or pa.types.is_string(col.type):
            cols[c] = np.array([("" if v is None else str(v)) for v in col.to_pylist()], dtype=object)
        else:
            cols[c] = np.asarray(col.to_numpy(zero_copy_only=False))
    return cols


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    """The columns of a CSV reference file: numbers (empty: NaN), else text (object arrays)."""
    import csv
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: not a text (CSV) reference file ({e.__class__.__name__}); give a Parquet/CSV "
                         "with sample_index and reference_rate_rad_s") from None
    if not rows:
        raise InputError(f"{path}: empty reference file")
    cols = {}
    for c in rows[0]:
        vals = [r[c] for r in rows]
        try:
            cols[c] = np.array([float(v) if v not in ("", None) else np.nan for v in vals])
        except ValueError:
            cols[c] = np.array(vals, dtype=object)
    return cols


def _match_reference(path: Path, cols: dict[str, np.ndarray], rec) -> tuple[np.ndarray, np.ndarray]:
    """For each of ``rec``'s samples, the reference row of its sample index (or time, within
    half a sample) and whether there is one: ``(idx, matched)``."""
    key = next((k for k in ("sample_index", "t_ns", "time_ns", "log_time") if k in cols), None)
    if key is None:
        raise InputError(f"{path}: the reference needs a sample_index or t_ns column to align it with the IMU samples")
    mine = np.asarray(rec["sample_index"] if key == "sample_index" else rec["log_time"], np.int64)
    theirs = np.asarray(cols[key]).astype(np.int64)
    if key == "sample_index":
        # truth may count from 0 while the device counter wraps at 2^32: compare modulo 2^32
        mine = mine & 0xFFFFFFFF
        theirs = theirs & 0xFFFFFFFF
    order = np.argsort(theirs)
    pos = np.clip(np.searchsorted(theirs[order], mine), 0, len(theirs) - 1)
    idx = order[pos]
    if key == "sample_index":
        matched = theirs[idx] == mine
    else:
        matched = np.abs(theirs[idx] - mine) < 0.5e9 / rec["fs"]
    return idx, matched


def _put_on_named_axes(ref: np.ndarray, r: np.ndarray, axis: np.ndarray) -> None:
    """``ref`` (N, 3) filled in where ``axis`` names the sensor axis on the table axis, per
    sample ("x", "-y", ...; "" = no reference: mounting, pauses), with the table rate ``r``."""
    for j, name in enumerate("xyz"):
        sel = (axis == name) & np.isfinite(r)
        ref[sel] = 0.0
        ref[sel, j] = r[sel]
    for name in ("-x", "-y", "-z"):
        sel = (axis == name) & np.isfinite(r)
        ref[sel] = 0.0
        ref[sel, "xyz".index(name[1])] = -r[sel]


def _put_on_found_axes(ref: np.ndarray, r: np.ndarray, gyro) -> None:
    """No axis column: each run (10 samples or more) of non-zero table rate ``r`` is one axis on
    the table, the gyro axis that correlates best with it (with its sign); ``ref`` filled in there."""
    active = np.isfinite(r) & (np.abs(r) > 1e-9)
    from headmon.calibrate.static import runs
    g = np.asarray(gyro, float)
    for a, b in runs(active):
        if b - a < 10:
            continue
        gg = g[a:b] - g[a:b].mean(axis=0)
        rr = r[a:b] - r[a:b].mean()
        c = gg.T @ rr
        j = int(np.argmax(np.abs(c)))
        ref[a:b] = 0.0
        ref[a:b, j] = np.sign(c[j]) * r[a:b]


def load_regions(path) -> dict:
    """imucal's session list JSON ({"x_p": {"start": i, "end": j}, ...}) -> {name: (start, stop)}."""
    d = read_json(path, "regions file", hint=" (imucal's session list: {\"x_p\": {\"start\": i, \"end\": j}, ...})")
    if not isinstance(d, dict):
        raise InputError(f"{path}: a regions file is a JSON object of sections ({', '.join(FERRARIS_SECTIONS)})")
    out = {}
    for k in FERRARIS_SECTIONS:
        v = d.get(k)
        if v is None:
            raise InputError(f"{path}: section {k} missing (need {', '.join(FERRARIS_SECTIONS)})")
        out[k] = (int(v["start"]), int(v["end"])) if isinstance(v, dict) else (int(v[0]), int(v[1]))
    return out


# ----------------------------------------------------------------------------- fit

@dataclass(frozen=True)
class FitParams:
    """Tuning of ``headmon calibrate fit``: the one place its defaults live (the command's
    options are generated from the :func:`headmon.params.param` fields here and in ``still``)."""

    still: StaticParams = StaticParams()
    gravity: float = param(GRAVITY, "Local gravity (9.76-9.84 anywhere on Earth's surface, high mountains "
                                    "included).", unit="m/s^2", range={"at_least": 9.7, "at_most": 9.9})
    field_uT: float | None = param(None, "mag: local magnetic field strength (a geomagnetic model's total "
                                         "intensity) to scale the 3-D fit to. Default: the fitted ellipsoid's "
                                         "mean radius (the nominal sensitivities' scale).",
                                   unit="uT", range={"above": 0}, kind=float, option="--field-ut")
    rotation_deg: float | None = param(None, "ferraris: angle of each turn (imucal uses -360: clockwise seen "
                                             "from the axis tip). Default: one full turn with the measured sign.",
                                       unit="deg", kind=float)
    pure_eq5: bool = param(False, "six-pose: the thesis's eq. 5 alone. Default: then refine gains and bias on "
                                  "the gravity norm, which pose-levelling errors do not disturb.")
    imucal_bias: bool = param(False, "ferraris: one gyro bias from the poses for the turns, exactly as imucal. "
                                     "Default: the bias measured still just before and after each turn (follows "
                                     "drift).")

    def __post_init__(self):
        check(self)


@dataclass(frozen=True)
class FitInput:
    """What a method's fit function (:attr:`CalibrationMethod.fit`) is given: the sessions, their
    readings joined in time order, and the options of ``headmon calibrate fit``."""

    recs: list            # the sessions (:class:`Recording`), in the order given
    accel: np.ndarray     # (N, 3) m/s^2, all sessions
    gyro: np.ndarray | None   # (N, 3) rad/s; None when the sessions have none and the method does not need it
    mag: np.ndarray       # (N, 3) uT
    fs: float             # Hz, the same for every session
    full_scale: dict      # sensor -> (3,) full scale in SI units, or None (no device header)
    params: FitParams
    base: Calibration | None   # --update's calibration
    #: the sensors of ``base`` the method uses (its ``uses_calibration``; empty without --update)
    calibration: Calibration = field(default_factory=Calibration)
    regions: object = None     # --regions (ferraris)
    reference: object = None   # --reference file(s) (turntable)
    where: str = "session"


def _fit_six_pose(x: FitInput) -> dict:
    return {"accel": six_pose(x.accel, x.fs, x.gyro, params=x.params.still, gravity=x.params.gravity,
                              full_scale=x.full_scale["accel"], refine_norm=not x.params.pure_eq5, where=x.where)}


def _fit_ferraris(x: FitInput) -> dict:
    if len(x.recs) > 1 and x.regions is not None:
        raise ConfigError("--regions applies to a single session; give one session file")
    reg = load_regions(x.regions) if x.regions is not None else None
    rot = None if x.params.rotation_deg is None else np.radians(x.params.rotation_deg)
    a, g = ferraris(x.accel, x.gyro, x.fs, reg, params=x.params.still, gravity=x.params.gravity, rotation_rad=rot,
                    accel_full_scale=x.full_scale["accel"], gyro_full_scale=x.full_scale["gyro"],
                    local_bias=not x.params.imucal_bias, where=x.where)
    return {"accel": a, "gyro": g}


def _fit_multi_pose(x: FitInput) -> dict:
    a, g = multi_pose(x.accel, x.gyro, x.fs, params=x.params.still, gravity=x.params.gravity,
                      accel_full_scale=x.full_scale["accel"], gyro_full_scale=x.full_scale["gyro"], where=x.where)
    return {"accel": a, "gyro": g}


def _fit_turntable(x: FitInput) -> dict:
    if x.reference is None:
        raise ConfigError("the turntable method needs the reference rate: --reference FILE (Parquet/CSV with "
                          "sample_index and reference_rate_rad_s, e.g. a simulated session's truth.parquet)")
    refs = x.reference if isinstance(x.reference, (list, tuple)) else [x.reference]
    if len(refs) != len(x.recs):
        raise ConfigError(f"{len(x.recs)} session(s) but {len(refs)} reference file(s); give one per session")
    ref = np.concatenate([load_reference(rf, r, r["gyro"]) for rf, r in zip(refs, x.recs)])
    return {"gyro": turntable(x.gyro, ref, full_scale=x.full_scale["gyro"], where=x.where)}


def _fit_mag(x: FitInput) -> dict:
    # a planar (one-axis) session keeps the rotation axis of the calibration being updated
    prior = x.base.sensors.get("mag") if x.base is not None else None
    cal_src = x.calibration
    a_cal_all = apply_calibration(x.accel, None, None, cal_src)[0]
    sc = mag_fit(x.mag, field_uT=x.params.field_uT, full_scale=x.full_scale["mag"], prior=prior,
                 up=a_cal_all.mean(axis=0), where=x.where)
    return {"mag": _heading_checks(sc, x, cal_src)}


def _fit_mag_gyro(x: FitInput) -> dict:
    prior = x.base.sensors.get("mag") if x.base is not None else None
    cal_src = x.calibration
    sc = _mag_gyro(x.recs, cal_src, prior, x.params.still, x.full_scale["mag"], x.where)
    return {"mag": _heading_checks(sc, x, cal_src)}


def _heading_checks(sc, x: FitInput, cal_src: Calibration):
    """The thesis's check of a magnetometer fit against the calibrated gyroscope, per session."""
    checks = []
    for r in x.recs:
        a_cal, g_cal, _ = apply_calibration(r["accel"], r["gyro"], None, cal_src)
        g_cal, rezero = rezero_gyro(a_cal, g_cal, r["fs"], x.params.still)
        m_cal = sc.apply(r["mag"])
        checks.append({"session": r["path"], "gyro_rezeroed": rezero,
                       **heading_check(a_cal, g_cal, r["mag"], m_cal, r["fs"])})
    sc.fit_quality["heading_check"] = checks
    sc.fit_quality["heading_check_uses"] = ("the accel/gyro calibration being updated"
                                            if cal_src.sensors else
                                            "uncalibrated accel/gyro (give --update cal.json to use a calibration)")
    return sc


@dataclass(frozen=True)
class CalibrationMethod:
    """One method of ``headmon calibrate fit --method``: an entry of :data:`CALIBRATION_METHODS`,
    the one list the option's choices and help, the dispatch of :func:`fit_file`, the checks
    before it, the calibration's ``history`` record and the CLI's summary are read from."""

    name: str
    #: the sensors it fits: the ones it replaces in ``--update``'s file, checked for clipped
    #: readings, and summarised by the CLI
    sensors: tuple[str, ...]
    #: what the ``--method`` help says of it, after ``NAME:``
    help: str
    #: ``fit(FitInput) -> {sensor: SensorCalibration}`` for each of ``sensors``
    fit: Callable[[FitInput], dict]
    #: the readings it uses; a session set where one of them is all NaN (not recorded) is refused
    needs: tuple[str, ...] = ("accel", "gyro")
    #: it integrates the gyroscope between still periods, which needs one continuous recording
    one_recording: bool = False
    #: sensors whose calibration it takes from ``--update``'s file (:attr:`FitInput.calibration`;
    #: it warns, or checks less, without)
    uses_calibration: tuple[str, ...] = ()


#: The calibration methods, by name, in the order ``--method`` lists them.
#: Adding one is its entry here (README "Where things go").
CALIBRATION_METHODS: dict[str, CalibrationMethod] = {m.name: m for m in (
    CalibrationMethod(
        "six-pose", ("accel",), "accel, thesis eq. 5 (six still poses, each axis up and down).", _fit_six_pose,
        needs=("accel",)),
    CalibrationMethod(
        "ferraris", ("accel", "gyro"), "accel + gyro (six poses and one full turn about each axis).", _fit_ferraris,
        one_recording=True),
    CalibrationMethod(
        "multi-pose", ("accel", "gyro"), "accel + gyro without equipment (>= 9 arbitrary still poses joined by "
        "movements; 12 or more recommended: with fewer the fit is less well determined and a warning says so).",
        _fit_multi_pose, one_recording=True),
    CalibrationMethod(
        "turntable", ("gyro",), "gyro, thesis eq. 24 (needs --reference).", _fit_turntable, needs=("gyro",)),
    CalibrationMethod(
        "mag", ("mag",), "hard/soft iron while turning the device, with the thesis's heading check; give a session "
        "whose field directions span 3-D (turns about several axes, many still poses: e.g. multi-pose plus the "
        "rotation session) for the full ellipsoid; one rotation axis fits that plane only (warned; the axis stays "
        "as --update's calibration, or nominal).", _fit_mag, needs=("accel", "gyro", "mag"),
        uses_calibration=("accel", "gyro")),
    CalibrationMethod(
        "mag-gyro", ("mag",), "the thesis's §4.1.3 method: scale and offset of x and y by least squares against "
        "the heading of the calibrated gyroscope (--update's) while the device turns level about z; z stays as "
        "--update's calibration, or nominal.", _fit_mag_gyro, needs=("accel", "gyro", "mag"),
        uses_calibration=("accel", "gyro")),
)}
METHODS = tuple(CALIBRATION_METHODS)
#: ``calibrate fit --method``'s help, from the entries
METHODS_HELP = " ".join(f"{m.name}: {m.help}" for m in CALIBRATION_METHODS.values())
SENSOR_NAMES = {"accel": "accelerometer", "gyro": "gyroscope", "mag": "magnetometer"}


def methods_fitting(sensor: str) -> tuple[str, ...]:
    """The names of the methods that fit ``sensor``, in registry order (for hints that name them)."""
    return tuple(m.name for m in CALIBRATION_METHODS.values() if sensor in m.sensors)


def fit_file(method, paths, *, base: Calibration | None = None, params: FitParams = FitParams(), regions=None,
             reference=None, force=False) -> Calibration:
    """Fit ``method`` (a name in :data:`CALIBRATION_METHODS`) on the sessions ``paths`` and
    return the (merged) calibration.

    base: an existing calibration to update (only this method's sensors are replaced);
    params: see :class:`FitParams`; regions: Ferraris section list (imucal JSON path) for a
    single session; reference: turntable reference file (one per session, or one for a
    single session).
    """
    if method not in CALIBRATION_METHODS:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    m = CALIBRATION_METHODS[method]
    if not paths:
        raise ConfigError("give at least one calibration session")
    recs = [read_imu(p) for p in paths]
    device_id = _device_id(recs)
    if base is not None and base.device_id and device_id and base.device_id != device_id:
        if not force:
            raise ConfigError(f"the sessions are from device {device_id!r} but the calibration to update is for "
                              f"{base.device_id!r}; use another file, or --force to merge anyway")
        warnings.warn(f"merging a {device_id!r} fit into a calibration of {base.device_id!r} (--force)", HeadmonWarning, stacklevel=2)
    fss = {round(r["fs"], 6) for r in recs}
    if len(fss) > 1:
        raise InputError(f"the sessions have different sample rates ({sorted(fss)} Hz)")
    fs = recs[0]["fs"]
    where = ", ".join(str(p) for p in paths)
    accel, gyro, mag = _concat(recs, "accel"), _concat(recs, "gyro"), _concat(recs, "mag")
    readings = {"accel": accel, "gyro": gyro, "mag": mag}
    for s_name in m.needs:
        if not np.isfinite(readings[s_name]).any():
            raise InputError(f"{where}: no {SENSOR_NAMES[s_name]} readings (all NaN: the recording has none), "
                             f"which --method {method} needs; give a session with one, or a method that does "
                             f"without ({', '.join(n for n, o in CALIBRATION_METHODS.items() if s_name not in o.needs) or 'none'})")
    fsa, fsg, fsm = (_full_scale(recs[0], s) for s in ("accel", "gyro", "mag"))
    if recs[0].get("descriptor") is None:
        # sensor ranges unknown (e.g. a CSV export): look for clipped (flat-topped) readings instead
        from headmon.calibrate.static import check_flat_top
        for s_name, x in readings.items():
            if s_name in m.sensors:
                check_flat_top(x, SENSOR_NAMES[s_name], where)
    if m.one_recording and len(recs) > 1:
        raise ConfigError(f"{method} integrates the gyroscope between still periods, which needs one continuous "
                          f"recording; got {len(recs)} session files (record the procedure in one go)")
    # a recording without a gyroscope, for a method that can do without: the fit gets None
    gyro_in = gyro if "gyro" in m.needs or np.isfinite(gyro).any() else None
    used = Calibration(device_id=base.device_id, sensors={s: base.sensors[s] for s in m.uses_calibration
                                                          if s in base.sensors}) if base is not None else Calibration()
    sensors = m.fit(FitInput(recs, accel, gyro_in, mag, fs, {"accel": fsa, "gyro": fsg, "mag": fsm}, params,
                             base, calibration=used, regions=regions, reference=reference, where=where))
    assert set(sensors) == set(m.sensors), (method, sorted(sensors))
    from headmon.mcapio import file_sha256
    sessions = [{"path": str(p), "sha256": file_sha256(p)} for p in paths]
    # The calibration's date is when its session was recorded (its first sample), not when the
    # fit ran: meaningful for traceability, and the same inputs then give the same file.
    now = iso_from_ns(min(r["t0_ns"] for r in recs)) if recs else utc_now_iso()
    for s in sensors.values():
        s.sessions = sessions
        s.date = now
    new = Calibration(device_id=device_id, sensors=sensors, date=now,
                      history=[{"date": now, "method": method, "sensors": sorted(sensors),
                                "sessions": [str(p) for p in paths]}])
    if base is None:
        return new
    if force and base.device_id and device_id and base.device_id != device_id:
        new.device_id = base.device_id
    return base.merged(new)


def _mag_gyro(recs, cal_src, prior, params, full_scale, where):
    """The thesis's §4.1.3 fit on the level turns of ``recs``: the gyro heading of each session's
    near-level stretch that turns furthest (calibrated with ``cal_src``, re-zeroed on its still
    periods), then :func:`~headmon.calibrate.mag.mag_gyro_fit` on the readings of all of them."""
    from headmon.calibrate.static import check_saturation

    if "gyro" not in cal_src.sensors:
        warnings.warn(f"{where}: mag-gyro takes its reference heading from the gyroscope, which is not calibrated "
                      "here: its gain error goes into the magnetometer's; give --update cal.json with a gyroscope "
                      "calibration (e.g. from --method turntable)", HeadmonWarning, stacklevel=4)
    mags, heads, labels, ups, skipped = [], [], [], [], []
    for i, r in enumerate(recs):
        a_cal, g_cal, _ = apply_calibration(r["accel"], r["gyro"], None, cal_src)
        g_cal, _ = rezero_gyro(a_cal, g_cal, r["fs"], params)
        turn = level_turn_heading(a_cal, g_cal, r["fs"])
        if turn is None:
            skipped.append(r["path"])
            continue
        a, b, h = turn
        mags.append(np.asarray(r["mag"], float)[a:b])
        heads.append(h)
        labels.append(np.full(b - a, i))
        ups.append(a_cal[a:b])
    if not mags:
        raise DegenerateInput(f"{where}: no level turn about z of at least 300 deg (10 s or more with the z axis within "
                              "30 deg of vertical): mag-gyro needs the thesis's rotation session, the device turned "
                              "on a table")
    if skipped:
        warnings.warn(f"{', '.join(skipped)}: no level turn about z of at least 300 deg; not used by mag-gyro",
                      HeadmonWarning, stacklevel=4)
    m = np.concatenate(mags)
    check_saturation(m, full_scale, "magnetometer", where)
    return mag_gyro_fit(m, np.concatenate(heads), session=np.concatenate(labels),
                        up=np.concatenate(ups).mean(axis=0), prior=prior, where=where)


# ----------------------------------------------------------------------------- apply

#: samples per read batch of apply_file (``calibrate apply --batch-size``'s default)
BATCH_SIZE = 1_000_000


@dataclass(frozen=True)
class ApplyResult:
    """What :func:`apply_file` did (the figures of the ``calibration`` record's ``applied`` part,
    with the calibration's method, device and date)."""

    method: str              # the calibration's methods, one per sensor joined ("six-pose+turntable+mag")
    device_id: str | None    # the calibration's device
    date: str | None         # the calibration's date
    sensors: list            # the sensors it calibrates, sorted
    samples: int             # /imu samples calibrated
    uncalibrated: list       # the sensors copied unchanged (the calibration has none for them)
    file_device_id: str | None   # the file's device (its device metadata)
    forced: bool             # applied to another device's data (--force)

    def as_dict(self) -> dict:
        """The summary as the dict apply_file returned before (its keys are the fields)."""
        return dataclasses.asdict(self)


def apply_file(src, cal: Calibration, dst, *, force=False, command=None, batch_size=BATCH_SIZE,
               on_batch=None) -> ApplyResult:
    """Calibrate ``/imu`` of ``src`` into ``dst``; returns an :class:`ApplyResult`.

    The calibration's device id must equal the file's ``device`` metadata ``device_id``
    (``force`` turns a mismatch into a warning). Every other topic, the events and the
    metadata are copied through; a ``calibration`` metadata record is added.
    """
    from headmon.mcapio import StageWriter

    src = Path(src)
    f = _uncalibrated_imu(src, force)
    meta = f.metadata
    dev_id = (meta.get("device") or {}).get("device_id")
    _check_device(cal, dev_id, src, force)
    missing = [s for s in ("accel", "gyro", "mag") if s not in cal.sensors]
    if missing:
        warnings.warn(f"the calibration has no {', '.join(missing)}; those readings are copied unchanged",
                      HeadmonWarning, stacklevel=2)
    topics = f.topics
    n_total = topics["/imu"][1]
    n = 0
    with StageWriter(dst, command=command, inputs=[src]) as w:
        for d in f.iter_batches("/imu", batch_size=batch_size):
            a, g, m = apply_calibration(d["accel"], d["gyro"], d["mag"], cal)
            w.write("/imu", "Imu", d["log_time"], sample_index=d["sample_index"], accel=a, gyro=g, mag=m)
            n += len(d["log_time"])
            if on_batch:
                on_batch(n, n_total)
        _copy_topics(f, w, topics, src, batch_size)
        for name, val in meta.items():
            if name in ("provenance", "calibration"):
                continue
            w.add_metadata(name, val)
        forced = bool(force and cal.device_id and dev_id and cal.device_id != dev_id)
        applied = {"samples": n, "uncalibrated": missing, "file_device_id": dev_id, "forced": forced}
        # the whole calibration file, so the output says exactly what was applied
        w.add_metadata("calibration", {**cal.to_dict(), "applied": applied})
    return ApplyResult(method=cal.method, device_id=cal.device_id, date=cal.date, sensors=sorted(cal.sensors),
                       samples=n, uncalibrated=missing, file_device_id=dev_id, forced=forced)


def _uncalibrated_imu(src: Path, force: bool):
    """``src`` opened (a :class:`headmon.mcapio.StageFile`), refused unless it has ``/imu`` and
    is neither fused nor (without ``force``) calibrated already."""
    from headmon.mcapio import StageFile

    if not src.exists():
        raise InputError(f"{src}: no such file")
    f = StageFile(src)
    if not f.has_topic("/imu"):
        raise InputError(f"{src}: no /imu topic (topics: {', '.join(f.topics) or 'none'}); give the output of "
                         "`headmon ingest`")
    # /orientation is what `headmon fuse` (and laps' speed MCAP) adds; the rest derive from it
    derived = [t for t in ("/orientation", "/accel_world", "/imu_filtered", "/speed") if f.has_topic(t)]
    if f.has_topic("/orientation"):
        raise InputError(f"{src} is already fused ({', '.join(derived)} computed from the uncalibrated /imu, which "
                         "calibrating /imu alone would leave stale); calibrate apply belongs before fuse: apply the "
                         "calibration to the `headmon ingest` output, then run `headmon fuse` on the result "
                         "(nothing was written)")
    meta = f.metadata
    if "calibration" in meta and not force:
        raise InputError(f"{src} is already calibrated ({meta['calibration'].get('method')}); calibrating twice "
                         "would apply the correction twice. Give the raw file, or --force")
    return f


def _check_device(cal: Calibration, dev_id, src: Path, force: bool) -> None:
    """The calibration's device against the file's: a mismatch refused (a warning with
    ``force``), a missing id on either side a warning (stacklevel: apply_file's caller)."""
    if cal.device_id and dev_id and cal.device_id != dev_id:
        if not force:
            raise ConfigError(f"the calibration is for device {cal.device_id!r} but {src} was recorded by "
                              f"{dev_id!r}; use that device's calibration, or --force to apply it anyway")
        warnings.warn(f"applying the calibration of {cal.device_id!r} to data of {dev_id!r} (--force)",
                      HeadmonWarning, stacklevel=3)
    elif not cal.device_id or not dev_id:
        warnings.warn(f"cannot check the device: the calibration's device id is {cal.device_id!r} and the file's "
                      f"is {dev_id!r}", HeadmonWarning, stacklevel=3)


def _copy_topics(f, w, topics: dict, src: Path, batch_size: int) -> None:
    """Every topic (``topics``: ``f.topics``) of ``f`` but ``/imu`` copied to the writer ``w`` as it is (events as events);
    a topic that cannot be read is a warning (stacklevel: apply_file's caller)."""
    for topic, (schema, _count) in topics.items():
        if topic == "/imu":
            continue
        msgtype = schema.split("/")[-1]
        if msgtype == "Event":
            ev = f.events(topic)
            if ev:
                w.write_events(topic, [e["log_time"] for e in ev], [e["sample_index"] for e in ev],
                               [e["kind"] for e in ev], [e["detail"] for e in ev])
            continue
        try:
            for d in f.iter_batches(topic, batch_size=batch_size):
                t = d.pop("log_time")
                w.write(topic, msgtype, t, **d)
        except (InputError, KeyError) as e:
            warnings.warn(f"{src}: topic {topic} ({schema}) not copied: {e}", HeadmonWarning, stacklevel=3)


# ----------------------------------------------------------------------------- check

POSE_MISMATCH_DEG = 10.0   # the validation pose is held by hand to a degree or two

def parse_mg3(text) -> tuple:
    """``x,y,z`` (``--expect-mg``) as three floats."""
    if isinstance(text, (tuple, list)):
        return tuple(float(v) for v in text)
    try:
        exp = tuple(float(v) for v in str(text).split(","))
        if len(exp) != 3 or not all(np.isfinite(exp)):
            raise ValueError
    except ValueError:
        raise ConfigError(f"--expect-mg takes three numbers x,y,z in mg, got {text!r}") from None
    return exp


@dataclass(frozen=True)
class CheckParams:
    """Tuning of ``headmon calibrate check`` (its options come from these fields)."""

    expected_mg: tuple = param((-707.1, -707.1, 0.0), "Known acceleration of the still validation pose, x,y,z "
                                                      "(thesis: 45 deg, -707,-707,0).", unit="mg",
                               option="--expect-mg", parse=parse_mg3)
    still: StaticParams = StaticParams()

    def __post_init__(self):
        check(self)
        object.__setattr__(self, "expected_mg", parse_mg3(self.expected_mg))


@dataclass(frozen=True)
class CheckResult:
    """Table 4.1 of the thesis for one validation recording (:func:`check_file`): the means of its
    longest still period before and after calibration (mg) and the error per axis."""

    samples: list                # [start, stop) of the still period used
    expected_mg: list            # (3,) the pose's known acceleration
    pre_calibration_mg: list     # (3,) mean raw reading
    post_calibration_mg: list    # (3,) mean calibrated reading
    error_pct: list              # (3,) |post - expected| / |expected| in %, None where |expected| < 10 mg
    pre_error_pct: list          # the same before calibration
    post_error_mg: list          # (3,) post - expected
    source: str                  # the recording
    direction_mismatch_deg: float | None = None   # angle between the measured and expected gravity (None: no angle)

    def as_dict(self) -> dict:
        """The table as ``calibrate check --json`` prints it (no ``direction_mismatch_deg`` without an angle)."""
        d = dataclasses.asdict(self)
        if d["direction_mismatch_deg"] is None:
            del d["direction_mismatch_deg"]
        return d


def check_file(src, cal: Calibration, params: CheckParams = CheckParams()) -> CheckResult:
    """Table 4.1 of the thesis for a still validation recording: pre/post means and error %."""
    from headmon.calibrate.accel import validation_table

    expected_mg, still = params.expected_mg, params.still

    if "accel" not in cal.sensors:
        raise ConfigError("the calibration has no accelerometer to check")
    rec = read_imu(src)
    a_cal, _, _ = apply_calibration(rec["accel"], None, None, cal)
    exp = np.asarray(expected_mg, float) / 1000 * GRAVITY
    # an accelerometer-only recording (AX3, GENEActiv) finds its still poses by the accelerometer alone
    gyro = rec["gyro"] if rec["gyro"] is not None and np.isfinite(rec["gyro"]).any() else None
    out = validation_table(rec["accel"], a_cal, exp, rec["fs"], gyro, still, where=str(src))
    out["source"] = str(src)
    # the error % only means something if the pose held is the expected one
    post = np.asarray(out["post_calibration_mg"], float)
    e = np.asarray(out["expected_mg"], float)
    if np.linalg.norm(post) > 0 and np.linalg.norm(e) > 0:
        ang = float(np.degrees(np.arccos(np.clip(post @ e / np.linalg.norm(post) / np.linalg.norm(e), -1, 1))))
        out["direction_mismatch_deg"] = ang
        if ang > POSE_MISMATCH_DEG:
            warnings.warn(f"{src}: the measured gravity direction ({', '.join(f'{v:.0f}' for v in post)} mg) is "
                          f"{ang:.0f} deg from the expected pose ({', '.join(f'{v:.1f}' for v in e)} mg): the "
                          "recording is not that pose, so the error % compares different poses; give the pose's "
                          "acceleration with --expect-mg X,Y,Z", HeadmonWarning, stacklevel=2)
    return CheckResult(**out)


# ----------------------------------------------------------------------------- noise

@dataclass(frozen=True)
class NoiseParams:
    """Tuning of ``headmon calibrate noise`` (its options come from these fields)."""

    min_duration_s: float = param(60.0, "Shortest recording accepted.", unit="s", range={"above": 0})

    def __post_init__(self):
        check(self)


@dataclass(frozen=True)
class NoiseResult(RecordResult):
    """The noise figures of a still recording (:func:`noise_file`); :meth:`as_dict` is the
    ``headmon-noise`` JSON document (noise.json) it writes, every key."""

    device_id: str | None
    source: str
    calibrated: bool            # the readings were calibrated (``--cal``, or a calibrated file)
    sample_rate_hz: float
    duration_s: float
    sensors: dict               # per sensor: variance, kurtosis, Allan deviation and its read-outs (Table 4.2)
    filter: dict                # the filter noise values fuse --noise reads (headmon.calibrate.noise.filter_noise)
    sensors_absent: list[str] | None   # sensors the recording has no readings of (None: all present)
    record: dict = field(repr=False, compare=False, default_factory=dict)


def noise_file(src, dst=None, *, params: NoiseParams = NoiseParams(),
               calibration: Calibration | None = None) -> NoiseResult:
    """Noise figures (:class:`NoiseResult`; the document also written to ``dst`` as JSON) of a
    still recording."""
    min_duration_s = params.min_duration_s
    rec = read_imu(src)
    a, g, m = rec["accel"], rec["gyro"], rec["mag"]
    if calibration is not None:
        a, g, m = apply_calibration(a, g, m, calibration)
    desc = rec.get("descriptor")
    lsb = None
    if desc is not None and calibration is None and "calibration" not in rec["metadata"]:
        lsb = {"accel": list(desc.accel_sens), "gyro": list(desc.gyro_sens), "mag": list(desc.mag_sens)}
    res = noise(a, g, m, rec["fs"], min_duration_s=min_duration_s, lsb=lsb, where=str(src))
    res = {"format": "headmon-noise", "version": 1, "device_id": rec["device"].get("device_id"),
           "source": str(src), "calibrated": calibration is not None or "calibration" in rec["metadata"], **res}
    if dst is not None:
        save_json(res, dst)
    return NoiseResult.from_record(res)


# ----------------------------------------------------------------------------- imucal

def import_imucal(path, device_id=None, sens_from=None) -> Calibration:
    d = read_json(path, "imucal calibration file")
    accel_sens = gyro_sens = None
    if sens_from is not None:
        rec_meta = _device_meta(sens_from)
        accel_sens, gyro_sens = rec_meta.get("accel_sens"), rec_meta.get("gyro_sens")
        device_id = device_id or rec_meta.get("device_id")
    return from_imucal(d, device_id=device_id, accel_sens=accel_sens, gyro_sens=gyro_sens, where=str(path))


def _device_meta(path):
    from headmon.mcapio import StageFile
    dev = StageFile(path).metadata.get("device") or {}
    if not dev:
        raise InputError(f"{path}: no device metadata (sensitivities); give the output of `headmon ingest`")
    return dev


def export_imucal(cal: Calibration) -> dict:
    return to_imucal(cal)
