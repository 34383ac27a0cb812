"""Report section "skating": half-lap speeds, Kalman speed, fast vs slow, track map (§5.3.3-5.3.5).

Inputs: ``laps.parquet`` (one row per half lap), the ``/speed`` topic of the laps stage's
MCAP (continuous Kalman speed with its variance and the track position), and a fused (or
calibrated) MCAP for the head's lateral acceleration.

- Figure 5.10: average speed of every half lap (``speed_mps``), fastest and slowest marked.
- Figure 5.12: the continuous Kalman speed with its 95 % band (``speed +- 1.96 sqrt(var)``)
  over the half-lap averages.
- Figure 5.13: lateral head acceleration (and Kalman speed) of the fastest and the slowest
  half lap against the time since the half lap began.
- Figure 5.14: the track, coloured by the lateral head acceleration averaged over all laps
  at each position (0.5 m bins of the track position of ``/speed``; without ``/speed`` the
  position is interpolated in time within each half lap).

"Lateral" is the head's y axis (left, FLU). With the laps stage's MCAP (which carries its
skating-aware ``/orientation`` and ``/accel_world``) or a fused input the acceleration is the
gravity-free head-frame one (``rotate_inverse(q, a_world)``); otherwise the specific force
of ``/imu``, whose y component also holds the gravity of a rolled head, as the caption says.

(The thesis numbers these figures 5.10, 5.12, 5.13 and 5.14 in its text; its list of
figures is off by one after 5.10.)
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from headmon import quat
from headmon.report import render, util
from headmon.report.document import Block, Figure, Note, Section, Table

if TYPE_CHECKING:
    from headmon.laps.track import Track

G_MG = 1000.0 / quat.GRAVITY
POS_BIN_M = 0.5


class _Oval:
    """The ISU short-track oval (111.12 m, r = 8.5 m), used only when ``headmon.laps.track``
    is unavailable; same conventions: ``s`` from the curve-2 exit, counter-clockwise."""

    def __init__(self, length_m=111.12, radius_m=8.5, start_offset_m=0.0, direction=1, name="short"):
        self.length_m, self.radius_m, self.start_offset_m = float(length_m), float(radius_m), float(start_offset_m)
        self.direction, self.name = int(direction), name
        self.straight_m = (self.length_m - 2 * np.pi * self.radius_m) / 2
        self.half_lap_m = self.length_m / 2

    @property
    def curve_exits_m(self):
        return np.mod(np.array([0.0, self.half_lap_m]) - self.start_offset_m, self.length_m)

    def from_start(self, s):
        return np.mod(np.asarray(s, float) - self.start_offset_m, self.length_m)

    def xy(self, s):
        s = np.mod(np.asarray(s, float), self.length_m)
        S, r, d = self.straight_m, self.radius_m, self.direction
        C = np.pi * r
        x, y = np.empty_like(s), np.empty_like(s)
        m0, m1, m2 = s < S, (s >= S) & (s < S + C), (s >= S + C) & (s < 2 * S + C)
        m3 = s >= 2 * S + C
        x[m0], y[m0] = -S / 2 + s[m0], -d * r
        a = (s[m1] - S) / r
        x[m1], y[m1] = S / 2 + r * np.sin(a), -d * r * np.cos(a)
        x[m2], y[m2] = S / 2 - (s[m2] - S - C), d * r
        a = (s[m3] - 2 * S - C) / r
        x[m3], y[m3] = -S / 2 - r * np.sin(a), d * r * np.cos(a)
        return np.stack([x, y], axis=-1)


def track_of(session):
    """The laps stage's track (from ``/speed`` or laps metadata), else the ISU short track."""
    track_type: type[Track] | type[_Oval]
    try:
        from headmon.laps.track import Track as track_type
    except ImportError:
        track_type = _Oval
    spec = None
    sp = session.stage("speed")
    if sp is not None:
        spec = sp.metadata.get("track")
    tb = session.table("laps")
    if spec is None and tb is not None and tb.schema.metadata:
        import json
        raw = tb.schema.metadata.get(b"track")
        if raw:
            try:
                spec = json.loads(raw)
            except ValueError:
                spec = None
    if isinstance(spec, dict):
        try:
            return track_type(length_m=float(spec["length_m"]), radius_m=float(spec["radius_m"]),
                         start_offset_m=float(spec.get("start_offset_m", 0.0)),
                         direction=int(spec.get("direction", 1)), name=str(spec.get("name", "")))
        except (KeyError, TypeError, ValueError):
            pass
    return track_type(length_m=111.12, radius_m=8.5, name="short")


def lateral(session, start_ns=None, end_ns=None):
    """(t_ns, lateral acceleration m/s^2, description) of the head, or None."""
    fused = session.stage("fused")
    # the laps stage's skating-aware orientation first, then the fused one
    for f, what in ((session.stage("speed"), "laps-corrected orientation"), (fused, "fused orientation")):
        if f is not None and "/orientation" in f.topics and "/accel_world" in f.topics:
            o = f.read("/orientation", start_ns=start_ns, end_ns=end_ns)
            a = f.read("/accel_world", start_ns=start_ns, end_ns=end_ns)
            if len(o["log_time"]) and np.array_equal(o["log_time"], a["log_time"]):
                y = quat.rotate_inverse(o["orientation"], a["accel"])[:, 1]
                return o["log_time"], y, f"gravity-free head-frame lateral (y, left) acceleration ({what})"
    for f, topic in ((fused, "/imu_filtered"), (session.stage("imu"), "/imu"), (fused, "/imu"),
                     (session.stage("raw"), "/imu")):
        if f is not None and topic in f.topics:
            d = f.read(topic, start_ns=start_ns, end_ns=end_ns)
            if len(d["log_time"]):
                return d["log_time"], d["accel"][:, 1], f"lateral (y, left) specific force of {topic}, gravity included"
    return None


def _laps_columns(tb):
    cols = {c: tb.column(c).to_numpy(zero_copy_only=False) for c in tb.column_names}
    return cols


def _valid_rows(cols):
    v = np.isfinite(np.asarray(cols["speed_mps"], float))
    for flag in ("valid", "complete", "ok"):
        if flag in cols:
            v &= np.asarray(cols[flag]).astype(bool)
    return v


def standing_start(cols):
    """Rows of half laps from the start line (the laps stage's ``start_source == "start"``)."""
    if "start_source" not in cols:
        return np.zeros(len(cols["half_lap"]), bool)
    return np.asarray(cols["start_source"]).astype(str) == "start"


def compared_pair(cols, which=None):
    """Row indices (first, second) of the two half laps the report compares: ``which`` (two
    half-lap numbers, ``--compare-pair``) or the fastest and the slowest that
    :func:`headmon.laps.core.pick_compare` chooses — the same pair ``laps`` compares, so a
    standing-start half lap is never the default "slowest". Invalid rows (no finite speed, a
    false validity flag) are never candidates. (None, None) when fewer than two."""
    from headmon.errors import InputError
    from headmon.laps.core import pick_compare
    hl = np.asarray(cols["half_lap"]).astype(int)
    ok = _valid_rows(cols)
    if which:
        a, b = (int(x) for x in which)
        rows = []
        for x in (a, b):
            m = np.flatnonzero(hl == x)
            if not m.size:
                raise InputError(f"--compare-pair {a},{b}: there is no half lap {x} (the session has half laps "
                                 f"{hl.min()}-{hl.max()})")
            rows.append(int(m[0]))
        return rows[0], rows[1]
    if np.count_nonzero(ok) < 2:
        return None, None
    iv = np.flatnonzero(ok)

    fast, slow = pick_compare({"half_lap": hl[iv], "speed_mps": np.asarray(cols["speed_mps"], float)[iv],
                               "start_source": np.where(standing_start(cols)[iv], "start", "")})
    return int(np.flatnonzero(hl == fast)[0]), int(np.flatnonzero(hl == slow)[0])


def mmss(seconds) -> str:
    """mm:ss.ss (a split as the skating world writes it)."""
    s = float(seconds)
    if not np.isfinite(s):
        return ""
    m, sec = divmod(round(s, 2), 60)
    return f"{int(m):02d}:{sec:05.2f}"


def summary_blocks(session, tid="summary-halflaps"):
    """The answer for a skating session: a sentence and the half-lap table with lap times and
    splits (``summary-halflaps``), marking the fastest and the slowest flying half lap (whatever
    ``--compare-pair`` chose for the figures); None without half laps."""
    tb = session.table("laps")
    if tb is None or not tb.num_rows:
        return None
    cols = _laps_columns(tb)
    hl = np.asarray(cols["half_lap"]).astype(int)
    dur = (np.asarray(cols["duration_s"], float) if "duration_s" in cols else
           (np.asarray(cols["t_end_ns"], np.int64) - np.asarray(cols["t_start_ns"], np.int64)) / 1e9)
    speed = np.asarray(cols["speed_mps"], float)
    lap = np.asarray(cols["lap"]).astype(int) if "lap" in cols else (hl - 1) // 2 + 1
    bout = np.asarray(cols["bout"]).astype(int) if "bout" in cols else np.zeros(len(hl), int)
    ts = np.asarray(cols["t_start_ns"], np.int64)
    te = np.asarray(cols["t_end_ns"], np.int64)
    a, b = compared_pair(cols, None)
    start = standing_start(cols)
    valid = _valid_rows(cols)
    rows = []
    for i in range(len(hl)):
        # the lap time on a lap's second half lap, when both halves belong to one lap and one bout
        same = np.flatnonzero((lap == lap[i]) & (bout == bout[i]))
        lap_t = float(dur[same].sum()) if len(same) == 2 and i == same[-1] else None
        first = int(np.flatnonzero(bout == bout[i])[0])
        mark = []
        if i == a:
            mark.append("fastest")
        if i == b:
            mark.append("slowest")
        if start[i]:
            mark.append("standing start (not ranked)")
        if not valid[i]:
            mark.append("excluded")
        rows.append([str(hl[i]), str(lap[i]), util.fixed(dur[i], 2), mmss(dur[i]),
                     util.fixed(lap_t, 2) if lap_t is not None else "", mmss(lap_t) if lap_t is not None else "",
                     mmss((te[i] - ts[first]) / 1e9), util.fixed(speed[i], 2), util.fixed(3.6 * speed[i], 1),
                     ", ".join(mark)])
    iv = np.flatnonzero(valid)
    pairs = list(zip(lap.tolist(), bout.tolist()))
    complete = sum(1 for k in set(pairs) if pairs.count(k) == 2)
    text = f"{len(hl)} half laps ({complete} complete {'lap' if complete == 1 else 'laps'})"
    if iv.size:
        text += f", mean speed {np.mean(speed[iv]):.2f} m/s ({3.6 * np.mean(speed[iv]):.1f} km/h)"
    if a is not None:
        text += (f"; fastest half lap {hl[a]} in {util.duration(dur[a], 2)} ({speed[a]:.2f} m/s), slowest half lap "
                 f"{hl[b]} in {util.duration(dur[b], 2)} ({speed[b]:.2f} m/s)")
    if start.any():
        text += "; the half lap from the standing start is not ranked"
    blocks = [Note(text + "."),
              Table(tid, "Half laps and laps" + (f": {session.name}" if session.name else ""),
                    ["half lap", "lap", "half-lap time (s)", "half-lap time (mm:ss.ss)", "lap time (s)",
                     "lap time (mm:ss.ss)", "split (mm:ss.ss)", "speed (m/s)", "speed (km/h)", ""], rows,
                    caption="Lap time on a lap's second half lap; split: time from the start of the bout's first "
                            "half lap to the end of this one. Fastest and slowest among the flying half laps, the "
                            "pair `headmon laps` compares.")]
    return blocks


def _halflap_speed_fig(cols, valid, pair):
    def build():
        fig, ax = render.new_figure(9.0, 3.2)
        ax = ax[0, 0]
        hl = np.asarray(cols["half_lap"])
        sp = np.asarray(cols["speed_mps"], float)
        colours = np.array(["#1f77b4"] * len(hl), dtype=object)
        colours[~valid] = "#bbbbbb"
        if pair[0] is not None:
            faster, slower = sorted(pair, key=lambda i: -sp[i])
            colours[faster] = "#2ca02c"
            colours[slower] = "#d62728"
        if valid.any():
            iv = np.flatnonzero(valid)
            ax.axhline(np.mean(sp[iv]), color="#555555", linestyle="--", linewidth=0.8,
                       label=f"mean {np.mean(sp[iv]):.2f} m/s")
            ax.legend(loc="lower right")
        ax.bar(hl, np.where(np.isfinite(sp), sp, 0), color=list(colours), width=0.8)
        ax.set_xlabel("half lap")
        ax.set_ylabel("average speed (m/s)")
        if len(hl) <= 40:
            ax.set_xticks(hl)
        return fig
    return build


def _kalman_fig(sp, cols, t0):
    def build():
        fig, ax = render.new_figure(9.0, 3.4)
        ax = ax[0, 0]
        t = (sp["log_time"] - t0) / 1e9
        v = sp["speed"]
        sd = np.sqrt(np.maximum(sp["speed_variance"], 0))
        step = max(1, len(t) // 4_000)   # ~650 pt wide: more points add bytes, not detail
        ax.fill_between(t[::step], (v - 1.96 * sd)[::step], (v + 1.96 * sd)[::step], color="#1f77b4", alpha=0.25,
                        linewidth=0, label="95 % band")
        ax.plot(t[::step], v[::step], color="#1f77b4", label="Kalman speed")
        if cols is not None:
            ts = (np.asarray(cols["t_start_ns"], np.int64) - t0) / 1e9
            te = (np.asarray(cols["t_end_ns"], np.int64) - t0) / 1e9
            ax.hlines(np.asarray(cols["speed_mps"], float), ts, te, color="#d62728", linewidth=1.6,
                      label="half-lap average")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("speed (m/s)")
        top = float(np.nanmax(v + 1.96 * sd)) if len(v) else 1.0
        if cols is not None and len(ts):
            # the half laps are what the filter is anchored to: frame them, not the run-up and stop
            span = te.max() - ts.min()
            x0, x1 = ts.min() - 0.1 * span, te.max() + 0.1 * span
            ax.set_xlim(max(x0, t[0]), min(x1, t[-1]))
            inside = (t >= x0) & (t <= x1)
            if inside.any():
                top = float(np.nanmax((v + 1.96 * sd)[inside]))
        ax.set_ylim(0, max(1.0, 1.1 * top))
        ax.legend(loc="lower right", ncols=3)
        return fig
    return build


def _fast_slow_fig(session, cols, pair, sp, chosen=False):
    speeds = np.asarray(cols["speed_mps"], float)
    fast, slow = sorted(pair, key=lambda i: -speeds[i])   # the faster green, as in the bar chart
    parts = []
    desc = ""
    for k, colour in ((fast, "#2ca02c"), (slow, "#d62728")):
        a, b = int(cols["t_start_ns"][k]), int(cols["t_end_ns"][k])
        lat = lateral(session, a, b)
        if lat is None:
            return None, None
        desc = lat[2]
        spd = None
        if sp is not None:
            m = (sp["log_time"] >= a) & (sp["log_time"] <= b)
            spd = ((sp["log_time"][m] - a) / 1e9, sp["speed"][m])
        parts.append((int(cols["half_lap"][k]), speeds[k], colour, (lat[0] - a) / 1e9, lat[1] * G_MG, spd))

    def build():
        nrows = 2 if sp is not None else 1
        fig, axes = render.new_figure(9.0, 2.8 * nrows + 0.4, nrows, 1, sharex=True)
        for hl, v, colour, t, y, spd in parts:
            axes[0, 0].plot(t, y, color=colour, label=f"half lap {hl}: {v:.2f} m/s")
            if spd is not None:
                axes[1, 0].plot(spd[0], spd[1], color=colour)
        axes[0, 0].set_ylabel("lateral acceleration (mg)")
        axes[0, 0].legend(loc="upper right")
        if sp is not None:
            axes[1, 0].set_ylabel("Kalman speed (m/s)")
        axes[-1, 0].set_xlabel("time since the half lap began (s)")
        return fig
    if chosen:
        cap = (f"Half lap {parts[0][0]} ({parts[0][1]:.2f} m/s, green) against half lap {parts[1][0]} "
               f"({parts[1][1]:.2f} m/s, red), chosen with --compare-pair; {desc}.")   # faster first
    else:
        cap = (f"Fastest (half lap {parts[0][0]}, {parts[0][1]:.2f} m/s) against slowest (half lap {parts[1][0]}, "
               f"{parts[1][1]:.2f} m/s) of the flying half laps, the pair `headmon laps` compares (a half lap from "
               f"the standing start is slow for another reason); {desc}.")
    return build, cap


def _track_positions(session, cols, track, t_ns):
    """Track position (m from the start line) at ``t_ns``: /speed's, else interpolated in half laps."""
    sp = session.stage("speed")
    if sp is not None and "/speed" in sp.topics:
        d = sp.read("/speed")
        if len(d["log_time"]) > 1:
            # unwrap, interpolate, wrap again
            L = track.length_m
            pos = np.unwrap(d["track_position"] * (2 * np.pi / L)) * (L / (2 * np.pi))
            p = np.interp(t_ns, d["log_time"], pos)
            inside = (t_ns >= d["log_time"][0]) & (t_ns <= d["log_time"][-1])
            return np.mod(p, L), inside
    if cols is None or track is None:
        return None, None
    ts = np.asarray(cols["t_start_ns"], np.int64)
    te = np.asarray(cols["t_end_ns"], np.int64)
    hl = np.asarray(cols["half_lap"], np.int64)
    # half lap k runs from one curve exit to the next: distance k * L/2 at its start
    bt = np.r_[ts, te[-1:]].astype(float)
    bd = np.r_[hl, hl[-1:] + 1].astype(float) * track.half_lap_m
    inside = (t_ns >= ts[0]) & (t_ns <= te[-1])
    s = np.interp(t_ns.astype(float), bt, bd)
    return track.from_start(s), inside


def _track_map_fig(session, cols, track):
    lat = lateral(session)
    if lat is None or track is None:
        return None, None
    t, y, desc = lat
    pos, inside = _track_positions(session, cols, track, t)
    if pos is None or not inside.any():
        return None, None
    nb = int(np.ceil(track.length_m / POS_BIN_M))
    b = np.clip((pos[inside] / POS_BIN_M).astype(np.int64), 0, nb - 1)
    cnt = np.bincount(b, minlength=nb)
    mean = np.bincount(b, weights=y[inside] * G_MG, minlength=nb) / np.maximum(cnt, 1)
    mean[cnt == 0] = np.nan
    s_edges = np.arange(nb + 1) * (track.length_m / nb)
    xy = track.xy(s_edges + track.start_offset_m)

    def build():
        from matplotlib.collections import LineCollection
        fig, ax = render.new_figure(7.0, 4.2)
        ax = ax[0, 0]
        seg = np.stack([xy[:-1], xy[1:]], axis=1)
        lim = float(np.nanpercentile(np.abs(mean), 98)) if np.isfinite(mean).any() else 1.0
        lc = LineCollection(list(seg), cmap="coolwarm", linewidths=7)   # a segment per bin
        lc.set_array(np.ma.masked_invalid(mean))
        lc.set_clim(-lim, lim)
        ax.add_collection(lc)
        outline = track.xy(np.linspace(0, track.length_m, 400))
        ax.plot(outline[:, 0], outline[:, 1], color="#999999", linewidth=0.5)
        for e in track.curve_exits_m:
            p = track.xy(np.array([e + track.start_offset_m]))[0]
            ax.plot([p[0]], [p[1]], marker="|", markersize=16, color="#d62728")
        p0 = track.xy(np.array([track.start_offset_m]))[0]
        ax.plot([p0[0]], [p0[1]], marker="o", color="black", markersize=4)
        ax.annotate("start", p0, textcoords="offset points", xytext=(4, -12), fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlim(outline[:, 0].min() - 3, outline[:, 0].max() + 3)
        ax.set_ylim(outline[:, 1].min() - 3, outline[:, 1].max() + 3)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(False)
        fig.colorbar(lc, ax=ax, label="mean lateral acceleration (mg)", shrink=0.8)
        return fig
    cap = (f"{track.name or 'track'} {track.length_m:g} m, skating counter-clockwise; {desc} averaged over all "
           f"laps in {POS_BIN_M} m bins of track position; red ticks: curve exits (half-lap boundaries).")
    return build, cap


def halflap_table(cols, t0):
    names = list(cols)
    order = ["half_lap", "t_start_ns", "t_end_ns", "duration_s", "distance_m", "speed_mps"]
    names = [c for c in order if c in names] + [c for c in names if c not in order]
    header, rows = [], []
    for c in names:
        header.append({"t_start_ns": "start (s)", "t_end_ns": "end (s)"}.get(c, c))
    for i in range(len(cols["half_lap"])):
        row = []
        for c in names:
            v = cols[c][i]
            if c in ("t_start_ns", "t_end_ns"):
                row.append(util.fixed((int(v) - t0) / 1e9, 2))
            elif isinstance(v, (float, np.floating)):
                row.append(util.fixed(v, 3) if c != "half_lap" else str(v))
            else:
                row.append(util.value_text(v))
        rows.append(row)
    return header, rows


def section(session, pair=None) -> Section | None:
    tb = session.table("laps")
    spf = session.stage("speed")
    if tb is None and spf is None:
        return None
    t0 = session.t0_ns()
    blocks: list[Block] = []
    cols = _laps_columns(tb) if tb is not None and tb.num_rows else None
    sp = spf.read("/speed") if spf is not None and spf.topics.get("/speed", ("", 0))[1] else None
    track = track_of(session)
    if tb is not None and cols is None:
        blocks.append(Note(f"{session.paths['laps']}: no half laps were detected (the laps stage found no skating "
                           "with curve exits in this recording)."))
    if cols is not None:
        valid = _valid_rows(cols)
        fast, slow = compared_pair(cols, pair)
        iv = np.flatnonzero(valid)
        sp_v = np.asarray(cols["speed_mps"], float)
        hl = cols["half_lap"]
        summary = f"{len(hl)} half laps"
        if iv.size:
            summary += f"; average {np.mean(sp_v[iv]):.2f} m/s"
        if fast is not None and not pair:
            summary += (f", fastest {sp_v[fast]:.2f} m/s (half lap {hl[fast]}), slowest {sp_v[slow]:.2f} m/s "
                        f"(half lap {hl[slow]})")
        elif pair:
            summary += f"; compared: half laps {hl[fast]} and {hl[slow]} (--compare-pair)"
        blocks.append(Note(summary + "."))
        start = standing_start(cols)
        grey = "grey: excluded (no valid speed)" + ("; the standing-start half lap is blue but not ranked"
                                                    if start.any() else "")
        what = (f"green and red: the compared half laps {hl[fast]} and {hl[slow]} (--compare-pair)" if pair else
                "green fastest, red slowest of the flying half laps")
        blocks.append(Figure("fig-halflap-speed", "Speed per half lap", _halflap_speed_fig(cols, valid, (fast, slow)),
                             f"Average speed of each half lap (half the lap length over its duration); {what}; "
                             f"{grey}.", thesis="5.10"))
    if sp is not None:
        blocks.append(Figure("fig-kalman-speed", "Continuous speed (Kalman)", _kalman_fig(sp, cols, t0),
                             "Kalman-filter speed with its 95 % band (1.96 standard deviations of the filter's "
                             "error variance) over the half-lap averages"
                             + (", framed on the half laps." if cols is not None else "."), thesis="5.12"))
    elif cols is not None:
        blocks.append(Note("No /speed input (the laps stage's MCAP): the continuous Kalman speed (thesis Figure "
                           "5.12) is not shown."))
    if cols is not None and fast is not None:
        build, cap = _fast_slow_fig(session, cols, (fast, slow), sp, chosen=bool(pair))
        if build is not None:
            blocks.append(Figure("fig-fast-slow", "Fastest vs slowest half lap", build, cap, thesis="5.13"))
        else:
            blocks.append(Note("No fused or IMU input: pass fused.mcap for the fastest vs slowest half-lap "
                               "comparison (thesis Figure 5.13) and the track map (Figure 5.14)."))
    build, cap = _track_map_fig(session, cols, track)
    if build is not None:
        blocks.append(Figure("fig-track-map", "Lateral acceleration around the track", build, cap, thesis="5.14"))
    if cols is not None:
        header, rows = halflap_table(cols, t0)
        blocks.append(Table("tab-halflaps", "Half laps", header, rows,
                            caption="Times in seconds from the start of the session."))
    return Section("skating", "Skating", blocks)
