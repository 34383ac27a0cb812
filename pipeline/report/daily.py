"""All-day recordings in the report (issue 29): the actogram, the daily table and how much of the
recording was off the head.

- :func:`actogram_figure`: one row per calendar day (in the daily table's time zone, else UTC),
  hours 0-24 across, each window's activity coloured and ``non-wear`` dark grey: when the device
  was worn and what the patient did, over the days;
- :func:`daily_table`: the daily table's rows (``headmon stats --daily``): date, recorded, worn,
  non-wear, partial and valid day, walking bouts, cadence, turns per worn hour;
- :func:`non_wear_note`: the time off the head and that the statistics leave it out.
"""
from __future__ import annotations

import datetime as dt
import json

import numpy as np

from headmon.report import render, util
from headmon.report.document import Figure, Note, Table

NON_WEAR = "non-wear"
NON_WEAR_COLOUR = "#444444"


def _meta(session, kind):
    tb = session.table(kind)
    if tb is None:
        return {}
    raw = (tb.schema.metadata or {}).get(b"headmon")
    try:
        v = json.loads(raw) if raw else {}
    except ValueError:
        return {}
    return v if isinstance(v, dict) else {}


def timezone_of(session):
    """``(tzinfo, name)`` of the session's days: the daily (or stats) table's, else UTC."""
    from headmon.stats.daily import parse_tz

    for kind in ("daily", "stats"):
        d = _meta(session, kind).get("daily")
        if isinstance(d, dict) and d.get("timezone"):
            try:
                return parse_tz(d["timezone"]), str(d["timezone"])
            except Exception:  # noqa: BLE001 - a zone this machine does not know: UTC, said so
                pass
    return dt.timezone.utc, "UTC"


def _runs(ts, te, labels):
    """(start ns, end ns, label) of consecutive windows of one label that touch."""
    out: list[list] = []   # [start ns, end ns, label], the end extended in place
    for a, b, lab in zip(ts, te, labels):
        if out and out[-1][2] == lab and a <= out[-1][1]:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([int(a), int(b), lab])
    return out


#: an actogram is drawn for recordings at least this long (s), or when a daily table is an input:
#: a day's 24 h axis says nothing of a few minutes
ACTOGRAM_MIN_S = 1800.0


def actogram_figure(session, cols, colours):
    """The actogram as a Figure, or None without windows or for a recording shorter than
    ``ACTOGRAM_MIN_S`` given without a daily table."""
    tz, tz_name = timezone_of(session)
    ts = np.asarray(cols["t_start_ns"], np.int64)
    te = np.asarray(cols["t_end_ns"], np.int64)
    labels = np.asarray(cols["label"]).astype(str)
    if ts.size == 0:
        return None
    if (te.max() - ts.min()) / 1e9 < ACTOGRAM_MIN_S and not session.has("daily"):
        return None
    o = np.argsort(ts, kind="stable")
    runs = _runs(ts[o], te[o], labels[o])
    d0 = dt.datetime.fromtimestamp(ts.min() / 1e9, tz).date()
    d1 = dt.datetime.fromtimestamp((te.max() - 1) / 1e9, tz).date()
    days = [d0 + dt.timedelta(days=k) for k in range((d1 - d0).days + 1)]
    mid = {d: dt.datetime.combine(d, dt.time(0), tzinfo=tz).timestamp() for d in days + [d1 + dt.timedelta(days=1)]}
    bars: dict[str, list[tuple[int, float, float]]] = {}   # label -> [(row, x0 h, width h)]
    for a, b, lab in runs:
        a_s, b_s = a / 1e9, b / 1e9
        for r, d in enumerate(days):
            lo, hi = mid[d], mid[d + dt.timedelta(days=1)]
            x0, x1 = max(a_s, lo), min(b_s, hi)
            if x1 > x0:
                bars.setdefault(lab, []).append((r, (x0 - lo) / 3600, (x1 - x0) / 3600))
    names = [n for n in colours if n in bars] + [n for n in bars if n not in colours]
    col = {**colours, NON_WEAR: NON_WEAR_COLOUR}

    def build():
        fig, ax = render.new_figure(9.0, 0.42 * len(days) + 1.6)
        ax = ax[0, 0]
        for name in names:
            for r, x0, w in bars[name]:
                ax.broken_barh([(x0, w)], (r - 0.4, 0.8), facecolors=col.get(name, "#bbbbbb"), linewidth=0)
        for name in names:
            ax.plot([], [], linewidth=6, color=col.get(name, "#bbbbbb"), label=name)
        ax.set_yticks(range(len(days)), [d.isoformat() for d in days])
        ax.set_ylim(len(days) - 0.4, -0.6)
        ax.set_xlim(0, 24)
        ax.set_xticks(range(0, 25, 3))
        ax.set_xlabel(f"hour of the day ({tz_name})")
        ax.grid(axis="y", visible=False)
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.35 if len(days) < 3 else -0.12), ncol=min(len(names), 6),
                  fontsize=8, frameon=False)
        return fig
    nw = sum(w for r, x0, w in bars.get(NON_WEAR, []))
    cap = (f"Actogram: the activity of every window by hour of the day, one row per calendar day ({tz_name}); "
           f"non-wear (the device off the head) dark grey: {nw:.2f} h.")
    return Figure("fig-actogram", "Actogram: activity and non-wear by hour over the days", build, cap)


def daily_table(session, tid="tab-daily"):
    tb = session.table("daily")
    if tb is None or tb.num_rows == 0:
        return None
    c = tb.to_pydict()
    meta = _meta(session, "daily").get("daily") or {}

    def g(k, i, decimals=1):
        v = c.get(k, [None] * tb.num_rows)[i]
        return util.num(v) if isinstance(v, int) else util.fixed(v, decimals)

    rows = [[c["date"][i], g("recorded_h", i, 2), g("wear_h", i, 2), g("non_wear_h", i, 2),
             util.num(c["partial_day"][i]), util.num(c["valid_day"][i]), g("walk_bouts_n", i),
             g("cadence_spm", i), g("step_time_cv_pct", i), g("turns_per_worn_h", i), g("angvel_sd_dps", i, 2)]
            for i in range(tb.num_rows)]
    cap = (f"Per calendar day ({meta.get('timezone', 'UTC')}, {meta.get('timezone_source', '')}): "
           f"{meta.get('rule', 'valid_day: wear_h >= 16')}; a day not recorded from midnight to midnight is partial. "
           "Activity time, head motion and turns over worn time only.")
    return Table(tid, "Days: wear time and valid days",
                 ["date", "recorded (h)", "worn (h)", "non-wear (h)", "partial day", "valid day", "walking bouts",
                  "cadence (steps/min)", "step-time CV (%)", "turns per worn h", "angular-rate SD (deg/s)"],
                 rows, caption=cap)


def non_wear_note(session):
    """One line on the time off the head, from the stats table's summary (or the activities)."""
    st = _meta(session, "stats")
    if st.get("non_wear_s"):
        nw, worn = float(st["non_wear_s"]), float(st.get("worn_s") or 0.0)
        return Note(f"Off the head (non-wear): {util.duration(nw)} of {util.duration(nw + worn)} recorded "
                    f"({100 * nw / (nw + worn):.1f} %), left out of the head-motion statistics and the turns per "
                    f"hour (and of each day's activity time), which describe the {util.duration(worn)} worn.")
    tb = session.table("activities")
    if tb is not None and tb.num_rows and "label" in tb.column_names:
        lab = np.asarray(tb.column("label").to_pylist()).astype(str)
        if (lab == NON_WEAR).any():
            d = (np.asarray(tb.column("t_end_ns").to_numpy(), np.int64)
                 - np.asarray(tb.column("t_start_ns").to_numpy(), np.int64)) / 1e9
            return Note(f"Off the head (non-wear): {util.duration(float(d[lab == NON_WEAR].sum()))} of the windows.")
    return None
