"""headmon.report: one self-contained, reproducible HTML (or PDF) report from stage outputs.

The reports replace the thesis's GUI (§5.3.5). The first section answers the reader's
question (:mod:`~headmon.report.summary`, ``<section id="summary">``: half-lap times and
splits for skating, time per activity and head-motion statistics with spectra for
activities); the other sections are chosen by the inputs given (:mod:`headmon.report.inputs`
detects each file's kind), and the recording's details are the appendix at the end:

- stats (:mod:`~headmon.report.stats`): every statistic of ``headmon stats``, head
  orientation relative to gravity;
- recording (appendix) (:mod:`~headmon.report.recording`): device, duration, link/log statistics, gaps,
  calibration used and its residuals, noise figures;
- motion (:mod:`~headmon.report.motion`): accelerations and angular rates (Figures 5.6, 5.7),
  orientation (Figures 5.8, 5.9);
- skating (:mod:`~headmon.report.skating`): speed per half lap (5.10), Kalman speed with its
  band (5.12), fastest vs slowest half lap (5.13), track map (5.14), half-lap table;
- activities (:mod:`~headmon.report.activities`): timeline, time per activity, feature scatter
  with the class Gaussians (5.3);
- with two sessions (``compare``), a comparison section and every section side by side.

Deterministic: the same inputs give the same bytes. Nothing depends on the clock, the
machine's fonts or random salts (see :mod:`~headmon.report.render`); the build time is
printed only when ``SOURCE_DATE_EPOCH`` is set, and then it is that time.

>>> html = build_html(["out/sk1/"])                       # doctest: +SKIP
>>> report_file(["out/sk1/"], "report.html", pdf="report.pdf")   # doctest: +SKIP
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from headmon.report.inputs import Session, detect_kind, gather  # noqa: F401

SECTION_BUILDERS = ("motion", "skating", "activities", "stats", "recording")   # after the summary; recording last
APPENDIX = ("recording",)


def _builders(pair=None):
    from headmon.report import activities, motion, recording, skating, stats
    return {"motion": motion.section, "skating": lambda s: skating.section(s, pair), "activities": activities.section,
            "stats": stats.section, "recording": recording.section}


def _inputs_rows(sessions):
    from headmon.mcapio import file_sha256
    rows = []
    for s in sessions:
        for k in s.kinds:
            for p in [s.paths[k], *s.extra.get(k, [])]:
                rows.append([s.name, k, str(p), f"{Path(p).stat().st_size:,}", file_sha256(p)[:16]])
    return rows


def _footer():
    from headmon import __version__
    from headmon.report import util
    text = (f"headmon {__version__} report. Reproducible: the same inputs give the same file; "
            "figures are drawn with matplotlib (DejaVu Sans) as inline SVG.")
    sde = os.environ.get("SOURCE_DATE_EPOCH")
    if sde:
        try:
            text += f" Built {util.utc(int(sde) * 1_000_000_000)} (SOURCE_DATE_EPOCH)."
        except ValueError:
            pass
    return text


def session_summary(s: Session) -> dict:
    """Key figures of one session for the comparison table (label -> text)."""
    from headmon.report import activities, recording, util
    out = {}
    _kind, f, _topic, st = recording.source_stats(s)   # read once: the appendix uses it too
    if f is not None and f.time_range:
        out["duration"] = util.duration((f.time_range[1] - f.time_range[0]) / 1e9)
        if st:
            out["samples"] = f"{st['n']:,}"
            out["samples lost in sample-counter gaps"] = f"{st['lost']:,} in {st['n_gaps']} gaps"
    tb = s.table("laps")
    if tb is not None and tb.num_rows:
        v = np.asarray(tb.column("speed_mps").to_numpy(zero_copy_only=False), float)
        v = v[np.isfinite(v)]
        out["half laps"] = str(tb.num_rows)
        if v.size:
            out["mean half-lap speed"] = f"{v.mean():.2f} m/s"
            out["fastest half lap"] = f"{v.max():.2f} m/s"
            out["slowest half lap"] = f"{v.min():.2f} m/s"
    tb = s.table("activities")
    if tb is not None and tb.num_rows:
        cols = {c: tb.column(c).to_numpy(zero_copy_only=False) for c in ("t_start_ns", "t_end_ns", "label")}
        tpl = activities.time_per_label(cols)
        total = sum(x[1] for x in tpl.values())
        for k, (_n, secs) in tpl.items():
            out[f"time {k}"] = f"{util.duration(secs)} ({100 * secs / total:.1f} %)" if total else util.duration(secs)
    return out


def _compare_section(a: Session, b: Session):
    from headmon.report import activities, render
    from headmon.report.document import Block, Figure, Section, Table
    sa, sb = session_summary(a), session_summary(b)
    keys = list(sa) + [k for k in sb if k not in sa]
    blocks: list[Block] = [Table("tab-compare", "Key figures", ["", a.name, b.name],
                                          [[k, sa.get(k, ""), sb.get(k, "")] for k in keys])]
    ta, tb = a.table("laps"), b.table("laps")
    if ta is not None and tb is not None and ta.num_rows and tb.num_rows:
        def build():
            fig, ax = render.new_figure(9.0, 3.2)
            ax = ax[0, 0]
            for s, t, colour, off in ((a, ta, "#1f77b4", -0.2), (b, tb, "#ff7f0e", 0.2)):
                hl = np.asarray(t.column("half_lap").to_numpy(zero_copy_only=False), float)
                v = np.asarray(t.column("speed_mps").to_numpy(zero_copy_only=False), float)
                ax.bar(hl + off, np.where(np.isfinite(v), v, 0), width=0.4, color=colour, label=s.name)
            ax.set_xlabel("half lap")
            ax.set_ylabel("average speed (m/s)")
            ax.legend(loc="lower right")
            return fig
        blocks.append(Figure("fig-compare-halflap-speed", "Speed per half lap, both sessions", build,
                             f"{a.name} (blue) and {b.name} (orange).", thesis="5.10"))
    aa, ab = a.table("activities"), b.table("activities")
    if aa is not None and ab is not None and aa.num_rows and ab.num_rows:
        tpls = []
        for t in (aa, ab):
            cols = {c: t.column(c).to_numpy(zero_copy_only=False) for c in ("t_start_ns", "t_end_ns", "label")}
            tpls.append(activities.time_per_label(cols))
        names = sorted(set(tpls[0]) | set(tpls[1]))

        def build_t():
            fig, ax = render.new_figure(7.0, 0.5 * len(names) + 1.2)
            ax = ax[0, 0]
            y = np.arange(len(names))
            for i, (s, tpl, colour) in enumerate(((a, tpls[0], "#1f77b4"), (b, tpls[1], "#ff7f0e"))):
                total = sum(v[1] for v in tpl.values()) or 1.0
                ax.barh(y + (i - 0.5) * 0.4, [100 * tpl.get(n, (0, 0.0))[1] / total for n in names], height=0.4,
                        color=colour, label=s.name)
            ax.set_yticks(y, names)
            ax.invert_yaxis()
            ax.set_xlabel("share of the recording (%)")
            ax.legend(loc="lower right")
            return fig
        blocks.append(Figure("fig-compare-activity-time", "Time per activity, both sessions", build_t,
                             f"{a.name} (blue) and {b.name} (orange), as shares of each session's windows."))
    return Section("compare", f"Comparison: {a.name} vs {b.name}", blocks)


def build_document(sessions, title=None, compare=False, pair=None):
    """The :class:`~headmon.report.document.Document` of the sessions: the summary first, then
    each session's sections one after the other, or (``compare``) two side by side; the
    appendix (recording, device, link, calibration) last. ``pair``: the two half laps to compare
    (``--compare-pair``), else the pair ``laps`` chooses."""
    from headmon.report import summary
    from headmon.report.document import Document, Section
    builders = _builders(pair)
    if compare and len(sessions) != 2:
        raise ValueError("compare shows exactly two sessions")
    per = [{name: fn(s) for name, fn in builders.items()} for s in sessions]
    if not any(sec is not None for secs in per for sec in secs.values()):
        from headmon.errors import InputError
        raise InputError("nothing to report for these inputs")
    head = [summary.section(sessions, compare)]
    if len(sessions) == 1:
        s = sessions[0]
        body = [sec for sec in per[0].values() if sec is not None]
        subtitle = f"Session {s.name}: " + ", ".join(s.kinds)
    elif not compare:
        body = []
        order = [n for n in builders if n not in APPENDIX] + list(APPENDIX)
        for name in order:
            for k, (s, secs) in enumerate(zip(sessions, per)):
                sec = secs[name]
                if sec is not None:
                    sec.title = f"{sec.title}: {s.name}"
                    sec.suffix = f"-{k + 1}"
                    sec.session = s.name
                    body.append(sec)
        # each session's sections together, the appendices together at the end
        body.sort(key=lambda sec: (sec.id in APPENDIX, 0 if sec.id in APPENDIX else
                                   [x.name for x in sessions].index(sec.session)))
        subtitle = f"{len(sessions)} sessions: " + "; ".join(f"{s.name} ({', '.join(s.kinds)})" for s in sessions)
    else:
        a, b = sessions
        body = [_compare_section(a, b)]
        for name in builders:
            sa, sb = per[0][name], per[1][name]
            if sa is None and sb is None:
                continue
            cols = [(x.name, sec.blocks if sec is not None else []) for x, sec in ((a, sa), (b, sb))]
            title_s = (sa or sb).title
            body.append(Section(name, title_s, [], columns=cols))
        subtitle = f"Sessions {a.name} and {b.name}, side by side"
    title = title or ("headmon report: " + " vs ".join(s.name for s in sessions))
    return Document(title=title, subtitle=subtitle, sections=head + body, inputs=_inputs_rows(sessions),
                    footer=_footer())


def sessions_from(inputs, compare=False, names=None):
    """Sessions from inputs.

    Without ``compare``: the inputs' sessions (:func:`~headmon.report.inputs.split_sessions`:
    usually one; several recordings passed together are shown one after the other). With
    ``compare``: two sessions, from two groups of inputs (lists) or two folders
    (``before/ after/``), or else from the inputs' provenance.
    """
    from headmon.errors import InputError
    from headmon.report.inputs import split_sessions
    if not compare:
        out = split_sessions([p for g in inputs for p in (g if isinstance(g, (list, tuple)) else [g])])
    elif all(isinstance(g, (list, tuple)) for g in inputs) or (len(inputs) == 2 and all(Path(p).is_dir()
                                                                                        for p in inputs)):
        groups = [g if isinstance(g, (list, tuple)) else [g] for g in inputs]
        if len(groups) != 2:
            raise InputError(f"--compare needs exactly two sessions (two folders such as before/ after/), got "
                             f"{len(groups)}")
        out = [gather(g) for g in groups]
    else:
        out = split_sessions(inputs)
        if len(out) != 2:
            raise InputError(f"--compare needs exactly two sessions; these inputs hold {len(out)} "
                             f"({', '.join(s.name for s in out)}); pass two folders such as before/ after/")
    if names:
        if len(names) != len(out):
            raise InputError(f"{len(names)} --name given for {len(out)} sessions ({', '.join(s.name for s in out)})")
        for s, n in zip(out, names):
            s.name = n
    if len(out) == 2 and out[0].name == out[1].name:
        out[0].name, out[1].name = f"{out[0].name} (A)", f"{out[1].name} (B)"
    return out


def build_html(inputs, compare=False, title=None, names=None, pair=None) -> str:
    """The report as an HTML string (see the module doc)."""
    from headmon.report.document import HtmlRenderer
    doc = build_document(sessions_from(inputs, compare, names), title, compare, pair)
    return HtmlRenderer().document(doc)


@dataclass(frozen=True)
class ReportResult:
    """What :func:`report_file` wrote."""

    output: str              # the HTML file
    pdf: str | None          # the PDF, or None
    sections: list           # the section ids, in order
    figures: list            # the figure ids, in order
    bytes: int               # size of the HTML

    def as_dict(self) -> dict:
        """The summary as the dict report_file returned before (its keys are the fields)."""
        return dataclasses.asdict(self)


def report_file(inputs, output, pdf=None, compare=False, title=None, names=None, pair=None) -> ReportResult:
    """Write ``output`` (HTML) and optionally ``pdf``, atomically; returns a :class:`ReportResult`.

    All or nothing: both temporary files are created first (an unwritable folder fails
    before any work), and both are renamed into place only when both were written.
    """
    from headmon.mcapio import atomic_outputs, refuse_overwrite
    from headmon.report.document import HtmlRenderer, write_pdf
    with atomic_outputs(output, pdf, suffixes=[".html", ".pdf"]) as (tmp, tmp_pdf):
        sessions = sessions_from(inputs, compare, names)
        read = [p for s in sessions for p in list(s.paths.values()) + [q for v in s.extra.values() for q in v]]
        for target in (output, pdf):
            if target is not None:
                refuse_overwrite(target, read)
        doc = build_document(sessions, title, compare, pair)
        r = HtmlRenderer()
        text = r.document(doc)
        Path(tmp).write_text(text, encoding="utf-8")
        if tmp_pdf is not None:
            write_pdf(doc, tmp_pdf)
    return ReportResult(output=str(output), pdf=str(pdf) if pdf else None, sections=[s.id for s in doc.sections],
                        figures=list(r.figure_ids), bytes=len(text.encode("utf-8")))
