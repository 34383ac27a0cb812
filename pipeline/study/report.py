"""``headmon study report``: one HTML page over a study's dataset, its summary first.

Per subject, the first and the last *phase* are compared: the conditions when the subject's
recordings have at least two (``pre`` before ``post``; other names by their first date), else
the sessions in date order. Shown: time per activity; per-window head-motion measures per
activity (the classify stage's window features) with the change, Cohen's d and a bootstrap
95 % confidence interval of the change; the stats stage's statistic per activity and signal
with its change (and, over subjects, the mean paired change with d_z and a bootstrap CI);
skaters' half-lap speeds session by session; recordings that failed or have large gaps.

Windows of one recording are not independent (neighbouring windows share the person's
state), so the per-subject intervals are narrower than a model of that dependence would give;
the cohort interval resamples subjects, the independent units. The same dataset and seed
give the same file.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from headmon.study.tables import LARGE_GAP_S

BOOTSTRAP = 2000
# per-window measures compared between phases: column, label, unit, scale to the shown unit
MEASURES = (("acc_rms_h", "horizontal head acceleration RMS", "m/s^2", 1.0),
            ("gyro_rms_h", "horizontal head angular rate RMS", "deg/s", float(np.degrees(1.0))),
            ("turn_rate_dps", "head-turn rate", "deg/s", 1.0),
            ("jerk_rms", "jerk RMS", "m/s^3", 1.0))
_ORDER = {"baseline": 0, "pre": 0, "before": 0, "post": 1, "after": 1, "followup": 2, "follow-up": 2}


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    if isinstance(v, (int, np.integer)):
        return f"{int(v):,}"
    return f"{v:.{digits}g}" if abs(v) < 1e5 else f"{v:,.0f}"


def _signed(v, digits=3):
    s = _fmt(v, digits)
    return s if s == "n/a" or s.startswith("-") or float(v) == 0 else "+" + s


def _percent(b, a):
    if not a or not np.isfinite(a) or not np.isfinite(b):
        return "n/a"
    p = 100 * (b - a) / abs(a)
    return f"{p:+.0f} %" if abs(p) >= 10 else f"{p:+.1f} %"


def _interval(lo, hi):
    return "n/a" if not (np.isfinite(lo) and np.isfinite(hi)) else f"{_fmt(lo)} to {_fmt(hi)}"


def bootstrap_diff(a, b, rng, n=BOOTSTRAP, level=0.95):
    """Percentile bootstrap CI of mean(b) - mean(a), resampling each group with replacement
    (in blocks of resamples, so memory stays flat in the number of windows)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if len(a) < 2 or len(b) < 2:
        return (np.nan, np.nan)
    diffs = np.empty(n)
    step = max(1, int(2_000_000 // max(len(a), len(b))))
    for i in range(0, n, step):
        k = min(step, n - i)
        ma = a[rng.integers(0, len(a), (k, len(a)))].mean(axis=1)
        mb = b[rng.integers(0, len(b), (k, len(b)))].mean(axis=1)
        diffs[i:i + k] = mb - ma
    lo, hi = np.quantile(diffs, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def bootstrap_mean(d, rng, n=BOOTSTRAP, level=0.95):
    """Percentile bootstrap CI of mean(d) (paired changes over subjects)."""
    d = np.asarray(d, float)
    if len(d) < 2:
        return (np.nan, np.nan)
    m = d[rng.integers(0, len(d), (n, len(d)))].mean(axis=1)
    lo, hi = np.quantile(m, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def cohens_d(a, b):
    """(mean(b) - mean(a)) / pooled standard deviation (Cohen 1988)."""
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
        first = {c: min((r["date"] or "9999", r["session"]) for r in recs if r["condition"] == c) for c in conds}
        conds.sort(key=lambda c: (_ORDER.get(c.lower(), 1), first[c], c))
        return "condition", [(c, [r["recording"] for r in recs if r["condition"] == c]) for c in conds]
    ordered = sorted(recs, key=lambda r: (r["date"] or "9999", r["session"]))
    return "session", [(r["session"], [r["recording"]]) for r in ordered]


def _rows(con, sql, params=()):
    rel = con.execute(sql, list(params))
    cols = [d[0] for d in rel.description]
    return [dict(zip(cols, r)) for r in rel.fetchall()]


def _windows(con, columns) -> dict:
    """{(recording, label): the windows' ``columns`` as a float array (a row per window, in
    window order; NaN for no value)}: fetched as arrays, not as a Python row per window (a
    study of day-long recordings has millions of windows)."""
    cols = ", ".join(f'CAST("{c}" AS DOUBLE) AS "{c}"' for c in columns)
    got = con.execute(f'SELECT recording, label, dense_rank() OVER (ORDER BY recording, label) AS "group", {cols} '
                      'FROM activities ORDER BY recording, label, "window"').fetchnumpy()
    group = np.asarray(got["group"])
    if not len(group):
        return {}
    rec, lab = np.asarray(got["recording"]), np.ma.asarray(got["label"], dtype=object)
    lab = np.where(np.ma.getmaskarray(lab), None, np.ma.getdata(lab))   # a NULL label is None, as a row's would be
    values = np.column_stack([np.ma.asarray(got[c], dtype=float).filled(np.nan) for c in columns])
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    ends = np.r_[starts[1:], len(group)]
    return {(rec[a], lab[a]): values[a:b] for a, b in zip(starts, ends)}


def gather(out, statistic="sd") -> dict:
    """Everything the report shows, as plain rows (so the HTML is a pure function of it)."""
    from headmon.errors import ConfigError
    from headmon.study.query import connect
    con = connect(out)
    recs = _rows(con, "SELECT subject, session, coalesce(condition, '') AS condition, recording, "
                      "coalesce(date, '') AS date, coalesce(kind, '') AS kind, status, failed_step, error, "
                      "duration_s, gap_count, missing_s, device_id FROM recordings ORDER BY subject, session")
    stat_cols = [d[0] for d in con.execute("SELECT * FROM stats LIMIT 0").description]
    have_stats = "scope" in stat_cols and con.execute("SELECT count(*) FROM stats").fetchone()[0] > 0
    if have_stats and statistic not in stat_cols:
        raise ConfigError(f"--statistic {statistic!r}: not a column of the stats table (it has "
                          f"{', '.join(c for c in stat_cols if c not in ('subject', 'session', 'condition', 'recording', 'scope', 'signal', 'unit'))})")
    act_cols = [d[0] for d in con.execute("SELECT * FROM activities LIMIT 0").description]
    time = _rows(con, "SELECT recording, label, sum(duration_s) AS seconds FROM activities "
                      "GROUP BY ALL ORDER BY ALL") if "label" in act_cols else []
    measures = [m for m in MEASURES if m[0] in act_cols]
    windows = _windows(con, [m[0] for m in measures]) if measures else {}
    stats = _rows(con, f'SELECT recording, scope, signal, unit, "{statistic}" AS value FROM stats '
                       "ORDER BY ALL") if have_stats else []
    laps_cols = [d[0] for d in con.execute("SELECT * FROM laps LIMIT 0").description]
    laps = _rows(con, "SELECT recording, count(*) AS n, median(speed_mps) AS median, max(speed_mps) AS best, "
                      "min(speed_mps) AS slowest FROM laps WHERE speed_mps IS NOT NULL GROUP BY recording "
                      "ORDER BY recording") if "speed_mps" in laps_cols else []
    from headmon.mcapio import file_sha256
    files = sorted(Path(out).glob("tables/*/subject=*/session=*/part-0.parquet"))
    inputs = [[f"{p.parent.parent.name[8:]}/{p.parent.name[8:]}", p.parts[-4], str(p.relative_to(out)),
               f"{p.stat().st_size:,}", file_sha256(p)[:16]] for p in files]
    return {"inputs": inputs, "recordings": recs, "time": time, "measures": measures, "windows": windows, "stats": stats,
            "laps": laps, "statistic": statistic}


def build_document(data: dict, seed=0, title="headmon study report"):
    from headmon import __version__
    from headmon.report.document import Document, Figure, Note, Section, Table
    rng = np.random.default_rng(seed)
    recs = data["recordings"]
    by_subject: dict[str, list[dict]] = {}
    for r in recs:
        if r["status"] == "ok":
            by_subject.setdefault(r["subject"], []).append(r)
    failed = [r for r in recs if r["status"] != "ok"]
    subjects = sorted({r["subject"] for r in recs})
    blocks = [Note(f"{len(subjects)} subject{'s' if len(subjects) != 1 else ''}, {len(recs)} recording"
                   f"{'s' if len(recs) != 1 else ''} ({len(failed)} failed). Per subject the first and the last "
                   "phase are compared: its conditions (pre before post) when it has two or more, else its "
                   "sessions in date order.")]
    plan = {s: phases(v) for s, v in sorted(by_subject.items())}

    # time per activity
    secs = {}
    for t in data["time"]:
        secs[(t["recording"], t["label"])] = secs.get((t["recording"], t["label"]), 0.0) + (t["seconds"] or 0.0)
    rows = []
    for s, (what, ph) in plan.items():
        if len(ph) < 2:
            continue
        (a_name, a_ids), (b_name, b_ids) = ph[0], ph[-1]
        labels = sorted({lab for (rid, lab) in secs if rid in a_ids + b_ids and lab is not None})
        for lab in labels:
            a = sum(secs.get((rid, lab), 0.0) for rid in a_ids) / 60
            b = sum(secs.get((rid, lab), 0.0) for rid in b_ids) / 60
            rows.append([s, lab, f"{what} {a_name}", _fmt(a), f"{what} {b_name}", _fmt(b), _signed(b - a)])
    blocks.append(Table("summary-time", "Time per activity (minutes)",
                        ["subject", "activity", "first", "min", "last", "min", "change, min"], rows,
                        caption="Minutes of windows classified as each activity, first and last phase."
                        if rows else "No subject has two phases with classified windows."))

    # per-window head-motion measures
    rows = []
    for s, (_what, ph) in plan.items():
        if len(ph) < 2:
            continue
        (a_name, a_ids), (b_name, b_ids) = ph[0], ph[-1]
        labels = sorted({lab for (rid, lab) in data["windows"] if rid in a_ids + b_ids and lab is not None})
        for lab in labels:
            wa = [data["windows"][(rid, lab)] for rid in a_ids if (rid, lab) in data["windows"]]
            wb = [data["windows"][(rid, lab)] for rid in b_ids if (rid, lab) in data["windows"]]
            if not wa or not wb:
                continue
            A, B = np.concatenate(wa), np.concatenate(wb)
            for j, (_col, name, unit, scale) in enumerate(data["measures"]):
                a, b = A[:, j] * scale, B[:, j] * scale
                a, b = a[np.isfinite(a)], b[np.isfinite(b)]
                if not len(a) or not len(b):
                    continue
                lo, hi = bootstrap_diff(a, b, rng)
                rows.append([s, lab, f"{name}, {unit}", _fmt(a.mean()), _fmt(b.mean()), _signed(b.mean() - a.mean()),
                             _fmt(cohens_d(a, b), 2), _interval(lo, hi), f"{len(a)} / {len(b)}"])
    blocks.append(Table("summary-stats", "Head motion per activity: first vs last phase",
                        ["subject", "activity", "measure", "first", "last", "change", "Cohen's d", "95% CI of change",
                         "windows"], rows,
                        caption=f"Means over the activity's windows; the interval is a percentile bootstrap "
                                f"({BOOTSTRAP} resamples of the windows, seed {seed})."))

    # the stats stage's statistic, per subject and over subjects
    stat = data["statistic"]
    value = {(r["recording"], r["scope"], r["signal"]): (r["value"], r["unit"]) for r in data["stats"]}
    rows, paired = [], {}
    for s, (_what, ph) in plan.items():
        if len(ph) < 2:
            continue
        (a_name, a_ids), (b_name, b_ids) = ph[0], ph[-1]
        keys = sorted({(sc, sg) for (rid, sc, sg) in value if rid in a_ids + b_ids})
        for sc, sg in keys:
            va = [value[(rid, sc, sg)][0] for rid in a_ids if (rid, sc, sg) in value and value[(rid, sc, sg)][0] is not None]
            vb = [value[(rid, sc, sg)][0] for rid in b_ids if (rid, sc, sg) in value and value[(rid, sc, sg)][0] is not None]
            if not va or not vb:
                continue
            unit = next(value[(rid, sc, sg)][1] for rid in a_ids + b_ids if (rid, sc, sg) in value) or ""
            a, b = float(np.mean(va)), float(np.mean(vb))
            paired.setdefault((sc, sg, unit), []).append(b - a)
            rows.append([s, sc, f"{sg}, {unit}" if unit else sg, _fmt(a), _fmt(b), _signed(b - a),
                         _percent(b, a)])
    if data["stats"]:
        blocks.append(Table("summary-headstats", f"Head-motion statistics ({stat}) per activity and signal",
                            ["subject", "activity", "signal", "first", "last", "change", "change, %"], rows,
                            caption=f"headmon stats' {stat} of each recording (mean over a phase's recordings)."))
        crow = []
        for (sc, sg, unit), d in sorted(paired.items()):
            d = np.array(d)
            dz = float(d.mean() / d.std(ddof=1)) if len(d) > 1 and d.std(ddof=1) > 0 else np.nan
            lo, hi = bootstrap_mean(d, rng)
            crow.append([sc, f"{sg}, {unit}" if unit else sg, str(len(d)), _signed(d.mean()), _fmt(dz, 2),
                         _interval(lo, hi)])
        blocks.append(Table("summary-cohort", f"Over subjects: paired change of {stat}",
                            ["activity", "signal", "subjects", "mean change", "d_z", "95% CI of mean change"], crow,
                            caption=f"d_z: mean / SD of the subjects' changes; percentile bootstrap over subjects "
                                    f"({BOOTSTRAP} resamples, seed {seed}); n/a with fewer than two subjects."))
    else:
        blocks.append(Note("No head-motion statistics in the dataset (the stats stage did not run)."))

    # skaters
    laps = {r["recording"]: r for r in data["laps"]}
    rec_of = {r["recording"]: r for r in recs}
    rows = []
    series = {}
    for rid in sorted(laps, key=lambda i: (rec_of[i]["subject"], rec_of[i]["date"] or "9999", rec_of[i]["session"])):
        L, r = laps[rid], rec_of[rid]
        rows.append([r["subject"], r["session"], r["date"], str(L["n"]), _fmt(L["median"]), _fmt(L["best"]),
                     _fmt(L["slowest"])])
        series.setdefault(r["subject"], []).append((r["session"], L["median"], L["best"], L["slowest"]))
    if rows:
        blocks.append(Table("summary-halflaps", "Skaters: half-lap speeds by session",
                            ["subject", "session", "date", "half laps", "median, m/s", "best, m/s", "slowest, m/s"],
                            rows))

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
        blocks.append(Figure("fig-study-halflap-speed", "Half-lap speed over sessions", build,
                             "Median per session; bars from the slowest to the fastest half lap."))

    # problems
    rows = [[r["recording"], "failed", f"{r['failed_step']}: {r['error']}"] for r in failed]
    rows += [[r["recording"], "gaps", f"{_fmt(r['missing_s'])} s missing in {r['gap_count']} gaps"]
             for r in recs if r["status"] == "ok" and (r["missing_s"] or 0) > LARGE_GAP_S]
    blocks.append(Table("summary-problems", "Recordings that failed or have large gaps", ["recording", "problem", "detail"],
                        rows, caption="None." if not rows else
                        f"Large: more than {LARGE_GAP_S:g} s of samples missing. A failed recording's log is "
                        "named in failures.csv."))
    summary = Section("summary", "Summary", blocks)

    detail = Table("tab-recordings", "Recordings",
                   ["recording", "condition", "date", "kind", "device", "duration, s", "gaps", "missing, s", "status"],
                   [[r["recording"], r["condition"], r["date"], r["kind"], r["device_id"] or "", _fmt(r["duration_s"]),
                     _fmt(r["gap_count"]), _fmt(r["missing_s"]), r["status"]] for r in recs], max_rows=100000)
    appendix = Section("recordings", "Appendix: recordings", [detail])
    return Document(title=title, subtitle=f"{len(subjects)} subjects, {len(recs)} recordings",
                    sections=[summary, appendix], inputs=data["inputs"],
                    footer=f"headmon {__version__} study report. Reproducible: the same dataset and seed give the "
                           "same file.")


def write_report(out, output, seed=0, statistic="sd") -> dict:
    from headmon.mcapio import atomic_path
    from headmon.report.document import HtmlRenderer
    with atomic_path(output, ".html") as tmp:
        doc = build_document(gather(out, statistic), seed=seed)
        text = HtmlRenderer().document(doc)
        Path(tmp).write_text(text, encoding="utf-8")
    return {"output": str(output), "bytes": len(text.encode("utf-8"))}
