"""Report parts of ``headmon stats``: head-motion statistics per activity (Carriot et al. 2014).

Inputs: ``stats.parquet`` (one row per scope and signal: ``scope`` is ``all`` or an activity
label, ``signal`` one of :data:`MOTION` or ``pitch``/``roll``; ``sd``, percentiles
``p01``..``p99``, ``kurtosis``, and the two-power-law fit of the Welch spectrum
``psd_low_slope``, ``psd_high_slope``, ``psd_transition_hz`` with their 95 % intervals
(``_lo``/``_hi``), the band fitted, the floor and a gait peak, issue 26) and
``spectra.parquet`` (long format: ``scope, signal, freq_hz, psd``).

- summary table ``summary-stats``: per activity and motion signal the SD, the 95th percentile,
  the kurtosis and the spectrum's transition frequency with its 95 % interval; linear acceleration in G as the
  literature gives it (Carriot 2014, Schneider 2017), angular velocity in deg/s;
- one log-log spectrum figure per activity in the manner of Carriot 2014 (their Figure 3):
  the six motion dimensions' power spectra with the fitted two power laws drawn from the
  table's slopes and transition frequency (each line anchored on the spectrum at the
  transition frequency, since the table holds slopes, not intercepts);
- the whole table (``tab-stats``), for the spreadsheet;
- with two sessions (``report --compare``): per activity and signal both sessions' SD, their
  difference, and two effect sizes (see :func:`effect_sizes`); the two distributions (the
  quantile functions through p01..p99) and spectra overlaid.
"""
from __future__ import annotations

import re

import numpy as np

from headmon import quat
from headmon.report import render, util
from headmon.report.document import Block, Figure, Note, Section, Table
from headmon.stats import core as _stats

ANGVEL = ("angvel_x", "angvel_y", "angvel_z")
LINACC = ("linacc_x", "linacc_y", "linacc_z")
MOTION = ANGVEL + LINACC
ORIENT = ("pitch", "roll")
PERCENTILES = tuple(f"p{q:02d}" for q in _stats.PERCENTILES)   # the stats table's percentile columns
AXIS_NAME = {"x": "x (roll axis)", "y": "y (pitch axis)", "z": "z (yaw axis)"}
FIT_BAND_HZ = (_stats.StatsParams().fit_low_hz, 25.0)   # stats' default band at 100 Hz (a table without its band)
#: the stats table's spectral figures with their 95 % interval columns (issue 26)
INTERVALS = {"psd_low_slope": ("psd_low_slope_lo", "psd_low_slope_hi"),
             "psd_high_slope": ("psd_high_slope_lo", "psd_high_slope_hi"),
             "psd_transition_hz": ("psd_transition_lo_hz", "psd_transition_hi_hz")}


def rows_of(session):
    """{(scope, signal): {column: value}} of the session's stats table, or None."""
    tb = session.table("stats")
    if tb is None or not tb.num_rows:
        return None
    d = tb.to_pydict()
    return {(str(d["scope"][i]), str(d["signal"][i])): {c: d[c][i] for c in d} for i in range(tb.num_rows)}


def frame_of(session) -> str:
    """The axes the stats table's figures are in (its ``frame`` column): ``head (auto)``,
    ``head (mount)``, ``sensor``; a table from before the column existed is in sensor axes."""
    tb = session.table("stats")
    if tb is None or "frame" not in tb.column_names or not tb.num_rows:
        return "sensor"
    vals = sorted({str(v) for v in tb.column("frame").to_pylist() if v is not None})
    return ", ".join(vals) or "sensor"


def frame_note(session) -> Note:
    """One line: which axes the statistics are in, and how they were found."""
    import json

    frame = frame_of(session)
    tb = session.table("stats")
    hf = None
    try:
        hf = json.loads((tb.schema.metadata or {}).get(b"headmon", b"{}")).get("head_frame")
    except (ValueError, AttributeError):
        hf = None
    from headmon.fuse.headframe import describe
    if hf is None and frame != "sensor":   # a CSV table: its frame column, no metadata
        how = "how the head frame was found is in the fused file's fusion.head_frame (a CSV table carries no metadata)"
    else:
        how = describe(hf)
    return Note(f"Axes of the statistics: {frame}; {how}.")


def scopes_of(rows):
    """The table's scopes: ``all`` first, then the activities, the longest first."""
    out: list[str] = []
    dur: dict[str, float] = {}
    for (sc, _sig), r in rows.items():
        if sc not in out:
            out.append(sc)
        x = _f((r or {}).get("duration_s"))
        dur[sc] = max(dur.get(sc, 0.0), x if np.isfinite(x) else 0.0)
    return sorted(out, key=lambda s: (s != "all", -dur[s], out.index(s)))


def display(signal, unit):
    """(scale, unit shown): linear acceleration in G (as the literature shows it), else as stored."""
    if signal.startswith("linacc") and str(unit).replace(" ", "") in ("m/s^2", "m/s2", "m/s²", ""):
        return 1.0 / quat.GRAVITY, "G"
    return 1.0, str(unit or ("deg/s" if signal.startswith("angvel") else "deg"))


def _f(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x


def _cell(v, scale=1.0, digits=4):
    x = _f(v) * scale
    return util.num(x, digits)   # util.MISSING when NaN


def _with_interval(r, col, digits=3):
    """A spectral figure with its 95 % interval, ``3.02 (2.9–3.1)``; the figure alone when the
    table has no interval (an older table, or no bootstrap); util.MISSING when NaN (the note says why)."""
    x = _f(r.get(col))
    if not np.isfinite(x):
        return util.MISSING
    a, b = (_f(r.get(c)) for c in INTERVALS[col])
    s = util.num(x, digits)
    return s + (f" ({util.num(a, 2)}–{util.num(b, 2)})" if np.isfinite(a) and np.isfinite(b) else "")


def signal_label(sig):
    if sig in MOTION:
        kind = "angular velocity" if sig.startswith("angvel") else "linear acceleration"
        return f"{kind} {AXIS_NAME[sig[-1]]}"
    return sig


def _too_little(r):
    """The row's ``note`` when the row has no statistics (``headmon stats`` says there why), or
    "". A row with statistics may carry spectral notes (the band, a peak, why a spectral figure
    is NaN): those are in the full table, not the summary."""
    v = r.get("note")
    return util.tidy(v) if v and not np.isfinite(_f(r.get("sd"))) else ""


def summary_table(rows, tid="summary-stats", title="Head-motion statistics per activity"):
    """One row per activity and quantity (angular velocity, linear acceleration), the three
    head axes side by side: SD, p95, the spectrum's transition frequency."""
    body = []
    for sc in scopes_of(rows):
        for quantity, group in (("angular velocity", ANGVEL), ("linear acceleration", LINACC)):
            rs = [rows.get((sc, sig)) for sig in group]
            if all(r is None for r in rs):
                continue
            rs = [r or {} for r in rs]
            scale, unit = display(group[0], rs[0].get("unit"))
            notes = sorted({n for n in (_too_little(r) for r in rs) if n})
            dur = max(_f(r.get("duration_s")) for r in rs)
            body.append([sc, quantity, unit, *[_cell(r.get("sd"), scale) for r in rs],
                         *[_cell(r.get("p95"), scale) for r in rs], *[_with_interval(r, "psd_transition_hz") for r in rs],
                         "; ".join(notes) or util.duration(dur)])
    return Table(tid, title, ["activity", "quantity", "unit", "SD x", "SD y", "SD z", "p95 x", "p95 y", "p95 z",
                              "transition x (Hz)", "transition y (Hz)", "transition z (Hz)", "data"], body,
                 caption="Head frame FLU: x the roll axis (forward), y pitch (left), z yaw (up). SD and 95th "
                         "percentile of each axis over the activity's samples; linear acceleration gravity-free, in "
                         "G = 9.80665 m/s^2 as the literature gives it; transition: where the two power laws "
                         "fitted to the spectrum meet (Carriot et al. 2014), with its 95 % interval (block bootstrap "
                         "over Welch segments) in brackets; n/a where there is none (the note column of the full "
                         "table says why: too little data, a dominant peak that is the spectrum, no transition inside "
                         "the band). Kurtosis, "
                         "slopes and every other statistic are in the statistics section.")


def spectra_of(session):
    """{(scope, signal): (freq_hz, psd)} of the session's spectra table, or {}."""
    tb = session.table("spectra")
    if tb is None or not tb.num_rows:
        return {}
    sc = np.asarray(tb.column("scope").to_pylist(), dtype=object).astype(str)
    sg = np.asarray(tb.column("signal").to_pylist(), dtype=object).astype(str)
    f = np.asarray(tb.column("freq_hz").to_numpy(zero_copy_only=False), float)
    p = np.asarray(tb.column("psd").to_numpy(zero_copy_only=False), float)
    idx: dict[tuple[str, str], list[int]] = {}
    for i, k in enumerate(zip(sc.tolist(), sg.tolist())):
        idx.setdefault(k, []).append(i)
    out = {}
    for k, ks in idx.items():
        rows = np.asarray(ks)
        o = rows[np.argsort(f[rows], kind="stable")]
        out[k] = (f[o], p[o])
    return out


def fit_band(session):
    """The band ``headmon stats`` fitted (its "headmon" metadata's parameters), else the default."""
    import json
    tb = session.table("stats")
    try:
        p = json.loads((tb.schema.metadata or {}).get(b"headmon", b"{}")).get("parameters") or {}
        lo, hi = float(p["fit_low_hz"]), float(p["fit_high_hz"])
    except (ValueError, KeyError, TypeError, AttributeError):
        return FIT_BAND_HZ
    return (lo, hi) if 0 < lo < hi else FIT_BAND_HZ


def row_band(r, band=FIT_BAND_HZ):
    """The band the row was fitted over (its ``psd_band_low_hz``/``psd_band_high_hz``: the
    noise floor may have ended it), else ``band``."""
    a, b = _f(r.get("psd_band_low_hz")), _f(r.get("psd_band_high_hz"))
    return (a, b) if np.isfinite(a) and np.isfinite(b) and 0 < a < b else band


def fit_lines(f, psd, r, band=FIT_BAND_HZ):
    """The two power laws of a stats row over its fit band (:func:`row_band`): [(freq, psd)],
    anchored on the spectrum at the transition frequency (the table has slopes and the
    breakpoint only)."""
    band = row_band(r, band)
    ft, lo, hi = _f(r.get("psd_transition_hz")), _f(r.get("psd_low_slope")), _f(r.get("psd_high_slope"))
    ok = (f > 0) & (psd > 0) & np.isfinite(psd)
    if not (np.isfinite(ft) and np.isfinite(lo) and np.isfinite(hi) and ft > 0 and ok.sum() > 2):
        return []
    f0, f1 = max(band[0], f[ok].min()), min(band[1], f[ok].max())
    if not f0 < ft < f1:
        return []
    s_t = float(np.exp(np.interp(np.log(ft), np.log(f[ok]), np.log(psd[ok]))))
    out = []
    for a, b, slope in ((f0, ft, lo), (ft, f1, hi)):
        x = np.geomspace(a, b, 20)
        out.append((x, s_t * (x / ft) ** slope))
    return out


def _slug(s):
    return re.sub(r"[^a-z0-9]+", "-", str(s).lower()).strip("-") or "x"


def spectrum_figure(scope, rows, spectra, fid=None, overlay=None, band=FIT_BAND_HZ):
    """Carriot-style log-log spectra of one scope: angular velocity and linear acceleration
    panels, the three axes in their colours, the fitted power laws dashed. ``overlay``: a second
    session's (rows, spectra, label, own label) drawn thinner for --compare."""
    have = [s for s in MOTION if (scope, s) in spectra]
    if not have:
        return None

    def build():
        fig, axes = render.new_figure(9.0, 3.4, 1, 2)
        for k, group in enumerate((ANGVEL, LINACC)):
            ax = axes[0, k]
            sets = [(rows, spectra, "-", 1.0, None)]
            if overlay is not None:
                sets = [(rows, spectra, "-", 1.0, overlay[3]), (overlay[0], overlay[1], ":", 1.0, overlay[2])]
            unit = ""
            for rws, sps, ls, _w, lab in sets:
                for j, sig in enumerate(group):
                    if (scope, sig) not in sps:
                        continue
                    f, p = sps[(scope, sig)]
                    r = rws.get((scope, sig), {})
                    scale, unit = display(sig, r.get("unit"))
                    m = (f > 0) & (p > 0)
                    ax.loglog(f[m], p[m] * scale ** 2, color=render.AXIS_COLOURS[j], linestyle=ls,
                              label=f"{sig[-1]}" + (f" {lab}" if lab else ""))
                    if overlay is None:
                        for x, y in fit_lines(f, p, r, band):
                            ax.loglog(x, y * scale ** 2, color="black", linestyle="--", linewidth=0.7)
                        a, b = _f(r.get("psd_transition_lo_hz")), _f(r.get("psd_transition_hi_hz"))
                        if np.isfinite(a) and np.isfinite(b):   # the transition's 95 % interval
                            ax.axvspan(a, b, color=render.AXIS_COLOURS[j], alpha=0.12, linewidth=0)
                        fl = _f(r.get("psd_floor_density"))
                        if np.isfinite(fl) and sig in MOTION:   # the white noise floor the band ended at
                            ax.axhline(fl * scale ** 2, color=render.AXIS_COLOURS[j], linestyle=":", linewidth=0.6)
            ax.set_xlabel("frequency (Hz)")
            ax.set_ylabel(f"PSD (({unit})²/Hz)")
            ax.set_title("angular velocity" if k == 0 else "linear acceleration", loc="left")
            ax.legend(loc="lower left", fontsize=7, ncols=2 if overlay is not None else 1)
        return fig
    cap = (f"Power spectral density of the head's angular velocity and gravity-free linear acceleration, "
           f"{'whole recording' if scope == 'all' else scope}; ")
    cap += ("dashed: the two fitted power laws meeting at the transition frequency (Carriot et al. 2014), drawn "
            "over the band each row was fitted on (it ends where the spectrum comes near the sensor's noise floor, "
            "dotted); shaded: the transition's 95 % interval (block bootstrap over Welch segments)."
            if overlay is None else f"solid {overlay[3]}, dotted {overlay[2]}.")
    return Figure(fid or f"fig-spectrum-{_slug(scope)}", f"Spectra: {scope}", build, cap)


def spectrum_scopes(rows, spectra):
    """The scopes to draw a spectrum for: each activity, else the whole recording."""
    scopes = [s for s in scopes_of(rows or {k: None for k in spectra}) if s != "all" and
              any((s, g) in spectra for g in MOTION)]
    if not scopes and any(("all", g) in spectra for g in MOTION):
        scopes = ["all"]
    return scopes


def summary_blocks(session, suffix=""):
    """``summary-stats`` and a spectrum figure per activity; [] without a stats table."""
    rows = rows_of(session)
    if rows is None:
        return []
    blocks = [summary_table(rows, "summary-stats" + suffix), frame_note(session)]
    spectra = spectra_of(session)
    for sc in spectrum_scopes(rows, spectra):
        f = spectrum_figure(sc, rows, spectra, fid=f"fig-spectrum-{_slug(sc)}{suffix}", band=fit_band(session))
        if f is not None:
            blocks.append(f)
    if not spectra:
        blocks.append(Note("No spectra input: run `headmon stats --spectra spectra.parquet` and pass it for the "
                           "spectrum figures."))
    return blocks


def activity_times(session):
    """{activity: seconds} from the stats table's ``duration_s`` (when there is no activities
    table), with the whole recording's under ``all``."""
    rows = rows_of(session)
    if rows is None:
        return {}
    out: dict[str, float] = {}
    for (sc, _sig), r in rows.items():
        x = _f(r.get("duration_s"))
        if np.isfinite(x):
            out[sc] = max(out.get(sc, 0.0), x)
    return out


# --------------------------------------------------------------------------- full table
def section(session) -> Section | None:
    rows = rows_of(session)
    if rows is None:
        return None
    tb = session.table("stats")
    units = {}
    meta = tb.schema.metadata or {}
    cols = [c for c in ("scope", "signal", "unit", "n_samples", "duration_s", "mean", "sd", "rms", *PERCENTILES,
                        "skewness", "kurtosis", *[x for k, v in INTERVALS.items() for x in (k, *v)], "psd_fit_r2",
                        "psd_band_low_hz", "psd_band_high_hz", "peak_hz", "peak_share")
            if c in tb.column_names]
    cols += [c for c in tb.column_names if c not in cols and c not in ("recording", "device", "session", "subject")]
    body = []
    for sc in scopes_of(rows):
        for sig in (*MOTION, *ORIENT, *sorted({g for s, g in rows if s == sc} - set(MOTION) - set(ORIENT))):
            r = rows.get((sc, sig))
            if r is None:
                continue
            body.append([util.value_text(r.get(c)) if not isinstance(r.get(c), float) else util.num(r[c], 4)
                         for c in cols])
    if b"units" in meta:
        import json
        try:
            units = json.loads(meta[b"units"])
        except ValueError:
            units = {}
    named = {k: v for k, v in (units.items() if isinstance(units, dict) else []) if isinstance(v, str) and
             v not in ("signal", "1") and k in cols}
    cap = ("Every row and column of the stats table; values in the row's unit" +
           ("; " + "; ".join(f"{k} {v}" for k, v in named.items()) if named else "") +
           ". pyarrow (or any Parquet reader) opens the same table for a spreadsheet.")
    blocks: list[Block] = [Table("tab-stats", "All statistics", cols, body, caption=cap, max_rows=500)]
    orient = [[sc, sig, _cell(r.get("mean")), _cell(r.get("sd")), _cell(r.get("p05")), _cell(r.get("p95"))]
              for sc in scopes_of(rows) for sig in ORIENT if (r := rows.get((sc, sig))) is not None]
    if orient:
        blocks.insert(0, Table("tab-stats-orientation", "Head orientation relative to gravity",
                               ["activity", "angle", "mean (deg)", "SD (deg)", "p05 (deg)", "p95 (deg)"], orient,
                               caption="Pitch (positive nose down in FLU) and roll of the head relative to gravity; "
                                       "pitch is usually the more variable and biased downward (Sinnott et al.)."))
    blocks.insert(0, frame_note(session))
    return Section("stats", "Head-motion statistics", blocks)


# --------------------------------------------------------------------------- two sessions
def effect_sizes(a, b):
    """(Cohen's d, lnVR) of two stats rows: d = (mean_B - mean_A) / pooled SD (a shift of the
    distribution: head orientation's bias), lnVR = ln(SD_B / SD_A) (a change of variability,
    the log variability ratio of Nakagawa et al. 2015: what angular velocity and acceleration
    change by; 0.69 is twice as variable). The pooled SD weighs each session by its samples."""
    ma, mb, sa, sb = _f(a.get("mean")), _f(b.get("mean")), _f(a.get("sd")), _f(b.get("sd"))
    na, nb = _f(a.get("n_samples")), _f(b.get("n_samples"))
    if not (np.isfinite(na) and np.isfinite(nb) and na > 1 and nb > 1):
        na = nb = 2.0
    pooled = np.sqrt(((na - 1) * sa ** 2 + (nb - 1) * sb ** 2) / (na + nb - 2))
    d = (mb - ma) / pooled if pooled > 0 else float("nan")
    lnvr = float(np.log(sb / sa)) if sa > 0 and sb > 0 else float("nan")
    return float(d), lnvr


def compare_table(ra, rb, name_a, name_b, tid="summary-compare-stats"):
    body = []
    for sc in [s for s in scopes_of(ra) if s in scopes_of(rb)]:
        for sig in (*MOTION, *ORIENT):
            a, b = ra.get((sc, sig)), rb.get((sc, sig))
            if a is None or b is None:
                continue
            scale, unit = display(sig, a.get("unit"))
            sa, sb = _f(a.get("sd")) * scale, _f(b.get("sd")) * scale
            d, lnvr = effect_sizes(a, b)
            pct = 100 * (sb - sa) / sa if sa else float("nan")
            body.append([sc, signal_label(sig), unit, _cell(sa), _cell(sb), _cell(sb - sa),
                         util.MISSING if not np.isfinite(pct) else f"{pct:+.1f} %", _cell(lnvr), _cell(d),
                         _cell(a.get("p95"), scale), _cell(b.get("p95"), scale),
                         _with_interval(a, "psd_transition_hz"), _with_interval(b, "psd_transition_hz")])
    return Table(tid, f"Statistics side by side: {name_a} (A) and {name_b} (B)",
                 ["activity", "signal", "unit", "SD A", "SD B", "SD B − A", "change", "lnVR", "d",
                  "p95 A", "p95 B", "transition A (Hz)", "transition B (Hz)"], body,
                 caption="Effect sizes per signal and activity: lnVR = ln(SD B / SD A), the log variability ratio "
                         "(0 no change, +0.69 twice as variable); d = (mean B − mean A) / pooled SD, Cohen's d of a "
                         "shift (meaningful for the orientation angles; about 0 for zero-mean rates). Samples are "
                         "autocorrelated, so no p-values are given.")


def distribution_figure(scope, ra, rb, name_a, name_b, fid):
    """Both sessions' distributions of each motion signal in one scope, overlaid: the quantile
    functions through the table's percentiles (the stats table holds no histogram)."""
    sigs = [s for s in MOTION + ORIENT if (scope, s) in ra and (scope, s) in rb]
    if not sigs:
        return None
    q = np.array([int(p[1:]) for p in PERCENTILES]) / 100.0

    def build():
        n = len(sigs)
        ncols = 4 if n > 6 else 3
        nrows = int(np.ceil(n / ncols))
        fig, axes = render.new_figure(9.0, 2.1 * nrows + 0.4, nrows, ncols)
        for k, sig in enumerate(sigs):
            ax = axes[k // ncols, k % ncols]
            for rows, colour, name in ((ra, "#1f77b4", name_a), (rb, "#ff7f0e", name_b)):
                r = rows[(scope, sig)]
                scale, unit = display(sig, r.get("unit"))
                x = np.array([_f(r.get(p)) for p in PERCENTILES]) * scale
                m = np.isfinite(x)
                ax.plot(x[m], q[m], color=colour, marker="o", markersize=2.5, label=name)
            ax.set_title(f"{sig} ({unit})", loc="left", fontsize=8)
            ax.set_ylim(0, 1)
            if k % ncols == 0:
                ax.set_ylabel("cumulative share")
        for k in range(len(sigs), axes.size):
            axes[k // ncols, k % ncols].axis("off")
        axes[0, 0].legend(loc="upper left", fontsize=7)
        return fig
    return Figure(fid, f"Distributions: {scope}", build,
                  f"{'Whole recording' if scope == 'all' else scope}: the share of samples below each value (through "
                  f"the 1st, 5th, 25th, 50th, 75th, 95th and 99th percentiles) of {name_a} (blue) and {name_b} "
                  "(orange); a wider curve is a more variable head.")


def compare_blocks(a, b):
    """The statistics comparison of two sessions: the table, then per activity the overlaid
    distributions and spectra; [] unless both have stats."""
    ra, rb = rows_of(a), rows_of(b)
    if ra is None or rb is None:
        return []
    blocks = [compare_table(ra, rb, a.name, b.name)]
    sa, sb = spectra_of(a), spectra_of(b)
    for sc in [s for s in scopes_of(ra) if s in scopes_of(rb)]:
        f = distribution_figure(sc, ra, rb, a.name, b.name, f"fig-compare-distribution-{_slug(sc)}")
        if f is not None:
            blocks.append(f)
        if sc in spectrum_scopes(ra, sa) and sc in spectrum_scopes(rb, sb):
            g = spectrum_figure(sc, ra, sa, fid=f"fig-compare-spectrum-{_slug(sc)}", overlay=(rb, sb, b.name, a.name))
            if g is not None:
                blocks.append(g)
    return blocks
