"""Daily summaries of an all-day recording, the way clinics read accelerometry: per calendar day
wear time, a valid-day flag, time per activity and head motion over worn time only
(``headmon stats FUSED --activities ACTIVITIES --daily daily.parquet``).

Wear is the activities table's: every sample outside its ``non-wear`` windows
(:mod:`headmon.classify.nonwear`) counts as worn; without an activities table every sample does.

One row per (recording, calendar day) in the recording's time zone (``--tz``, else a ``timezone``
the recording's metadata holds, else UTC, said so in a warning); a day the recording does not
cover from midnight to midnight (within a minute) is ``partial_day``. ``valid_day``: at least
``valid_day_h`` hours worn (default 16, GGIR's default rule, ``includedaycrit = 16``; van Hees
et al. 2013, PLoS ONE 8:e61691 and the GGIR documentation). A recording with no wear at all
(under a minute worn) still gives one row per day, every day invalid, and one warning.

Columns (units in the table's schema):

- ``date`` (YYYY-MM-DD), ``timezone``, ``day_start_ns``, ``recorded_h`` (samples recorded that
  day), ``wear_h``, ``non_wear_h``, ``partial_day``, ``valid_day``;
- per activity label L of the activities table (non-wear excluded): ``time_h_L`` (worn samples
  in L's windows) and ``angvel_sd_dps_L`` (the head's angular-rate SD, the three axes together:
  sqrt(SD_x^2 + SD_y^2 + SD_z^2), deg/s; NaN under ``--min-duration`` of L that day), and
  ``angvel_sd_dps`` over all worn samples;
- yaw head turns over worn time (the turns of ``headmon stats``: :class:`StatsParams`):
  ``turns_n``, ``turns_per_worn_h``, ``turn_peak_p50_dps``, ``turn_peak_p95_dps``,
  ``turn_amp_p50_deg``, ``turn_amp_p95_deg``; a recording without a gyroscope (an
  accelerometer-only device) has NaN angular-rate SDs and turn figures and ``turns_n`` null
  (not counted, not zero), the wear, time per activity and walking bouts as usual;
- walking bouts (runs of ``walk`` windows of at least ``min_walk_bout_s``, 10 s, by the day of
  their start): ``walk_bouts_n``, ``walk_bout_h``, ``steps_n``, ``cadence_spm`` (60 / the
  median step time of the day's bouts), ``step_time_ms`` (median), ``step_time_cv_pct`` (the
  median over bouts of at least 10 steps of each bout's step-time SD / mean: variability within
  a bout, not between bouts' speeds). Steps are the peaks of the head's vertical (world z)
  gravity-free acceleration (:func:`headmon.classify.features.detect_events`, the thesis's
  events), the signal eargait and mobgap take from an ear- or lower-back-worn IMU
  (Seifer et al. 2023, "EarGait: estimation of temporal gait parameters from hearing aid
  integrated inertial sensors", Sensors 23:6565; Micó-Amigo et al. 2023, "Assessing real-world
  gait with digital technology? Validation, insights and recommendations from the Mobilise-D
  consortium", J NeuroEng Rehabil 20:78).
"""
from __future__ import annotations

import dataclasses
import datetime as dt
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from headmon.errors import ConfigError, HeadmonWarning, check_number

DAY_TOLERANCE_NS = 60_000_000_000   # a day covered to within a minute of both midnights is whole


@dataclass(frozen=True)
class DailyParams:
    """``valid_day_h``: hours of wear that make a day valid (GGIR's 16). ``tz``: IANA name
    (Europe/Zurich) or fixed offset (+01:00), None: the recording's, else UTC.
    ``walk_label``: the activity label of walking; ``min_walk_bout_s``: shortest walking bout."""

    valid_day_h: float = 16.0
    tz: str | None = None
    walk_label: str = "walk"
    min_walk_bout_s: float = 10.0

    def __post_init__(self):
        check_number("--valid-day-h", self.valid_day_h, at_least=0, at_most=25, unit="h")
        check_number("min_walk_bout_s", self.min_walk_bout_s, above=0, unit="s")


def parse_tz(name):
    """A tzinfo from an IANA name or a fixed offset ``+HH:MM`` / ``UTC``; ConfigError otherwise."""
    s = str(name).strip()
    if s.upper() in ("UTC", "Z", "GMT"):
        return dt.timezone.utc
    if s[:1] in "+-" and len(s) in (3, 5, 6):
        try:
            hh, mm = (s[1:3], s[-2:]) if len(s) > 3 else (s[1:3], "00")
            off = dt.timedelta(hours=int(hh), minutes=int(mm))
            return dt.timezone(off if s[0] == "+" else -off)
        except ValueError:
            pass
    try:
        from zoneinfo import ZoneInfo
        return ZoneInfo(s)
    except Exception as e:  # noqa: BLE001 - ZoneInfoNotFoundError, ValueError for a malformed key
        raise ConfigError(f"--tz {name!r}: not a time zone (an IANA name such as Europe/Zurich, or +HH:MM)") from e


def recorded_tz(meta: dict):
    """A ``timezone`` (or ``tz``) the recording's metadata records (device, recording, source,
    session), or None."""
    for rec in ("recording", "device", "source", "session"):
        d = meta.get(rec)
        if isinstance(d, dict):
            for k in ("timezone", "time_zone", "tz"):
                if isinstance(d.get(k), str) and d[k].strip():
                    return d[k].strip()
    return None


def resolve_tz(given, meta, where=""):
    """``(tzinfo, name, source)``: the given zone, the recorded one, or UTC with one warning."""
    if given:
        return parse_tz(given), str(given), "given (--tz)"
    rec = recorded_tz(meta)
    if rec:
        return parse_tz(rec), rec, "recorded"
    warnings.warn(f"{where}: no time zone given or recorded: days are UTC calendar days; pass --tz (e.g. "
                  "--tz Europe/Zurich) for the patient's days", HeadmonWarning, stacklevel=3)
    return dt.timezone.utc, "UTC", "default (none given or recorded)"


def _midnight_ns(date: dt.date, tz) -> int:
    return int(round(dt.datetime.combine(date, dt.time(0), tzinfo=tz).timestamp() * 1e9))


def local_date(t_ns: int, tz) -> dt.date:
    return dt.datetime.fromtimestamp(t_ns / 1e9, tz).date()


class DailyAccumulator:
    """Per calendar day: a :class:`headmon.stats.core.StatsAccumulator` over the worn samples and
    the counts of recorded and non-wear samples. ``update`` takes a batch as
    ``StatsAccumulator.update`` does, plus ``non_wear`` (n,) bool; batches are cut at midnight."""

    def __init__(self, rate_hz, labels, params, tz, absent=()):
        self.rate, self.labels, self.params, self.tz = float(rate_hz), list(labels), params, tz
        self.absent = tuple(absent)   # signals not measured (no gyroscope): NaN SDs, no turn count
        self.days = {}
        self._next = None    # (date, its end ns) of the last batch's day

    def _day(self, date):
        from headmon.stats.core import StatsAccumulator
        if date not in self.days:
            # the days before are over (the batches come in time order): each keeps its result, not its
            # accumulator (histograms and Welch blocks, tens of MB), so a week holds one day's accumulator
            for d in self.days.values():
                if "acc" in d:
                    d["res"] = d.pop("acc").result()[0]
            a, b = _midnight_ns(date, self.tz), _midnight_ns(date + dt.timedelta(days=1), self.tz)
            # the daily table takes SDs, counts and turns, not the spectral figures: no bootstrap per day
            day_params = dataclasses.replace(self.params, bootstrap=0)
            self.days[date] = {"acc": StatsAccumulator(self.rate, self.labels, day_params, absent=self.absent),
                               "start": a, "end": b,
                               "recorded": 0, "non_wear": 0, "first": None, "last": None}
        d = self.days[date]
        if "acc" not in d:
            raise ValueError(f"DailyAccumulator.update: samples of {date} after a later day's (batches must come "
                             "in time order)")
        return d

    def update(self, t_ns, x, scope=None, sample_index=None, valid=None, non_wear=None):
        t_ns = np.asarray(t_ns, np.int64)
        n = len(t_ns)
        i = 0
        while i < n:
            day = self._day(local_date(int(t_ns[i]), self.tz))
            k = int(np.searchsorted(t_ns, day["end"], side="left"))
            k = max(k, i + 1)
            sl = slice(i, k)
            day["acc"].update(t_ns[sl], x[sl], scope=None if scope is None else scope[sl],
                              sample_index=None if sample_index is None else sample_index[sl],
                              valid=None if valid is None else valid[sl])
            day["recorded"] += k - i
            day["non_wear"] += 0 if non_wear is None else int(np.count_nonzero(non_wear[sl]))
            day["first"] = int(t_ns[i]) if day["first"] is None else day["first"]
            day["last"] = int(t_ns[k - 1])
            i = k

    def result(self, dparams: DailyParams, tz_name: str, walk=None, where="") -> dict[str, list]:
        """Columns of the daily table (see the module docstring); ``walk``: the dict of
        :func:`walking_bouts` or None."""
        from headmon.stats.core import SIGNALS
        cols: dict[str, list] = {k: [] for k in ("date", "timezone", "day_start_ns", "recorded_h", "wear_h", "non_wear_h",
                                "partial_day", "valid_day")}
        extra: dict[str, list] = {}
        any_wear = False
        for date in sorted(self.days):
            d = self.days[date]
            res = d["res"] if "res" in d else d["acc"].result()[0]
            rec_h = d["recorded"] / self.rate / 3600
            nw_h = d["non_wear"] / self.rate / 3600
            wear_h = max(rec_h - nw_h, 0.0)
            any_wear |= wear_h * 3600 >= 60
            cols["date"].append(date.isoformat())
            cols["timezone"].append(tz_name)
            cols["day_start_ns"].append(d["start"])
            cols["recorded_h"].append(rec_h)
            cols["wear_h"].append(wear_h)
            cols["non_wear_h"].append(nw_h)
            cols["partial_day"].append(bool(d["first"] > d["start"] + DAY_TOLERANCE_NS
                                            or d["last"] < d["end"] - DAY_TOLERANCE_NS))
            cols["valid_day"].append(bool(wear_h >= dparams.valid_day_h))
            row = {(s, g): j for j, (s, g) in enumerate(zip(res["scope"], res["signal"]))}

            def get(scope, signal, key, row=row, res=res):
                j = row.get((scope, signal))
                v = None if j is None else res[key][j]
                return float("nan") if v is None else float(v)

            def sd3(scope, get=get):
                v = [get(scope, s, "sd") for s in SIGNALS[:3]]
                return math.sqrt(sum(x * x for x in v))

            vals = {"angvel_sd_dps": sd3("all")}
            for lab in self.labels:
                vals[f"time_h_{lab}"] = get(lab, "angvel_x", "n_samples") / self.rate / 3600
                vals[f"angvel_sd_dps_{lab}"] = sd3(lab)
            tn = get("all", "angvel_z", "turns_n")
            if "angvel_z" in self.absent:   # no gyroscope: turns not counted (None), not zero
                vals.update(turns_n=None, turns_per_worn_h=float("nan"))
            else:
                tn = 0.0 if not math.isfinite(tn) else tn
                vals.update(turns_n=int(tn), turns_per_worn_h=(tn / wear_h if wear_h > 0 else float("nan")))
            vals.update(
                        **{k: get("all", "angvel_z", k) for k in ("turn_peak_p50_dps", "turn_peak_p95_dps",
                                                                  "turn_amp_p50_deg", "turn_amp_p95_deg")})
            w = (walk or {}).get(date.isoformat(), {})
            vals.update(walk_bouts_n=int(w.get("bouts", 0)), walk_bout_h=float(w.get("seconds", 0.0)) / 3600,
                        steps_n=int(w.get("steps", 0)), cadence_spm=w.get("cadence_spm", float("nan")),
                        step_time_ms=w.get("step_time_ms", float("nan")),
                        step_time_cv_pct=w.get("step_time_cv_pct", float("nan")))
            for k, v in vals.items():
                extra.setdefault(k, []).append(v)
        if self.days and not any_wear:   # under a minute worn: the edges outside every window, not wear
            warnings.warn(f"{where}: no wear at all (every sample in a non-wear window): every day is invalid",
                          HeadmonWarning, stacklevel=3)
        cols.update(extra)
        return cols


def walking_bouts(f, act, dparams: DailyParams, tz, feature_params=None) -> dict:
    """Per local date (ISO text): walking bouts of the activities table ``act``
    (:func:`headmon.stats.files.read_activities`), their steps from ``/accel_world`` of the
    fused file ``f``: ``bouts``, ``seconds``, ``steps``, ``cadence_spm``, ``step_time_ms``,
    ``step_time_cv_pct``."""
    from headmon.classify.features import FeatureParams, detect_events

    fp = feature_params or FeatureParams()
    if act is None:
        return {}
    m = act["label"] == dparams.walk_label
    a, b = act["t_start_ns"][m], act["t_end_ns"][m]
    if len(a) == 0:
        return {}
    # runs of walking windows that touch (a window starts where the last one ended, or before)
    new = np.r_[True, a[1:] > b[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], len(a)]
    per_day: dict[str, dict[str, Any]] = {}
    for i, j in zip(starts, ends):
        t0, t1 = int(a[i]), int(b[j - 1])
        if (t1 - t0) / 1e9 < dparams.min_walk_bout_s:
            continue
        d = f.read("/accel_world", t0, t1)
        t = np.asarray(d["log_time"], np.int64)
        if t.size < 32:
            continue
        try:
            ev = detect_events(t, np.asarray(d["accel"], float), fp)
        except Exception:  # noqa: BLE001 - a bout too short or gappy for the detector adds nothing
            continue
        st = np.asarray(ev["period_ms"], float)
        st = st[np.isfinite(st)]
        day = per_day.setdefault(local_date(t0, tz).isoformat(), {"bouts": 0, "seconds": 0.0, "st": [], "cv": []})
        day["bouts"] += 1
        day["seconds"] += (t1 - t0) / 1e9
        day["st"].append(st)
        if st.size >= 10:
            day["cv"].append(100.0 * st.std(ddof=1) / st.mean())
    out = {}
    for date, day in per_day.items():
        st = np.concatenate(day["st"]) if day["st"] else np.zeros(0)
        med = float(np.median(st)) if st.size else float("nan")
        out[date] = {"bouts": day["bouts"], "seconds": day["seconds"], "steps": int(st.size),
                     "step_time_ms": med, "cadence_spm": 60000.0 / med if st.size else float("nan"),
                     "step_time_cv_pct": float(np.median(day["cv"])) if day["cv"] else float("nan")}
    return out


def daily_units(labels) -> dict:
    u = {"date": None, "timezone": None, "day_start_ns": "ns", "recorded_h": "h", "wear_h": "h", "non_wear_h": "h",
         "partial_day": "1", "valid_day": "1", "angvel_sd_dps": "deg/s", "turns_n": "1", "turns_per_worn_h": "1/h",
         "turn_peak_p50_dps": "deg/s", "turn_peak_p95_dps": "deg/s", "turn_amp_p50_deg": "deg",
         "turn_amp_p95_deg": "deg", "walk_bouts_n": "1", "walk_bout_h": "h", "steps_n": "1", "cadence_spm": "1/min",
         "step_time_ms": "ms", "step_time_cv_pct": "%"}
    for lab in labels:
        u[f"time_h_{lab}"] = "h"
        u[f"angvel_sd_dps_{lab}"] = "deg/s"
    return u
