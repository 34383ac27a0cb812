"""File wrapper of ``headmon stats``: fused.mcap (+ activities.parquet) -> stats.parquet
(+ spectra.parquet), in one pass over the file in batches.

Reads ``/imu`` (gyro, sample index), ``/orientation`` (quaternion, gyro bias, flags) and
``/accel_world`` of ``headmon fuse``'s output, aligned on their log times batch by batch, so
a day-long file is never held in memory; the signals and statistics are those of
:mod:`headmon.stats.core`. Both outputs are written all or nothing
(:func:`headmon.mcapio.atomic_outputs`), with the units in the Parquet schema metadata
(``units``: column -> unit, where ``per row: see column unit`` means the row's ``unit``
column; each field also carries its own ``unit``; ``signal_units``: signal -> unit) and the
parameters, counts and provenance (headmon version, command, sha256 of the inputs) under
``headmon``.
"""
from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

from headmon.errors import HeadmonWarning, InputError
from headmon.fuse.core import FLAG_INIT, FLAG_INVALID
from headmon.fuse.headframe import frame_name, head_frame_meta, sensor_to_head
from headmon.mcapio.tables import read_table, write_table
from headmon.rate import estimate_rate_hz, rate_from_metadata
from headmon.stats.summary import StatsSummary
from headmon.stats.core import SIGNAL_UNITS, SIGNALS, SPECTRA_UNITS, STATS_UNITS, StatsAccumulator, \
    StatsParams, head_signals, scope_of

if TYPE_CHECKING:
    from headmon.mcapio import StageFile
    from headmon.stats.daily import DailyAccumulator
    from headmon.stats.timerange import TimeRange

TOPICS = ("/imu", "/orientation", "/accel_world")
NON_WEAR = "non-wear"   # the activities' label of the device off the head (headmon.classify.nonwear)


class Activities(TypedDict):
    """An activities table as :func:`read_activities` reads it: the windows sorted by start,
    their labels, the distinct labels (sorted) and each window's index into them."""

    t_start_ns: np.ndarray
    t_end_ns: np.ndarray
    label: np.ndarray
    labels: list[str]
    label_index: np.ndarray


def read_activities(path) -> Activities:
    """``t_start_ns``, ``t_end_ns`` (sorted by start), ``label`` (str) of an activities table
    (Parquet, or the CSV of ``classify predict -o activities.csv``), plus ``labels`` (the
    distinct labels, sorted). InputError for a file that is not one."""
    path = Path(path)
    tb = read_table(path, columns=("t_start_ns", "t_end_ns", "label"),
                    hint="--activities takes the output of `headmon classify predict` (an activities table has "
                         "window, t_start_ns, t_end_ns, label)")
    a = np.asarray(tb.column("t_start_ns").to_numpy(zero_copy_only=False), np.int64)
    b = np.asarray(tb.column("t_end_ns").to_numpy(zero_copy_only=False), np.int64)
    lab = np.array([None if v is None else str(v) for v in tb.column("label").to_pylist()], dtype=object)
    keep = np.array([v is not None for v in lab], bool) & (b > a)
    a, b, lab = a[keep], b[keep], lab[keep]
    o = np.argsort(a, kind="stable")
    a, b, lab = a[o], b[o], lab[o]
    labels = sorted(set(lab.tolist()))
    if "all" in labels:
        raise InputError(f"{path}: an activity is labelled 'all', the name of the whole-recording scope; "
                         "rename it in the activities table")
    index = {k: i for i, k in enumerate(labels)}
    return {"t_start_ns": a, "t_end_ns": b, "label": lab, "labels": labels,
            "label_index": np.array([index[v] for v in lab], np.int64)}


def _aligned_batches(f: StageFile, batch_size: int, unmatched: list[int],
                     rng: TimeRange | None = None) -> Iterator[dict[str, np.ndarray]]:
    """Dicts of the /imu, /orientation and /accel_world fields for the log times all three
    have, batch by batch (each topic read by its own iterator; at most about two batches
    of each held). ``unmatched[0]`` counts the samples of one topic that no other has.
    ``rng``: a :class:`headmon.stats.timerange.TimeRange`, only its samples (start <= t < end)."""
    lo = None if rng is None else rng.start_ns
    hi = None if rng is None or rng.end_ns is None else rng.end_ns - 1   # the reader's window ends inclusive
    its = {tp: f.iter_batches(tp, batch_size=batch_size, start_ns=lo, end_ns=hi) for tp in TOPICS}
    nothing = {"log_time": np.zeros(0, np.int64)}   # before the first read
    buf: dict[str, dict[str, np.ndarray]] = {tp: nothing for tp in TOPICS}
    done = {tp: False for tp in TOPICS}

    def empty(tp: str) -> bool:
        return len(buf[tp]["log_time"]) == 0

    while True:
        for tp in TOPICS:
            while empty(tp) and not done[tp]:
                try:
                    buf[tp] = next(its[tp])
                except StopIteration:
                    done[tp] = True
        if any(empty(tp) for tp in TOPICS):
            unmatched[0] += sum(len(buf[tp]["log_time"]) for tp in TOPICS)
            for tp in TOPICS:   # what is left of the others cannot match: count it, unread
                if not done[tp]:
                    unmatched[0] += sum(len(d["log_time"]) for d in its[tp])
            return
        cut = min(int(buf[tp]["log_time"][-1]) for tp in TOPICS)
        take: dict[str, dict[str, np.ndarray]] = {}
        for tp in TOPICS:
            d = buf[tp]
            k = int(np.searchsorted(d["log_time"], cut, side="right"))
            take[tp] = {name: v[:k] for name, v in d.items()}
            buf[tp] = {name: v[k:] for name, v in d.items()}
        t = take["/imu"]["log_time"]
        if all(np.array_equal(t, take[tp]["log_time"]) for tp in TOPICS[1:]):
            # fuse's own output: one row per sample in each
            pos: dict[str, slice | np.ndarray] = {tp: slice(None) for tp in TOPICS}
        else:
            for tp in TOPICS[1:]:
                t = np.intersect1d(t, take[tp]["log_time"], assume_unique=True)
            unmatched[0] += sum(len(take[tp]["log_time"]) - len(t) for tp in TOPICS)
            pos = {tp: np.searchsorted(take[tp]["log_time"], t) for tp in TOPICS}
        if len(t) == 0:
            continue
        imu, ori, acc = (take[tp] for tp in TOPICS)
        yield {"t_ns": t, "sample_index": imu["sample_index"][pos["/imu"]], "gyro": imu["gyro"][pos["/imu"]],
               "orientation": ori["orientation"][pos["/orientation"]], "rpy": ori["rpy"][pos["/orientation"]],
               "gyro_bias": ori["gyro_bias"][pos["/orientation"]], "flags": ori["flags"][pos["/orientation"]],
               "accel_world": acc["accel"][pos["/accel_world"]]}


def _section(meta: dict, key: str) -> dict:
    """``meta[key]`` when it is a dict, else {} (a file written without that section)."""
    v = meta.get(key)
    return v if isinstance(v, dict) else {}


def still_spans_of(meta) -> list[tuple[int, int]]:
    """``[(t0_ns, t1_ns)]`` of the still spans ``fuse`` measured the gyroscope bias on (its
    ``fusion.gyro_bias.spans``; up to 200 listed, evenly spaced, on a long recording); []
    for a file fused without them."""
    gb = _section(_section(meta, "fusion"), "gyro_bias")
    out: list[tuple[int, int]] = []
    for sp in gb.get("spans") or []:
        try:
            a, b = int(sp["t0_ns"]), int(sp["t1_ns"])
        except (KeyError, TypeError, ValueError):
            continue
        if b > a:
            out.append((a, b))
    return sorted(out)


def noise_floor_of(noise: dict, q_sensor_to_head=None, where="noise file") -> np.ndarray:
    """The white-noise density (6,) of angvel_x/y/z ((deg/s)^2/Hz) and linacc_x/y/z
    ((m/s^2)^2/Hz) from ``calibrate noise``'s figures: the one-sided density ``S`` per sensor
    axis (``noise_density_one_sided``, unit/sqrt(Hz); ``S^2`` is the density), rotated into
    the head axes when the file has a head frame (head axis i: sum_j R_ij^2 S_j^2)."""
    from headmon.fuse.headframe import head_rates

    sensors: Any = noise.get("sensors") if isinstance(noise, dict) else None   # JSON: checked below
    try:
        g = np.degrees(np.asarray(sensors["gyro"]["noise_density_one_sided"], np.float64)) ** 2
        a = np.asarray(sensors["accel"]["noise_density_one_sided"], np.float64) ** 2
        if g.shape != (3,) or a.shape != (3,) or not (np.isfinite(g).all() and np.isfinite(a).all()):
            raise ValueError
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}: no gyro and accel noise_density_one_sided (3 axes each); --noise takes the JSON "
                         "of `headmon calibrate noise still.mcap -o noise.json`") from None
    if q_sensor_to_head is not None:
        m2 = head_rates(np.eye(3), q_sensor_to_head) ** 2    # row j: sensor axis j in head axes
        g, a = m2.T @ g, m2.T @ a
    return np.concatenate([g, a])


def recording_name(path) -> str:
    """The default recording id: the file name up to its first dot (``s1.fused.mcap`` -> ``s1``)."""
    return Path(path).name.split(".")[0] or Path(path).name


_INTS = {"n_samples", "psd_n_segments", "turns_n"}
_STRS = {"recording", "device", "session", "frame", "scope", "signal", "unit", "note", "psd_floor_source"}


def _write(path, cols: dict, units: dict, meta: dict) -> None:
    """One stats or spectra table through the one table writer: text, integer and float
    columns as such, the units and ``signal_units`` and the summary (``headmon``) in its schema."""
    import pyarrow as pa

    out: dict[str, Any] = {}
    types: dict[str, pa.DataType] = {}
    for k, v in cols.items():
        if k in _STRS:
            out[k], types[k] = [None if x is None else str(x) for x in v], pa.string()
        elif k in _INTS:
            out[k], types[k] = [None if x is None else int(x) for x in v], pa.int64()
        else:
            out[k], types[k] = np.asarray(v, float), pa.float64()
    write_table(path, out, {k: u for k, u in units.items() if u}, atomic=False, types=types,
                metadata={"signal_units": json.dumps({s: SIGNAL_UNITS[s] for s in SIGNALS}), "headmon": meta})


def _write_daily(path, cols, labels, recording, device, session, frame, summary) -> None:
    """The daily table (:mod:`headmon.stats.daily`): identity columns, then the day's."""
    import pyarrow as pa

    from headmon.stats.daily import daily_units

    n = len(cols["date"])
    out = {"recording": [recording] * n, "device": [device] * n, "session": [session] * n, "frame": [frame] * n,
           **cols}
    types = {}
    for k, v in out.items():
        if k in ("recording", "device", "session", "frame", "date", "timezone"):
            out[k], types[k] = [None if x is None else str(x) for x in v], pa.string()
        elif k in ("partial_day", "valid_day"):
            out[k], types[k] = [bool(x) for x in v], pa.bool_()
        elif k in ("day_start_ns", "turns_n", "walk_bouts_n", "steps_n"):   # turns_n None: no gyroscope
            out[k], types[k] = [None if x is None else int(x) for x in v], pa.int64()
        else:
            out[k], types[k] = np.asarray(v, float), pa.float64()
    write_table(path, out, {k: u for k, u in daily_units(labels).items() if u}, atomic=False, types=types,
                metadata={"headmon": summary})


def _open_fused(src) -> StageFile:
    """``src`` as a fused file; InputError unless it holds the three topics of ``fuse``, /imu and
    /orientation with samples."""
    from headmon.mcapio import StageFile

    f = StageFile(src)
    topics = f.topics
    missing = [tp for tp in TOPICS if tp not in topics]
    if missing:
        have = ", ".join(sorted(topics)) or "no topics"
        raise InputError(f"{src}: no {', '.join(missing)} ({have}); stats needs the output of `headmon fuse` "
                         f"(run `headmon fuse {src} -o fused.mcap` first)")
    if topics["/imu"][1] == 0 or topics["/orientation"][1] == 0:
        raise InputError(f"{src}: /imu or /orientation has no samples; nothing to summarise")
    return f


def _time_span(f: StageFile) -> tuple[int, int]:
    """The first and last log time of a file :func:`_open_fused` accepted."""
    span = f.time_range
    assert span is not None   # _open_fused: /imu has samples, so the file has messages
    return span


def _clip_activities(act: Activities, rng: TimeRange) -> Activities:
    """The windows cut to the range (a walking bout too): samples outside count nowhere."""
    a, b, keep = rng.clip_windows(act["t_start_ns"], act["t_end_ns"])
    return {**act, "t_start_ns": a[keep], "t_end_ns": b[keep], "label": act["label"][keep],
            "label_index": act["label_index"][keep]}


def _without_non_wear(act: Activities) -> Activities:
    """The device off the head: no scope of its own, out of 'all' (issue 29: statistics of worn
    time); its windows get label index -2."""
    labels = act["labels"]
    if NON_WEAR not in labels:
        return act
    j = labels.index(NON_WEAR)
    li = act["label_index"]
    return {**act, "labels": labels[:j] + labels[j + 1:],
            "label_index": np.where(li == j, -2, np.where(li > j, li - 1, li))}


def _noise_floor(noise, meta: dict, q_s2h, src) -> tuple[np.ndarray, str] | None:
    """``(density (6,), source)`` of the noise floor: ``--noise``, else the calibration's noise
    figures; None: neither (the still spans will give it)."""
    if noise is not None:
        from headmon.fuse.files import load_noise
        try:
            nz = load_noise(noise)
        except InputError as e:   # a missing or unreadable file: the one line names the option too
            raise InputError(f"--noise {e}") from None
        return noise_floor_of(nz, q_s2h, f"--noise {noise}"), f"calibrate noise ({Path(noise).name})"
    if isinstance(meta.get("calibration"), dict) and isinstance(meta["calibration"].get("noise"), dict):
        return (noise_floor_of(meta["calibration"]["noise"], q_s2h, f"{src}: calibration.noise"),
                "calibrate noise (the calibration's figures)")
    return None


@dataclass
class _Pass:
    """The one pass over the file: what every batch needs (the activities, the still spans,
    the accumulators' settings) and what it gathers. The accumulators are made at the first
    batch, when the rate is known (from the metadata, else from that batch's time steps)."""

    src: str
    rate: float | None
    labels: list[str]
    params: StatsParams
    floor: tuple[np.ndarray, str] | None
    absent: tuple[str, ...]
    act: Activities | None
    spans: list[tuple[int, int]]
    q_s2h: np.ndarray | None
    tz: Any = None
    daily: bool = False
    acc: StatsAccumulator | None = None
    day_acc: DailyAccumulator | None = None
    unmatched: list[int] = field(default_factory=lambda: [0])
    t_first: int | None = None
    t_last: int | None = None
    n_in_windows: int = 0
    n_non_wear: int = 0
    n_non_wear_kept: int = 0
    span_a: np.ndarray = field(init=False)
    span_b: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.span_a = np.array([a for a, _ in self.spans], np.int64)
        self.span_b = np.array([b for _, b in self.spans], np.int64)

    def add(self, d: dict[str, np.ndarray]) -> None:
        """One aligned batch (:func:`_aligned_batches`) into the accumulators."""
        acc = self.acc if self.acc is not None else self._start(d["t_ns"])
        x = head_signals(d["gyro"], d["accel_world"], d["orientation"], d["gyro_bias"], rpy=d["rpy"],
                         sensor_to_head=self.q_s2h)
        valid = (d["flags"] & (FLAG_INIT | FLAG_INVALID)) == 0
        sc, nw, valid = self._scopes(d["t_ns"], valid)
        acc.update(d["t_ns"], x, scope=sc, sample_index=d["sample_index"], valid=valid, still=self._still(d["t_ns"]))
        if self.day_acc is not None:
            self.day_acc.update(d["t_ns"], x, scope=sc, sample_index=d["sample_index"], valid=valid, non_wear=nw)
        self.t_first = int(d["t_ns"][0]) if self.t_first is None else self.t_first
        self.t_last = int(d["t_ns"][-1])

    def _start(self, t_ns: np.ndarray) -> StatsAccumulator:
        """The accumulators, at the rate of the metadata or else of the first batch's time steps."""
        if self.rate is None:
            self.rate = estimate_rate_hz(t_ns)
            self.params.check_rate(self.rate, self.src)
        self.acc = StatsAccumulator(self.rate, self.labels, self.params, noise_floor=self.floor, absent=self.absent)
        if self.daily:
            from headmon.stats.daily import DailyAccumulator
            self.day_acc = DailyAccumulator(self.rate, self.labels, self.params, self.tz, absent=self.absent)
        return self.acc

    def _scopes(self, t_ns: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray]:
        """``(scope, non_wear, valid)`` of the batch's samples: the activity window's label index
        (-1 outside every window; None without activities), the non-wear samples (None without
        activities), and ``valid`` without them; counts the samples in windows and non-wear."""
        if self.act is None:
            return None, None, valid
        act = self.act
        sc = scope_of(t_ns, act["t_start_ns"], act["t_end_ns"], act["label_index"])
        nw = sc == -2
        self.n_in_windows += int((sc >= 0).sum() + nw.sum())
        self.n_non_wear += int(nw.sum())
        self.n_non_wear_kept += int((nw & valid).sum())
        return np.where(nw, -1, sc), nw, valid & ~nw

    def _still(self, t_ns: np.ndarray) -> np.ndarray | None:
        """The samples inside a still span of ``fuse`` (None: no spans, the floor is known)."""
        if not self.spans:
            return None
        pos = np.searchsorted(self.span_a, t_ns, side="right") - 1
        return (pos >= 0) & (t_ns <= self.span_b[np.maximum(pos, 0)])


def _check_pass(run: _Pass, f: StageFile, rng: TimeRange | None, activities) -> StatsAccumulator:
    """The pass's accumulator; InputError when no sample was read (a range in a gap, or topics
    that share no log time), a warning when no sample fell in an activity window."""
    src = run.src
    if run.acc is None and rng is not None:
        from headmon.stats.timerange import iso
        given = " ".join(f"{b.option} {b.text}" for b in (rng.start, rng.end) if b is not None)
        t0, t1 = _time_span(f)
        raise InputError(f"{src}: no sample in the range {given}" + (f" ({rng.source})" if rng.source else "")
                         + f": the recording runs from {iso(t0, rng.tz)} to {iso(t1, rng.tz)} "
                         "and the range falls in a gap of it")
    if run.acc is None:
        raise InputError(f"{src}: /imu, /orientation and /accel_world share no log time; stats needs the three "
                         "topics of one `headmon fuse` run")
    if run.act is not None and run.n_in_windows == 0 and rng is not None:
        warnings.warn(f"{activities}: no activity window inside the range of {src} (--start/--end): only the 'all' "
                      "scope has data", HeadmonWarning, stacklevel=3)
    elif run.act is not None and run.n_in_windows == 0:
        warnings.warn(f"{activities}: no activity window overlaps {src} (windows and recording are at different "
                      "times): only the 'all' scope has data; pass the activities of this recording",
                      HeadmonWarning, stacklevel=3)
    return run.acc


def _summary(run: _Pass, acc: StatsAccumulator, activities, meta: dict, frame: str, command) -> dict[str, Any]:
    """The ``headmon`` metadata of the outputs: the counts of the pass, the parameters, the
    methods and their citations, and the provenance."""
    from headmon.mcapio import provenance
    from headmon.stats.core import ABSENT_NOTE

    assert run.rate is not None   # set by the metadata or the first batch, and acc exists
    rate, params, absent, src = run.rate, run.params, run.absent, run.src
    return {"source": src, "activities": None if activities is None else str(activities),
            "rate_hz": rate, "samples": acc.n_seen, "excluded_samples": acc.n_excluded - run.n_non_wear_kept,
            # the device off the head (the activities' non-wear windows): left out of every scope
            "non_wear_samples": run.n_non_wear, "non_wear_s": run.n_non_wear / rate,
            "worn_s": (acc.n_seen - run.n_non_wear) / rate,
            "unmatched_samples": run.unmatched[0], "gaps": acc.n_gaps, "t_start_ns": run.t_first,
            "t_end_ns": run.t_last, "frame": frame, "head_frame": head_frame_meta(meta),
            "scopes": acc.scopes, "segment_samples": acc.nperseg, "parameters": params.to_dict(),
            "provenance": provenance(command, [p for p in (src, activities) if p is not None]),
            "method": "Carriot, Jamali, Chacron & Cullen 2014 (J Neurosci 34:8347)",
            "spectrum": {"estimate": "Welch 1967 (Hann, 50 % overlap)",
                         "fit": "two power laws joined at a breakpoint, least squares in log-log (Carriot et al. "
                                "2014; exhaustive breakpoint search, cf. Muggeo 2003)",
                         "intervals": f"95 % percentile intervals, moving-block bootstrap over Welch segments "
                                      f"(Kunsch 1989; Politis & Romano 1994), {params.bootstrap} replicates",
                         "noise_floor": acc.floor()[1], "still_spans": len(run.spans),
                         "fit_high_hz": params.fit_high_at(rate)},
            "quantile_resolution": f"within {params.quantile_rel:.2%} of the value (1e-4 of the unit near 0)",
            # what the recording measures: an accelerometer-only device has no angular rate (headmon.fuse.tilt)
            "sensors": {"gyroscope": not absent, "signals_not_measured": list(absent),
                        "note": ABSENT_NOTE if absent else None}}


def stats_file(src, dst, activities=None, spectra_out=None, params: StatsParams = StatsParams(), recording=None,
               session=None, command=None, batch_size=100_000, noise=None, daily_out=None, daily=None, start=None,
               end=None, range_source=None) -> StatsSummary:
    """Statistics of ``src`` (fused MCAP) into ``dst`` (stats.parquet) and, when given,
    ``spectra_out`` (spectra.parquet) and ``daily_out`` (daily.parquet, :mod:`headmon.stats.daily`
    with ``daily``: :class:`~headmon.stats.daily.DailyParams`); ``activities``: an
    activities.parquet path or None. Windows labelled ``non-wear`` are left out of every scope
    (``all`` is the worn time) and counted in ``non_wear_s``.
    ``noise``: a noise.json path of ``calibrate noise`` (the spectra's noise floor; without
    it, the floor comes from the file's calibration when that holds noise figures, else from
    the still spans ``fuse`` found). ``start``, ``end``: a time range (``--start``/``--end``,
    :mod:`headmon.stats.timerange`: ISO 8601, or seconds from the first sample; a wall-clock time
    in ``daily.tz`` (``--tz``), else the recorded zone): only its samples count, every output
    covers it and records it (``range`` in the metadata); ``range_source`` names where the
    bounds came from in messages. Returns a :class:`~headmon.stats.summary.StatsSummary`
    (rate, samples, scopes, excluded samples, gaps, rows; ``as_dict()`` every key)."""
    from headmon.fuse.tilt import no_gyroscope
    from headmon.mcapio import atomic_outputs
    from headmon.stats.core import GYRO_SIGNALS

    f = _open_fused(src)
    act = read_activities(activities) if activities is not None else None
    rng = None
    if start is not None or end is not None:
        from headmon.stats.timerange import resolve
        t0, t1 = _time_span(f)
        rng = resolve(start, end, f.metadata, t0, t1, daily.tz if daily else None, str(src), range_source)
        act = None if act is None else _clip_activities(act, rng)
    act = None if act is None else _without_non_wear(act)
    labels = act["labels"] if act else []
    meta = f.metadata
    rate = rate_from_metadata(meta)
    if rate is not None:
        params.check_rate(rate, str(src))
    device = _section(meta, "device").get("device_id")
    recording = recording_name(src) if recording is None else recording
    q_s2h = sensor_to_head(meta)   # None: a file fused without a head frame (or before there was one)
    absent = GYRO_SIGNALS if no_gyroscope(f, meta) else ()   # accelerometer only: angvel rows NaN with a note
    frame = frame_name(meta)
    floor = _noise_floor(noise, meta, q_s2h, src)   # --noise, else a calibration's noise figures, else still spans
    run = _Pass(str(src), rate, labels, params, floor, absent, act, still_spans_of(meta) if floor is None else [],
                q_s2h, daily=daily_out is not None)
    if daily_out is not None:
        from headmon.stats.daily import DailyParams, resolve_tz
        daily = daily or DailyParams()
        run.tz, tz_name, tz_source = resolve_tz(daily.tz, meta, str(src))
        if act is None:
            warnings.warn(f"{src}: --daily without --activities: no non-wear is known, every recorded sample counts "
                          "as worn and there are no activities or walking bouts", HeadmonWarning, stacklevel=2)
    for d in _aligned_batches(f, batch_size, run.unmatched, rng):
        run.add(d)
    acc = _check_pass(run, f, rng, activities)
    cols, spec = acc.result()
    n_rows = len(cols["scope"])
    ident = {"recording": [recording] * n_rows, "device": [device] * n_rows, "session": [session] * n_rows,
             "frame": [frame] * n_rows}
    summary = _summary(run, acc, activities, meta, frame, command)
    if rng is not None:
        from headmon.stats.timerange import metadata as range_metadata
        summary["range"] = range_metadata(rng, run.t_first, run.t_last, acc.n_seen)
    n_spec = len(spec["scope"])
    day_cols = None
    if run.day_acc is not None:
        from headmon.stats.daily import walking_bouts
        assert daily is not None   # DailyParams() when not given, with daily_out
        day_cols = run.day_acc.result(daily, tz_name, walking_bouts(f, act, daily, run.tz), where=str(src))
        summary["daily"] = {"timezone": tz_name, "timezone_source": tz_source, "parameters": daily.__dict__,
                            "days": len(day_cols["date"]), "valid_days": int(sum(day_cols["valid_day"])),
                            "rule": f"valid_day: wear_h >= {daily.valid_day_h:g} (GGIR's default 16 h)"}
    with atomic_outputs(dst, spectra_out, daily_out, suffixes=[".parquet.tmp"] * 3) as (t_dst, t_spec, t_day):
        _write(t_dst, {**ident, **cols}, STATS_UNITS, summary)
        if t_spec is not None:
            _write(t_spec, {"recording": [recording] * n_spec, "device": [device] * n_spec,
                            "session": [session] * n_spec, "frame": [frame] * n_spec, **spec}, SPECTRA_UNITS, summary)
        if t_day is not None:
            _write_daily(t_day, day_cols, labels, recording, device, session, frame, summary)
    summary["rows"] = n_rows
    summary["daily_table"] = day_cols
    summary["spectra_rows"] = n_spec if spectra_out else None
    summary["table"] = {k: cols[k] for k in ("scope", "signal", "sd", "kurtosis", "psd_transition_hz",
                                             "psd_transition_lo_hz", "psd_transition_hi_hz", "note")}
    return StatsSummary.from_record(summary)
