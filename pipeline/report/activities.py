"""Report section "activities": timeline, time per activity, feature scatter (thesis §5.2).

Inputs: ``activities.parquet`` (``window``, ``t_start_ns``, ``t_end_ns``, ``label``,
``loglik_<class>``, and the model's feature columns when the classifier wrote them) and the
activity model (``model.json``, else the copy `classify predict` stores in the table's metadata:
each class's mean and covariance, thesis §2.4.1 eq. 23).

- timeline: the label of every window, consecutive windows of one label merged;
- time per activity: the summed window durations per label (figure and table);
- Figure 5.3: the windows' features (the model's first two) coloured by label, with each
  class Gaussian's 1, 2 and 3 standard-deviation contours (the ellipses
  ``(x - mu)^T Sigma^-1 (x - mu) = k^2`` from the eigen-decomposition of Sigma); an
  event-level model's windows are drawn at the mean of their events (columns
  ``<feature>_mean``, the point the thesis's Table 5.2 evaluates). Features
  the model takes as logarithms (``log_features``) are plotted on a log axis.
"""
from __future__ import annotations

import json

import numpy as np

from headmon.report import render, util
from headmon.report.document import Block, Figure, Note, Section, Table

UNKNOWN_COLOUR = "#bbbbbb"


def model_of(session):
    m = session.json("model")
    if m is None:
        tb = session.table("activities")
        meta = (tb.schema.metadata or {}) if tb is not None else {}
        raw = meta.get(b"model")
        if raw:
            try:
                m = json.loads(raw)
            except ValueError:
                m = None
    if isinstance(m, dict) and m.get("classes") and m.get("features"):
        return m
    return None


def class_colours(labels, model=None):
    names = [c["name"] for c in (model or {}).get("classes", [])]
    for lab in labels:
        if lab not in names and lab != "unknown":
            names.append(lab)
    out = {n: render.CLASS_COLOURS[i % len(render.CLASS_COLOURS)] for i, n in enumerate(names)}
    out["unknown"] = UNKNOWN_COLOUR
    if "non-wear" in out:   # the device off the head (headmon.classify.nonwear): dark grey everywhere
        from headmon.report.daily import NON_WEAR_COLOUR
        out["non-wear"] = NON_WEAR_COLOUR
    return out


def time_per_label(cols):
    dur = (np.asarray(cols["t_end_ns"], np.int64) - np.asarray(cols["t_start_ns"], np.int64)) / 1e9
    labels = np.asarray(cols["label"]).astype(str)
    out = {}
    for lab in sorted(set(labels.tolist())):
        m = labels == lab
        out[lab] = (int(m.sum()), float(dur[m].sum()))
    return out


def _runs(labels):
    """(start index, end index exclusive, label) of runs of equal labels."""
    if len(labels) == 0:
        return []
    ch = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    starts = np.r_[0, ch]
    ends = np.r_[ch, len(labels)]
    return [(int(a), int(b), str(labels[a])) for a, b in zip(starts, ends)]


def _timeline_fig(cols, colours, t0):
    ts = (np.asarray(cols["t_start_ns"], np.int64) - t0) / 1e9
    te = (np.asarray(cols["t_end_ns"], np.int64) - t0) / 1e9
    labels = np.asarray(cols["label"]).astype(str)
    order = np.argsort(ts, kind="stable")
    ts, te, labels = ts[order], te[order], labels[order]
    names = [n for n in colours if n in set(labels.tolist())]

    def build():
        fig, ax = render.new_figure(9.0, 0.45 * len(names) + 1.2)
        ax = ax[0, 0]
        span = float(te.max() - ts.min()) if len(ts) else 1.0
        div, unit = render.time_axis(span)
        for row, name in enumerate(names):
            bars = [(ts[a] / div, (te[b - 1] - ts[a]) / div) for a, b, lab in _runs(labels) if lab == name]
            ax.broken_barh(bars, (row - 0.4, 0.8), facecolors=colours[name], linewidth=0)
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(-0.6, len(names) - 0.4)
        ax.set_xlabel(f"time ({unit})")
        ax.grid(axis="y", visible=False)
        return fig
    return build


def _time_fig(tpl, colours):
    names = list(tpl)

    def build():
        fig, ax = render.new_figure(6.0, 0.4 * len(names) + 1.0)
        ax = ax[0, 0]
        secs = np.array([tpl[n][1] for n in names])
        div, unit = render.time_axis(float(secs.max()) if len(secs) else 1.0)
        ax.barh(range(len(names)), secs / div, color=[colours.get(n, UNKNOWN_COLOUR) for n in names])
        ax.set_yticks(range(len(names)), names)
        ax.invert_yaxis()
        ax.set_xlabel(f"time ({unit})")
        total = secs.sum()
        for i, s in enumerate(secs):
            ax.annotate(f"{100 * s / total:.1f} %", (s / div, i), xytext=(3, 0), textcoords="offset points",
                        va="center", fontsize=8)
        ax.margins(x=0.15)
        return fig
    return build


def ellipse(mean, cov, k, n=100):
    """Points (n, 2) of the k-sigma contour of a 2-D Gaussian."""
    w, v = np.linalg.eigh(np.asarray(cov, float))
    w = np.maximum(w, 0)
    a = np.linspace(0, 2 * np.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    return np.asarray(mean, float) + k * (circle * np.sqrt(w)) @ v.T


def _scatter_fig(model, cols, colours):
    feats = list(model["features"])[:2]
    logf = set(model.get("log_features", []))
    units = model.get("units", {})
    pts = None
    # window-level models: the feature columns themselves; event-level ones: the window means
    names = [f if (cols is not None and f in cols) else f"{f}_mean" for f in feats]
    if cols is not None and len(feats) == 2 and all(c in cols for c in names):
        X = np.column_stack([np.asarray(cols[c], float) for c in names])
        labels = np.asarray(cols["label"]).astype(str)
        ok = np.isfinite(X).all(axis=1)
        pts = (X[ok], labels[ok])

    def to_model(x, j):
        return np.log(np.maximum(x, 1e-12)) if feats[j] in logf else x

    def build():
        fig, ax = render.new_figure(6.5, 4.6)
        ax = ax[0, 0]
        if pts is not None:
            X, labels = pts
            step = max(1, len(X) // 5000)
            for name in colours:
                m = labels[::step] == name
                if m.any():
                    Xm = X[::step][m]
                    ax.scatter(to_model(Xm[:, 0], 0), to_model(Xm[:, 1], 1) if len(feats) > 1 else np.zeros(len(Xm)),
                               s=6, color=colours[name], alpha=0.6, linewidths=0, label=f"{name} windows")
        for c in model["classes"]:
            mu = np.asarray(c["mean"], float)[:2]
            cov = np.asarray(c["cov"], float)
            cov = cov[:2, :2] if cov.ndim == 2 else np.diag(cov[:2])
            col = colours.get(c["name"], UNKNOWN_COLOUR)
            for k, ls in ((1, "-"), (2, "--"), (3, ":")):
                e = ellipse(mu, cov, k)
                ax.plot(e[:, 0], e[:, 1], color=col, linestyle=ls, linewidth=1.0,
                        label=f"{c['name']} Gaussian" if k == 1 else None)
            ax.plot([mu[0]], [mu[1]], marker="+", color=col, markersize=9)
        lab = [f"{f} ({units.get(f, '')})".replace(" ()", "") for f in feats]
        lab = [f"log {x}" if feats[j] in logf else x for j, x in enumerate(lab)]
        ax.set_xlabel(lab[0])
        ax.set_ylabel(lab[1] if len(lab) > 1 else "")
        ax.legend(loc="best")
        return fig
    cap = (f"Model {model.get('name') or ''}: class means (+) and 1, 2, 3 standard-deviation contours "
           f"(solid, dashed, dotted) of {', '.join(feats)}")
    cap += "; dots: the windows' features." if pts is not None else \
        "; the activities table holds no feature columns, so only the model is drawn."
    return build, cap


def section(session) -> Section | None:
    tb = session.table("activities")
    model = model_of(session)
    if tb is None and model is None:
        return None
    t0 = session.t0_ns()
    blocks: list[Block] = []
    cols = None
    if tb is not None and tb.num_rows:
        cols = {c: tb.column(c).to_numpy(zero_copy_only=False) for c in tb.column_names}
        labels = np.asarray(cols["label"]).astype(str)
        colours = class_colours(sorted(set(labels.tolist())), model)
        tpl = time_per_label(cols)
        total = sum(v[1] for v in tpl.values())
        blocks.append(Figure("fig-activity-timeline", "Activity timeline", _timeline_fig(cols, colours, t0),
                             f"Label of each of the {len(labels):,} windows."))
        blocks.append(Figure("fig-activity-time", "Time per activity", _time_fig(tpl, colours),
                             f"Summed window durations; {util.duration(total)} in all."))
        blocks.append(Table("tab-activity-time", "Time per activity", ["activity", "windows", "time", "share (%)"],
                            [[k, str(n), util.duration(s), util.fixed(100 * s / total if total else 0, 1)]
                             for k, (n, s) in tpl.items()]))
        from headmon.report import daily   # all-day recordings: actogram, days, non-wear (issue 29)
        blocks += [b for b in (daily.actogram_figure(session, cols, colours), daily.daily_table(session)) if b]
    else:
        colours = class_colours([], model)
        if tb is not None:
            blocks.append(Note("The activities table has no windows."))
    if model is not None:
        build, cap = _scatter_fig(model, cols, colours)
        blocks.append(Figure("fig-feature-scatter", "Feature distribution and class Gaussians", build, cap,
                             thesis="5.3"))
        blocks.append(Table("tab-model", "Activity model", ["class", "prior", "mean", "standard deviation"],
                            [[c["name"], util.num(c.get("prior")), util.value_text(c["mean"]),
                              util.value_text(np.sqrt(np.diag(np.atleast_2d(np.asarray(c["cov"], float)))).tolist())]
                             for c in model["classes"]],
                            caption=f"Features: {', '.join(model['features'])}."))
    elif tb is not None:
        blocks.append(Note("No model.json input: the feature scatter with the class Gaussians (thesis Figure 5.3) "
                           "needs the activity model."))
    return Section("activities", "Activities", blocks)
