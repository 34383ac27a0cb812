"""``headmon study report``: one HTML page over a study's dataset, the answer first.

Per subject, the first and the last *phase* are compared: the conditions when the subject's
recordings have at least two (``pre`` before ``post``; other names by their first date), else
the sessions in date order. The page opens with the cohort table — over subjects, the units of
analysis: n, first, last, the mean paired change with its t-based CI, Hedges' g_z, a BCa
bootstrap CI only from 10 subjects (:mod:`headmon.study.statistics` has the formulas and their
references) — for time per activity and head angular-rate and acceleration SD per activity,
lnVR of those SDs over subjects, paired figures (a line per subject, the group mean with its
CI), then the problems (failed recordings, every stage's warnings, large gaps). Per-subject
tables follow: time per activity; per-window head-motion measures with a moving-block
bootstrap CI of the change (windows of one recording are not independent, so none resamples
single windows); the stats stage's statistic; lnVR per subject; skaters' half-lap speeds.
A recording the sheet splits (``split_at``) is two units here, ``S/X (before)`` and
``S/X (after)``, each with its phase's condition: the same subject's pre and post, paired as two
recordings would be (the before phase first when the conditions' names do not say).
The same dataset and seed give the same file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from headmon.report.util import MISSING, num, signed
from headmon.study import statistics as S
from headmon.study.tables import LARGE_GAP_S

if TYPE_CHECKING:
    from headmon.report.document import Block, Document, Note, Section, Table

BOOTSTRAP = S.BOOTSTRAP
# per-window measures compared between phases: column, label, unit, scale to the shown unit
MEASURES = (("acc_rms_h", "horizontal head acceleration RMS", "m/s^2", 1.0),
            ("gyro_rms_h", "horizontal head angular rate RMS", "deg/s", float(np.degrees(1.0))),
            ("turn_rate_dps", "head-turn rate", "deg/s", 1.0),
            ("jerk_rms", "jerk RMS", "m/s^3", 1.0))
# the stats stage's signals of the cohort table and its figure: head angular rate and acceleration
KEY_SIGNALS = ("angvel_", "linacc_")
# lnVR's n per recording and scope: its 2 s windows (duration / WINDOW_S), taken as independent
WINDOW_S = 2.0
_ORDER = {"baseline": 0, "pre": 0, "before": 0, "post": 1, "after": 1, "followup": 2, "follow-up": 2}
USABLE = ("ok", "warning")   # statuses whose data the report compares (warned recordings are listed)
_PHASE_ORDER = {"before": 0, "after": 1}   # a split recording's phases (headmon.study.sheet.PHASES)


def unit_sql(columns) -> str:
    """The SQL of a row's unit of comparison: its recording, with the phase of a split recording
    (``P01/s1 (before)``); the recording alone in a dataset without a phase column."""
    if "phase" not in columns:
        return "recording"
    return "recording || CASE WHEN coalesce(phase, '') <> '' THEN ' (' || phase || ')' ELSE '' END"


def _percent(b, a):
    if not a or not np.isfinite(a) or not np.isfinite(b):
        return MISSING
    p = 100 * (b - a) / abs(a)
    return f"{p:+.0f} %" if abs(p) >= 10 else f"{p:+.1f} %"


def _interval(lo, hi):
    return MISSING if not (np.isfinite(lo) and np.isfinite(hi)) else f"{num(lo)} to {num(hi)}"


def cohens_d(a, b):
    """(mean(b) - mean(a)) / pooled standard deviation (Cohen 1988): descriptive only when
    the values are one recording's windows (not independent)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return np.nan
    pooled = np.sqrt(((len(a) - 1) * a.var(ddof=1) + (len(b) - 1) * b.var(ddof=1)) / (len(a) + len(b) - 2))
    return float((b.mean() - a.mean()) / pooled) if pooled > 0 else np.nan


def phases(recs: list[dict]) -> tuple[str, list[tuple[str, list[str]]]]:
    """A subject's phases in order, each with its recording ids: ("condition", ...) when the
    subject has two or more conditions, else ("session", one per session by date)."""
    conds = sorted({r["condition"] for r in recs if r["condition"]})
    if len(conds) >= 2:
        first = {c: min((r["date"] or "9999", r["session"], _PHASE_ORDER.get(r.get("phase") or "", 0))
                        for r in recs if r["condition"] == c) for c in conds}
        conds.sort(key=lambda c: (_ORDER.get(c.lower(), 1), first[c], c))
        return "condition", [(c, [r["recording"] for r in recs if r["condition"] == c]) for c in conds]
    ordered = sorted(recs, key=lambda r: (r["date"] or "9999", r["session"]))
    return "session", [(r["session"], [r["recording"]]) for r in ordered]


def _rows(con, sql, params=()):
    rel = con.execute(sql, list(params))
    cols = [d[0] for d in rel.description]
    return [dict(zip(cols, r)) for r in rel.fetchall()]


def _windows(con, columns, unit="recording") -> dict:
    """{(recording, label): the windows' ``columns`` as a float array (a row per window, in
    window order; NaN for no value)}: fetched as arrays, not as a Python row per window (a
    study of day-long recordings has millions of windows). ``unit``: the SQL of the recording key."""
    cols = ", ".join(f'CAST("{c}" AS DOUBLE) AS "{c}"' for c in columns)
    got = con.execute(f'SELECT recording, label, dense_rank() OVER (ORDER BY recording, label) AS "group", {cols} '
                      f'FROM (SELECT * EXCLUDE (recording), {unit} AS recording FROM activities) '
                      'ORDER BY recording, label, "window"').fetchnumpy()
    group = np.asarray(got["group"])
    if not len(group):
        return {}
    rec = np.asarray(got["recording"])
    labels: np.ma.MaskedArray = np.ma.asarray(got["label"], dtype=object)
    lab: np.ndarray = np.ma.getdata(labels).copy()
    lab[np.ma.getmaskarray(labels)] = None   # a NULL label is None, as a row's would be
    values: np.ndarray = np.column_stack([np.ma.asarray(got[c], dtype=float).filled(np.nan) for c in columns])
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    ends = np.r_[starts[1:], len(group)]
    return {(rec[a], lab[a]): values[a:b] for a, b in zip(starts, ends)}


def _count(con, sql) -> int:
    """The number a ``SELECT count(*)`` query gives."""
    row = con.execute(sql).fetchone()
    assert row is not None   # an aggregate without GROUP BY gives one row
    return int(row[0])


def gather(out, statistic="sd") -> dict:
    """Everything the report shows, as plain rows (so the HTML is a pure function of it)."""
    from headmon.errors import ConfigError
    from headmon.study.query import connect
    con = connect(out)
    def columns(view):
        return [d[0] for d in con.execute(f"SELECT * FROM {view} LIMIT 0").description]

    rec_cols = columns("recordings")
    split = "phase" in rec_cols and "phase_duration_s" in rec_cols
    recs = _rows(con, f"SELECT subject, session, coalesce(condition, '') AS condition, {unit_sql(rec_cols)} AS "
                      "recording, recording AS recording_id, "
                      + ("coalesce(phase, '') AS phase, coalesce(split_at, '') AS split_at, phase_duration_s, "
                         if split else "'' AS phase, '' AS split_at, NULL::DOUBLE AS phase_duration_s, ")
                      + "coalesce(date, '') AS date, coalesce(kind, '') AS kind, status, failed_step, error, "
                      "duration_s, gap_count, missing_s, device_id, "
                      + ("coalesce(warnings, 0) AS warnings, coalesce(warning_text, '') AS warning_text "
                         if "warnings" in rec_cols else "0 AS warnings, '' AS warning_text ")
                      + (", worn_h, non_wear_h " if "non_wear_h" in rec_cols else
                         ", NULL::DOUBLE AS worn_h, NULL::DOUBLE AS non_wear_h ")
                      + "FROM recordings ORDER BY subject, session"
                      + (", CASE coalesce(phase, '') WHEN 'after' THEN 1 ELSE 0 END" if split else ""))
    stat_cols = columns("stats")
    have_stats = "scope" in stat_cols and _count(con, "SELECT count(*) FROM stats") > 0
    if have_stats and statistic not in stat_cols:
        raise ConfigError(f"--statistic {statistic!r}: not a column of the stats table (it has "
                          f"{', '.join(c for c in stat_cols if c not in ('subject', 'session', 'condition', 'recording', 'scope', 'signal', 'unit'))})")
    act_cols = columns("activities")
    time = _rows(con, f"SELECT {unit_sql(act_cols)} AS recording, label, sum(duration_s) AS seconds FROM activities "
                      "GROUP BY ALL ORDER BY ALL") if "label" in act_cols else []
    measures = [m for m in MEASURES if m[0] in act_cols]
    windows = _windows(con, [m[0] for m in measures], unit_sql(act_cols)) if measures else {}
    sd = '"sd"' if "sd" in stat_cols else "NULL::DOUBLE"
    span = '"duration_s"' if "duration_s" in stat_cols else "NULL::DOUBLE"
    stats = _rows(con, f'SELECT {unit_sql(stat_cols)} AS recording, scope, signal, unit, "{statistic}" AS value, '
                       f"{sd} AS sd, {span} AS duration_s FROM stats ORDER BY ALL") if have_stats else []
    laps_cols = columns("laps")
    laps = _rows(con, f"SELECT {unit_sql(laps_cols)} AS recording, count(*) AS n, median(speed_mps) AS median, "
                      "max(speed_mps) AS best, min(speed_mps) AS slowest FROM laps WHERE speed_mps IS NOT NULL "
                      "GROUP BY ALL ORDER BY recording") if "speed_mps" in laps_cols else []
    from headmon.mcapio import file_sha256
    files = sorted(Path(out).glob("tables/*/subject=*/session=*/part-0.parquet"))
    inputs = [[f"{p.parent.parent.name[8:]}/{p.parent.name[8:]}", p.parts[-4], str(p.relative_to(out)),
               f"{p.stat().st_size:,}", file_sha256(p)[:16]] for p in files]
    return {"inputs": inputs, "recordings": recs, "time": time, "measures": measures, "windows": windows, "stats": stats,
            "laps": laps, "statistic": statistic}


def _paired_figure(fig_id, title, panels, ylabel_of, caption):
    """A paired figure: a panel per (row, column) key, a grey line per subject from its first to
    its last phase, the group mean of each phase with its t-based 95 % CI in black."""
    from headmon.report.document import Figure
    rows = sorted({r for r, _ in panels})
    cols = sorted({c for _, c in panels})

    def build(panels=panels, rows=rows, cols=cols):
        from headmon.report import render
        fig, axes = render.new_figure(min(2.2 * len(cols) + 1.0, 11.0), 2.1 * len(rows) + 0.4, len(rows), len(cols))
        for i, r in enumerate(rows):
            for j, c in enumerate(cols):
                ax = axes[i, j]
                pts = panels.get((r, c))
                if not pts:
                    ax.set_axis_off()
                    continue
                a = np.array([p[1] for p in pts])
                b = np.array([p[2] for p in pts])
                for x, y in zip(a, b):
                    ax.plot([0, 1], [x, y], color="0.65", lw=1, marker="o", ms=3)
                for k, v in enumerate((a, b)):
                    lo, hi = S.t_interval(v) if len(v) > 1 else (np.nan, np.nan)
                    m = v.mean()
                    err = [[m - lo], [hi - m]] if np.isfinite(lo) else None
                    ax.errorbar([k + (0.08 if k else -0.08)], [m], yerr=err, color="black", marker="s", ms=5,
                                capsize=4, lw=1.6)
                ax.set_xlim(-0.35, 1.35)
                ax.set_xticks([0, 1], ["first", "last"])
                ax.set_title(f"{c}" if len(rows) == 1 else f"{c}: {r}", fontsize=8)
                if j == 0:
                    ax.set_ylabel(ylabel_of(r), fontsize=8)
        return fig
    return Figure(fig_id, title, build, caption)


# (subject, "condition" or "session", (first phase, its recording ids), (last phase, its recording ids))
Pair = tuple[str, str, tuple[str, list[str]], tuple[str, list[str]]]
Points = list[tuple[str, float, float]]   # (subject, first, last) of one measure


@dataclass
class _Plan:
    """Who the report compares: the recordings (all, failed, warned), the subjects, each subject's
    first and last phase, and the split recordings."""

    recs: list[dict]
    failed: list[dict]
    warned: list[dict]
    subjects: list[str]
    pairs: list[Pair]
    split: list[str]


@dataclass
class _StatChanges:
    """The stats stage's statistic per subject and phase (rows; points per (scope, signal, unit)),
    and lnVR of its SD (rows; the subjects' lnVR per (scope, signal))."""

    rows: list[list[str]] = field(default_factory=list)
    pairs: dict[tuple[str, str, str], Points] = field(default_factory=dict)
    lnvr_rows: list[list[str]] = field(default_factory=list)
    lnvr_pairs: dict[tuple[str, str], list[float]] = field(default_factory=dict)


def _plan(recs: list[dict]) -> _Plan:
    """The comparison plan of the recordings (see :class:`_Plan`): usable recordings by subject,
    their phases (:func:`phases`), the subjects with a first and a last phase."""
    by_subject: dict[str, list[dict]] = {}
    for r in recs:
        if r["status"] in USABLE:
            by_subject.setdefault(r["subject"], []).append(r)
    plan = {s: phases(v) for s, v in sorted(by_subject.items())}
    return _Plan(recs=recs, failed=[r for r in recs if r["status"] not in USABLE],
                 warned=[r for r in recs if r["status"] == "warning"],
                 subjects=sorted({r["subject"] for r in recs}),
                 pairs=[(s, what, ph[0], ph[-1]) for s, (what, ph) in plan.items() if len(ph) >= 2],
                 split=sorted({r["recording_id"] for r in recs if r.get("phase")}))


def _intro(plan: _Plan) -> Note:
    """The summary's first paragraph: subjects, recordings and their status, the phases compared,
    the split recordings and the non-wear left out."""
    from headmon.report.document import Note
    recs, failed, warned, split, subjects = plan.recs, plan.failed, plan.warned, plan.split, plan.subjects
    n_ok = len(recs) - len(failed) - len(warned)
    n_rec = len({r["recording_id"] for r in recs})
    units = (f"{n_rec} recording{'s' if n_rec != 1 else ''} as {len(recs)} units (a split recording is two, its "
             "before and after phases)" if split else f"{len(recs)} recording{'s' if len(recs) != 1 else ''}")
    text = (f"{len(subjects)} subject{'s' if len(subjects) != 1 else ''}, {units}: {n_ok} ok, {len(warned)} with warnings (compared, and listed "
            f"under Problems), {len(failed)} failed (left out). {len(plan.pairs)} subject"
            f"{'s have' if len(plan.pairs) != 1 else ' has'} a first and a last phase: the conditions (pre before "
            "post) when a subject has two or more, else its sessions in date order.")
    if split:
        text += (f" {len(split)} recording{' is' if len(split) == 1 else 's are'} split at the "
                 "sheet's split_at into a before and an after phase (the day of surgery inside one recording), "
                 "each phase compared as a recording of its own condition: "
                 + ", ".join(f"{rid} at {next(r['split_at'] for r in recs if r['recording_id'] == rid)}"
                             for rid in split) + ".")
    nw = [r for r in recs if r.get("non_wear_h") is not None]
    if nw:
        off = [r for r in nw if r["non_wear_h"] > 0]
        total = sum(r["non_wear_h"] for r in nw)
        worn = sum(r["worn_h"] or 0.0 for r in nw)
        text += (f" Non-wear (the device off the head: the activities' non-wear windows) excluded "
                 f"from every statistic and daily summary: {num(total)} h of {num(total + worn)} h recorded, "
                 f"in {len(off)} of {len(nw)} recordings (per recording: the Recordings appendix).")
    return Note(text)


def _time_changes(data: dict, pairs: list[Pair]) -> tuple[list[list[str]], dict[str, Points]]:
    """Time per activity, minutes per subject and phase: (rows, points per activity)."""
    secs: dict = {}
    for t in data["time"]:
        key = (t["recording"], t["label"])
        secs[key] = secs.get(key, 0.0) + (t["seconds"] or 0.0)
    time_rows: list[list[str]] = []
    time_pairs: dict[str, Points] = {}
    for s, what, (a_name, a_ids), (b_name, b_ids) in pairs:
        labels = sorted({lab for (rid, lab) in secs if rid in a_ids + b_ids and lab is not None})
        for lab in labels:
            a = sum(secs.get((rid, lab), 0.0) for rid in a_ids) / 60
            b = sum(secs.get((rid, lab), 0.0) for rid in b_ids) / 60
            time_pairs.setdefault(lab, []).append((s, a, b))
            time_rows.append([s, lab, f"{what} {a_name}", num(a), f"{what} {b_name}", num(b), signed(b - a)])
    return time_rows, time_pairs


def _add_lnvr(out: _StatChanges, s: str, sc: str, sg: str, ra: list[dict], rb: list[dict]) -> None:
    """lnVR of a key signal's SD between the phases' rows ``ra``, ``rb`` (n: the scope's 2 s
    windows), added to ``out`` when both phases have an SD and the estimate is finite."""
    sa = [r["sd"] for r in ra if r["sd"] is not None]
    sb = [r["sd"] for r in rb if r["sd"] is not None]
    if not (sa and sb and sg.startswith(KEY_SIGNALS)):
        return
    na = sum(r["duration_s"] or 0.0 for r in ra) / WINDOW_S
    nb = sum(r["duration_s"] or 0.0 for r in rb) / WINDOW_S
    est, var = S.lnvr(float(np.mean(sa)), na, float(np.mean(sb)), nb)
    if np.isfinite(est):
        lo, hi = S.lnvr_interval(est, var)
        out.lnvr_pairs.setdefault((sc, sg), []).append(est)
        out.lnvr_rows.append([s, sc, sg, num(float(np.mean(sa))), num(float(np.mean(sb))),
                              f"{num(round(na))} / {num(round(nb))}", signed(est), _interval(lo, hi)])


def _stat_changes(data: dict, pairs: list[Pair]) -> _StatChanges:
    """The stats stage's statistic (and SD, for lnVR) per subject and phase."""
    value = {(r["recording"], r["scope"], r["signal"]): r for r in data["stats"]}
    out = _StatChanges()
    for s, _what, (_a, a_ids), (_b, b_ids) in pairs:
        keys = sorted({(sc, sg) for (rid, sc, sg) in value if rid in a_ids + b_ids})
        for sc, sg in keys:
            ra = [value[(rid, sc, sg)] for rid in a_ids if (rid, sc, sg) in value]
            rb = [value[(rid, sc, sg)] for rid in b_ids if (rid, sc, sg) in value]
            va = [r["value"] for r in ra if r["value"] is not None]
            vb = [r["value"] for r in rb if r["value"] is not None]
            if not va or not vb:
                continue
            unit = next((r["unit"] for r in ra + rb if r["unit"]), "") or ""
            a, b = float(np.mean(va)), float(np.mean(vb))
            out.pairs.setdefault((sc, sg, unit), []).append((s, a, b))
            out.rows.append([s, sc, f"{sg}, {unit}" if unit else sg, num(a), num(b), signed(b - a),
                             _percent(b, a)])
            _add_lnvr(out, s, sc, sg, ra, rb)
    return out


def _cohort_row(measure: str, activity: str, pts: Points, rng) -> list[str]:
    """A row of the cohort table: the paired comparison over subjects (:func:`headmon.study.statistics.paired`)."""
    c = S.paired([p[1] for p in pts], [p[2] for p in pts], rng)
    boot = _interval(c["bca_low"], c["bca_high"]) if c["n"] >= S.BOOTSTRAP_MIN_N else f"none (n < {S.BOOTSTRAP_MIN_N})"
    note = f"n < {S.CAUTION_N}: read with caution" if c["caution"] else ""
    return [measure, activity, str(c["n"]), num(c["first"]), num(c["last"]),
            signed(c["change"]), _interval(c["ci_low"], c["ci_high"]), num(c["g_z"], 2), boot, note]


COHORT_COLUMNS = ("measure", "activity", "n", "first", "last", "change", "95% CI of change (t)", "Hedges' g_z",
                  "95% CI (BCa bootstrap)", "note")   # a tuple: each Table gets a list of its own


def _cohort_table(cohort: list[list[str]], stat: str, seed) -> Table:
    """The answer: first vs last phase over subjects, with the formulas and their references."""
    from headmon.report.document import Table
    cohort_caption = (f"Subjects are the units: per subject the first and the last phase (a phase's recordings "
                      f"summed for time, averaged for {stat}); n subjects; first, last: their means; change: the mean "
                      "paired change with its t-based 95 % CI, mean ± t(0.975, n−1)·SD/√n. Effect size: Hedges' g_z = "
                      "J·d_z, d_z = mean change / SD of the changes (Lakens 2013), J = 1 − 3/(4(n−1) − 1) (Hedges & "
                      f"Olkin 1985). A bootstrap interval only with n ≥ {S.BOOTSTRAP_MIN_N} subjects, and then BCa "
                      f"(Efron 1987; {BOOTSTRAP} resamples, seed {seed}). With n < {S.CAUTION_N} every interval is wide "
                      "and the effect size unstable.")
    return Table("summary-cohort", "The answer: first vs last phase, over subjects", list(COHORT_COLUMNS), cohort,
                 caption=cohort_caption if cohort else "No subject has two phases to compare.", max_rows=100000)


def _lnvr_table(lnvr_pairs: dict[tuple[str, str], list[float]]) -> Table:
    """Variability over subjects: the mean of the subjects' lnVR with its t-based CI."""
    from headmon.report.document import Table
    rows = []
    for (sc, sg), pts in sorted(lnvr_pairs.items()):
        v = np.array(pts)
        lo, hi = S.t_interval(v) if len(v) > 1 else (np.nan, np.nan)
        rows.append([sc, sg, str(len(v)), signed(float(v.mean())), _interval(lo, hi),
                     num(float(np.exp(v.mean()))), f"n < {S.CAUTION_N}: read with caution"
                     if len(v) < S.CAUTION_N else ""])
    return Table("summary-lnvr", "Variability: lnVR of the head-motion SD, over subjects",
                 ["activity", "signal", "n", "mean lnVR", "95% CI (t)", "SD ratio last/first", "note"],
                 rows, max_rows=100000,
                 caption="lnVR = ln(SD_last / SD_first) + 1/(2(n_last − 1)) − 1/(2(n_first − 1)) per "
                         "subject (Nakagawa et al. 2015); here the mean over subjects with its t-based "
                         "95 % CI (subjects as the units); the ratio is exp(mean lnVR). 0: no change.")


def _paired_figures(time_pairs: dict[str, Points], stat_pairs: dict[tuple[str, str, str], Points],
                    stat: str) -> list[Block]:
    """The paired figures of time per activity and of the key signals' statistic."""
    blocks: list[Block] = []
    if time_pairs:
        panels = {("time", lab): pts for lab, pts in time_pairs.items()}
        blocks.append(_paired_figure("fig-study-time", "Time per activity, first vs last phase", panels,
                                     lambda r: "minutes", "A grey line per subject; black: the group mean with "
                                     "its t-based 95 % CI."))
    key = {(f"{sg}, {unit}" if unit else sg, sc): pts for (sc, sg, unit), pts in stat_pairs.items()
           if sg.startswith(KEY_SIGNALS)}
    if key:
        blocks.append(_paired_figure("fig-study-motion", f"Head angular rate and acceleration ({stat}) per activity",
                                     key, lambda r: f"{stat} {r}", "A grey line per subject; black: the group "
                                     "mean with its t-based 95 % CI."))
    return blocks


def _problems_table(plan: _Plan) -> Table:
    """Problems: failures, warnings, large gaps."""
    from headmon.report.document import Table
    rows = [[r["recording"], "failed", f"{r['failed_step']}: {r['error']}"] for r in plan.failed]
    rows += [[r["recording"], "warning", w] for r in plan.warned for w in (r["warning_text"] or "").splitlines()]
    rows += [[r["recording"], "gaps", f"{num(r['missing_s'])} s missing in {r['gap_count']} gaps"]
             for r in plan.recs if r["status"] in USABLE and (r["missing_s"] or 0) > LARGE_GAP_S]
    return Table("summary-problems", "Problems: failed recordings, warnings, large gaps",
                 ["recording", "problem", "detail"], rows, max_rows=100000,
                 caption="None." if not rows else
                 f"Failed recordings are left out; recordings with warnings are compared (query "
                 f"`status = 'ok'` to leave them out too). Large gaps: more than {LARGE_GAP_S:g} s of "
                 "samples missing. A failed recording's log is named in failures.csv.")


def _summary_section(data: dict, plan: _Plan, time_pairs: dict[str, Points], stats: _StatChanges, seed,
                     rng) -> Section:
    """The summary: the intro, the cohort table (over subjects), lnVR, the paired figures, the
    problems, then the other signals over subjects."""
    from headmon.report.document import Section, Table
    stat = data["statistic"]
    # the answer: over subjects (the bootstrap draws in this order: time, the key signals, the others)
    cohort = [_cohort_row("time in activity, min", lab, pts, rng) for lab, pts in sorted(time_pairs.items())]
    cohort += [_cohort_row(f"{sg} {stat}, {unit}" if unit else f"{sg} {stat}", sc, pts, rng)
               for (sc, sg, unit), pts in sorted(stats.pairs.items()) if sg.startswith(KEY_SIGNALS)]
    other = [_cohort_row(f"{sg} {stat}, {unit}" if unit else f"{sg} {stat}", sc, pts, rng)
             for (sc, sg, unit), pts in sorted(stats.pairs.items()) if not sg.startswith(KEY_SIGNALS)]
    blocks: list[Block] = [_intro(plan), _cohort_table(cohort, stat, seed)]
    if stats.lnvr_pairs:
        blocks.append(_lnvr_table(stats.lnvr_pairs))
    blocks += _paired_figures(time_pairs, stats.pairs, stat)
    blocks.append(_problems_table(plan))
    if other:
        blocks.append(Table("summary-cohort-other", f"Over subjects: the other signals' {stat}", list(COHORT_COLUMNS),
                            other, caption="As the first table.", max_rows=100000))
    return Section("summary", "Summary", blocks)


def _window_rows(data: dict, pairs: list[Pair], rng) -> list[list[str]]:
    """Per subject and activity, each per-window measure's first and last phase with the
    moving-block bootstrap CI of the change."""
    rows = []
    windows = data["windows"]
    for s, _what, (_a, a_ids), (_b, b_ids) in pairs:
        labels = sorted({lab for (rid, lab) in windows if rid in a_ids + b_ids and lab is not None})
        for lab in labels:
            wa = [windows[(rid, lab)] for rid in a_ids if (rid, lab) in windows]
            wb = [windows[(rid, lab)] for rid in b_ids if (rid, lab) in windows]
            if not wa or not wb:
                continue
            A, B = np.concatenate(wa), np.concatenate(wb)
            for j, (_col, name, unit, scale) in enumerate(data["measures"]):
                a, b = A[:, j] * scale, B[:, j] * scale
                a, b = a[np.isfinite(a)], b[np.isfinite(b)]
                if not len(a) or not len(b):
                    continue
                lo, hi, bl = S.block_bootstrap_diff(a, b, rng)
                rows.append([s, lab, f"{name}, {unit}", num(a.mean()), num(b.mean()), signed(b.mean() - a.mean()),
                             num(cohens_d(a, b), 2), _interval(lo, hi) if np.isfinite(lo) else "none (too few blocks)",
                             str(bl) if bl else "", f"{len(a):,} / {len(b):,}"])
    return rows


def _window_table(rows: list[list[str]], seed) -> Table:
    """Per subject: head motion per activity, first vs last phase (the windows' measures)."""
    from headmon.report.document import Table
    return Table("summary-stats", "Per subject: head motion per activity, first vs last phase",
                 ["subject", "activity", "measure", "first", "last", "change", "d (windows, descriptive)",
                  "95% CI of change (moving-block bootstrap)", "block, windows", "windows"], rows,
                 max_rows=100000,
                 caption="Means over the activity's 2 s windows. Neighbouring windows are not independent, so no "
                         "interval resamples single windows: the CI is a moving-block bootstrap (Künsch 1989) of "
                         "the windows in time order, blocks at least as long as the series' decorrelation (first "
                         "lag with autocorrelation below 1/e) and n^(1/3); none with fewer than "
                         f"{S.MIN_BLOCKS} blocks in a phase ({BOOTSTRAP} resamples, seed {seed}). d: the difference over the windows' pooled "
                         "SD, a description of this subject's windows, not a test.")


def _stat_blocks(data: dict, stats: _StatChanges) -> list[Block]:
    """Per subject: the stats stage's statistic and lnVR (or a note that the stats stage did not run)."""
    from headmon.report.document import Note, Table
    stat = data["statistic"]
    if not data["stats"]:
        return [Note("No head-motion statistics in the dataset (the stats stage did not run).")]
    blocks: list[Block] = [Table("summary-headstats",
                                 f"Per subject: head-motion statistics ({stat}) per activity and signal",
                                 ["subject", "activity", "signal", "first", "last", "change", "change, %"], stats.rows,
                                 max_rows=100000,
                                 caption=f"headmon stats' {stat} of each recording (mean over a phase's recordings).")]
    if stats.lnvr_rows:
        blocks.append(Table("summary-lnvr-subject", "Per subject: lnVR of the head-motion SD",
                            ["subject", "activity", "signal", "SD first", "SD last", "n first / last", "lnVR",
                             "95% CI"], stats.lnvr_rows, max_rows=100000,
                            caption=f"lnVR with Nakagawa et al. 2015's small-sample terms; n: the scope's "
                                    f"duration in {WINDOW_S:g} s windows, taken as independent (an approximation: "
                                    "the interval is narrower than one allowing for slower dependence; the "
                                    "over-subjects table is the inference)."))
    return blocks


def _skater_blocks(data: dict, recs: list[dict]) -> list[Block]:
    """Skaters: the half-lap speeds by session, as a table and a figure (none without laps)."""
    from headmon.report.document import Figure, Table
    laps = {r["recording"]: r for r in data["laps"]}
    rec_of = {r["recording"]: r for r in recs}
    rows = []
    series: dict[str, list[tuple]] = {}
    for rid in sorted(laps, key=lambda i: (rec_of[i]["subject"], rec_of[i]["date"] or "9999", rec_of[i]["session"])):
        L, r = laps[rid], rec_of[rid]
        rows.append([r["subject"], r["session"], r["date"], str(L["n"]), num(L["median"]), num(L["best"]),
                     num(L["slowest"])])
        series.setdefault(r["subject"], []).append((r["session"], L["median"], L["best"], L["slowest"]))
    if not rows:
        return []

    def build(series=series):
        from headmon.report import render
        fig, axes = render.new_figure(9.0, 3.2)
        ax = axes[0, 0]
        for k, (subject, pts) in enumerate(sorted(series.items())):
            x = np.arange(len(pts)) + 0.06 * k
            med = [p[1] for p in pts]
            ax.errorbar(x, med, yerr=[[m - p[3] for m, p in zip(med, pts)], [p[2] - m for m, p in zip(med, pts)]],
                        marker="o", capsize=3, label=subject)
        longest = max(series.values(), key=len)
        ax.set_xticks(range(len(longest)), [p[0] for p in longest])
        ax.set_xlabel("session (in date order)")
        ax.set_ylabel("half-lap speed, m/s")
        ax.legend(loc="best", fontsize=8)
        return fig
    return [Table("summary-halflaps", "Skaters: half-lap speeds by session",
                  ["subject", "session", "date", "half laps", "median, m/s", "best, m/s", "slowest, m/s"], rows),
            Figure("fig-study-halflap-speed", "Half-lap speed over sessions", build,
                   "Median per session; bars from the slowest to the fastest half lap.")]


def _subjects_section(data: dict, plan: _Plan, time_rows: list[list[str]], stats: _StatChanges, seed,
                      rng) -> Section:
    """Per subject: time per activity, the windows' head motion, the stats stage's statistic and
    lnVR, the skaters' half laps."""
    from headmon.report.document import Section, Table
    sub: list[Block] = [Table("summary-time", "Per subject: time per activity (minutes)",
                              ["subject", "activity", "first", "min", "last", "min", "change, min"], time_rows,
                              max_rows=100000,
                              caption="Minutes of windows classified as each activity, first and last phase."
                              if time_rows else "No subject has two phases with classified windows.")]
    sub.append(_window_table(_window_rows(data, plan.pairs, rng), seed))
    sub += _stat_blocks(data, stats)
    sub += _skater_blocks(data, plan.recs)
    return Section("subjects", "Per subject", sub)


def _recordings_appendix(recs: list[dict], split: list[str]) -> Section:
    """Appendix: a row per recording (per phase of a split one) with its status."""
    from headmon.report.document import Section, Table
    detail = Table("tab-recordings", "Recordings",
                   ["recording", "condition", "date", "kind", "device", "duration, s", "gaps", "missing, s", "worn, h",
                    "non-wear excluded, h", "warnings", "status"],
                   [[r["recording"], r["condition"], r["date"], r["kind"], r["device_id"] or "",
                     num(r["phase_duration_s"] if r.get("phase") else r["duration_s"]),
                     num(r["gap_count"]), num(r["missing_s"]), num(r.get("worn_h")), num(r.get("non_wear_h")),
                     num(r["warnings"]), r["status"]] for r in recs],
                   caption="worn / non-wear excluded: the hours on and off the head (headmon stats' worn_s and "
                           "non_wear_s; the activities' non-wear windows are left out of every statistic and daily "
                           "summary; without activities every sample counts as worn)."
                           + (" A split recording has a row per phase (before: up to split_at; after: from it): "
                              "duration and hours are the phase's, gaps and missing samples the whole recording's."
                              if split else ""),
                   max_rows=100000)
    return Section("recordings", "Appendix: recordings", [detail])


def build_document(data: dict, seed=0, title="headmon study report") -> Document:
    """The study report: the cohort table (over subjects) and its paired figures first, then
    the problems, then per subject, then the recordings."""
    from headmon import __version__
    from headmon.report.document import Document
    rng = np.random.default_rng(seed)   # one stream: the cohort's BCa draws, then the windows' blocks
    recs = data["recordings"]
    plan = _plan(recs)
    time_rows, time_pairs = _time_changes(data, plan.pairs)
    stats = _stat_changes(data, plan.pairs)
    summary = _summary_section(data, plan, time_pairs, stats, seed, rng)
    subjects_section = _subjects_section(data, plan, time_rows, stats, seed, rng)
    appendix = _recordings_appendix(recs, plan.split)
    return Document(title=title, subtitle=f"{len(plan.subjects)} subjects, {len(recs)} recordings",
                    sections=[summary, subjects_section, appendix], inputs=data["inputs"],
                    footer=f"headmon {__version__} study report. Reproducible: the same dataset and seed give the "
                           "same file.")


def write_report(out, output, seed=0, statistic="sd") -> dict:
    from headmon.mcapio import atomic_path
    from headmon.report.document import HtmlRenderer
    with atomic_path(output, ".html") as tmp:
        data = gather(out, statistic)
        doc = build_document(data, seed=seed)
        text = HtmlRenderer().document(doc)
        Path(tmp).write_text(text, encoding="utf-8")
    recs = data["recordings"]
    return {"output": str(output), "bytes": len(text.encode("utf-8")), "recordings": len({r["recording_id"] for r in recs}),
            "subjects": len({r["subject"] for r in recs}),
            "status": {k: sum(st == k for st in _statuses(recs).values()) for k in ("ok", "warning", "failed")}}


def _statuses(recs) -> dict:
    """recording id -> its status (a split recording's: the worse of its phases')."""
    rank = {"ok": 0, "warning": 1, "failed": 2}
    got: dict[str, str] = {}
    for r in recs:
        prev = got.get(r["recording_id"])
        if prev is None or rank.get(r["status"], 2) > rank.get(prev, 2):
            got[r["recording_id"]] = r["status"]
    return got
