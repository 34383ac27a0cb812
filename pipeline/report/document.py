"""The report document: sections of figures, tables and notes; rendered to HTML or PDF.

A section builder returns a :class:`Section` whose blocks are

- :class:`Figure`: an ``id`` (``fig-...``; the HTML ``<figure>`` carries it as ``id`` and
  ``data-figure``, plus ``data-thesis`` with the thesis figure it rebuilds), a title, a
  caption and a ``build`` function returning a matplotlib Figure, called once per output;
- :class:`Table`: an ``id`` (``tab-...``), a title, column names and rows of strings;
- :class:`Note`: a paragraph of plain text (escaped on output).

The HTML is one self-contained file: inline CSS, inline SVG, no script, no external
resource (a Content-Security-Policy forbids any), so it opens offline and prints as is.
"""
from __future__ import annotations

import html as _html
import re
from dataclasses import dataclass, field
from typing import Callable, Union

from headmon.report import render


@dataclass
class Figure:
    id: str
    title: str
    build: Callable
    caption: str = ""
    thesis: str = ""        # e.g. "5.10"


@dataclass
class Table:
    id: str
    title: str
    columns: list
    rows: list
    caption: str = ""
    max_rows: int = 200     # the HTML shows at most this many rows (the rest is counted)


@dataclass
class Note:
    text: str
    kind: str = "note"      # "note" | "warning"


Block = Union[Figure, Table, Note]   # what a section holds, in order


@dataclass
class Section:
    id: str                 # summary | motion | skating | activities | stats | compare | recording
    title: str
    blocks: list[Block] = field(default_factory=list)
    columns: list[tuple[str, list[Block]]] | None = None   # side by side: [(label, [blocks]), ...] (--compare)
    suffix: str = ""        # appended to the section's and its blocks' ids (several sessions in one report)
    session: str = ""       # the session it shows, when the report holds several
    anchor: str = ""        # the HTML id when not sec-<id><suffix> (the summary is id="summary")

    @property
    def html_id(self) -> str:
        return self.anchor or f"sec-{self.id}{self.suffix}"


@dataclass
class Document:
    title: str
    subtitle: str
    sections: list
    inputs: list            # rows for the inputs table: (session, kind, path, size, sha256)
    footer: str


def esc(s) -> str:
    return _html.escape(str(s), quote=True)


_BACKQUOTED = re.compile(r"`([^`\n]+)`")


def prose(s) -> str:
    """Escaped text of a caption or note, its `backquoted` commands set as <code>."""
    return _BACKQUOTED.sub(r"<code>\1</code>", esc(s))


CSS = """
:root{--fg:#222;--muted:#666;--line:#ddd;--accent:#1f77b4}
*{box-sizing:border-box}
code{font-family:"DejaVu Sans Mono",monospace;font-size:.92em}
body{font-family:"DejaVu Sans",Verdana,Arial,sans-serif;color:var(--fg);margin:0;padding:1.5em 2em;
 max-width:1400px;font-size:14px;line-height:1.4;background:#fff}
h1{font-size:1.6em;margin:0 0 .2em}
h2{font-size:1.3em;border-bottom:2px solid var(--accent);padding-bottom:.15em;margin-top:1.8em}
h3{font-size:1.05em;margin:1.2em 0 .4em}
.subtitle{color:var(--muted);margin:0 0 1em}
nav ul{list-style:none;padding:0;margin:.5em 0;display:flex;gap:1.2em;flex-wrap:wrap}
nav a{color:var(--accent);text-decoration:none}
figure{margin:1em 0 1.5em;break-inside:avoid;page-break-inside:avoid}
figure svg{width:100%;max-width:1000px;height:auto;display:block}
figcaption{color:var(--muted);font-size:.9em;margin-top:.3em}
figcaption b{color:var(--fg)}
table{border-collapse:collapse;margin:.4em 0 1.2em;font-size:.9em;break-inside:auto}
th,td{border:1px solid var(--line);padding:.2em .55em;text-align:right;vertical-align:top}
th{background:#f4f4f4;text-align:left}
td.t,th.t{text-align:left}
.tablewrap{max-width:100%;overflow-x:auto}
.note{color:var(--muted);font-size:.92em}
p.session{font-weight:bold;color:var(--accent);font-size:1.05em;margin:1.2em 0 .3em}
#summary h3{margin-top:.8em}
.warning{color:#8a4b00;background:#fff4e0;border-left:3px solid #e69500;padding:.3em .6em}
.cols{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:1.5em}
.cols>div{min-width:0}
.cols h3.session{margin-top:.4em;color:var(--accent)}
footer{margin-top:3em;color:var(--muted);font-size:.85em;border-top:1px solid var(--line);padding-top:.5em}
@media print{body{padding:0;max-width:none}nav{display:none}h2{break-before:auto}}
"""


def share_limits(figs):
    """Give figures of the same kind (side by side, --compare) common y limits per axes and
    common colour limits, so that the two sessions are read on one scale."""
    figs = [f for f in figs if f is not None]
    if len(figs) < 2:
        return
    axes = [[ax for ax in f.axes if not hasattr(ax, "_colorbar")] for f in figs]
    if len({len(a) for a in axes}) != 1:
        return
    for group in zip(*axes):
        if any(ax.get_yscale() != "linear" for ax in group):
            continue
        lims = [ax.get_ylim() for ax in group]
        lo, hi = min(min(l) for l in lims), max(max(l) for l in lims)
        inverted = lims[0][0] > lims[0][1]
        for ax in group:
            ax.set_ylim((hi, lo) if inverted else (lo, hi))
    # colour scales (the track map): one norm for both
    mappables = [[c for ax in a for c in ax.collections if c.get_array() is not None] for a in axes]
    if all(len(m) == 1 for m in mappables):
        clims = [m[0].get_clim() for m in mappables]
        lo, hi = min(c[0] for c in clims), max(c[1] for c in clims)
        for m in mappables:
            m[0].set_clim(lo, hi)


class HtmlRenderer:
    def __init__(self):
        self.figure_ids: list[str] = []
        self._prebuilt: dict = {}

    def figure(self, b: Figure, suffix="") -> str:
        fid = b.id + suffix
        fig = self._prebuilt.pop(fid, None) or b.build()
        try:
            svg = render.to_svg(fig, fid)
        finally:
            render.close(fig)
        self.figure_ids.append(fid)
        thesis = f' data-thesis="{esc(b.thesis)}"' if b.thesis else ""
        label = f"Figure {esc(b.thesis)} (thesis). " if b.thesis else ""
        return (f'<figure id="{esc(fid)}" data-figure="{esc(b.id)}"{thesis}>\n{svg}\n'
                f'<figcaption><b>{esc(b.title)}.</b> {label}{prose(b.caption)}</figcaption>\n</figure>')

    @staticmethod
    def table(b: Table, suffix="") -> str:
        out = [f'<h3>{esc(b.title)}</h3>'] if b.title else []
        out.append(f'<div class="tablewrap"><table id="{esc(b.id + suffix)}" data-table="{esc(b.id)}">')
        out.append("<thead><tr>" + "".join(f'<th class="t">{esc(c)}</th>' if i == 0 else f"<th>{esc(c)}</th>"
                                           for i, c in enumerate(b.columns)) + "</tr></thead><tbody>")
        for row in b.rows[:b.max_rows]:
            out.append("<tr>" + "".join(f'<td class="t">{esc(v)}</td>' if (i == 0 or not _numeric(v))
                                        else f"<td>{esc(v)}</td>" for i, v in enumerate(row)) + "</tr>")
        out.append("</tbody></table></div>")
        if len(b.rows) > b.max_rows:
            out.append(f'<p class="note">{len(b.rows) - b.max_rows} more rows not shown '
                       f'({len(b.rows)} in all).</p>')
        if b.caption:
            out.append(f'<p class="note">{prose(b.caption)}</p>')
        return "\n".join(out)

    def block(self, b, suffix="") -> str:
        if isinstance(b, Figure):
            return self.figure(b, suffix)
        if isinstance(b, Table):
            return self.table(b, suffix)
        if isinstance(b, Note):
            return f'<p class="{esc(b.kind)}">{prose(b.text)}</p>'
        raise TypeError(type(b))

    def section(self, s: Section) -> str:
        sess = f' data-session="{esc(s.session)}"' if s.session else ""
        out = [f'<section id="{esc(s.html_id)}" data-section="{esc(s.id)}"{sess}>',
               f"<h2>{esc(s.title)}</h2>"]
        out += [self.block(b, s.suffix) for b in s.blocks]
        if s.columns:
            out.append('<div class="cols">')
            sfxs = [f"-{'ab'[i]}" if len(s.columns) == 2 else f"-{i}" for i in range(len(s.columns))]
            self._prebuilt.update(prebuild_shared(s.columns, sfxs, s.suffix))
            for i, (label, blocks) in enumerate(s.columns):
                sfx = sfxs[i]
                out.append(f'<div data-session="{esc(label)}"><h3 class="session">{esc(label)}</h3>')
                out += [self.block(b, sfx) for b in blocks]
                out.append("</div>")
            out.append("</div>")
        out.append("</section>")
        return "\n".join(out)

    def document(self, d: Document) -> str:
        body = [self.section(s) for s in d.sections]
        nav = "".join(f'<li><a href="#{esc(s.html_id)}">{esc(s.title)}</a></li>' for s in d.sections)
        inputs = Table("tab-inputs", "", ["session", "kind", "file", "bytes", "sha256"], d.inputs, max_rows=1000)
        return "\n".join([
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; style-src \'unsafe-inline\'; '
            'img-src data:">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            '<meta name="generator" content="headmon report">',
            '<link rel="icon" href="data:,">',
            f"<title>{esc(d.title)}</title>",
            f"<style>{CSS}</style>",
            "</head>",
            "<body>",
            f"<header><h1>{esc(d.title)}</h1><p class=\"subtitle\">{esc(d.subtitle)}</p>",
            f"<nav><ul>{nav}</ul></nav></header>",
            "<main>",
            *body,
            '<section id="sec-inputs" data-section="inputs"><h2>Inputs</h2>',
            HtmlRenderer.table(inputs),
            "</section>",
            "</main>",
            f"<footer>{esc(d.footer)}</footer>",
            "</body>",
            "</html>",
            "",
        ])


def prebuild_shared(columns, suffixes, extra=""):
    """Build the figures that appear in every column and share their limits: {id+suffix: Figure}."""
    ids = [[b.id for b in blocks if isinstance(b, Figure)] for _label, blocks in columns]
    common = set(ids[0]).intersection(*ids[1:]) if ids else set()
    out = {}
    for fid in sorted(common):
        figs = []
        for (_label, blocks), sfx in zip(columns, suffixes):
            b = next(x for x in blocks if isinstance(x, Figure) and x.id == fid)
            f = b.build()
            out[fid + sfx + extra] = f
            figs.append(f)
        share_limits(figs)
    return out


def _numeric(v) -> bool:
    s = str(v).strip().replace(",", "").replace("%", "").replace("\u2212", "-")
    if not s:
        return True
    try:
        float(s.split(" ")[0])
        return True
    except ValueError:
        return False


# ----------------------------------------------------------------------------------------- PDF
def write_pdf(d: Document, path):
    """The same report as a PDF: page 1 is the summary (title, then the summary section's
    notes and tables, as many rows as fit; a table cut short follows in full), then every
    figure and table as pages.

    Deterministic: no CreationDate unless SOURCE_DATE_EPOCH is set (matplotlib then uses it).
    """
    import os
    from matplotlib.backends.backend_pdf import PdfPages

    from headmon.mcapio import atomic_path

    meta: dict[str, str | None] = {"Title": d.title, "Subject": d.subtitle, "Creator": "headmon report",
                                   "Producer": "headmon report"}
    if not os.environ.get("SOURCE_DATE_EPOCH"):
        meta["CreationDate"] = None
    first = d.sections[0] if d.sections and d.sections[0].id == "summary" else None
    with atomic_path(path, suffix=".pdf") as tmp, render.style():
        with PdfPages(tmp, metadata=meta) as pdf:
            page, shown = summary_page(d, first)
            render.to_pdf_page(pdf, page)
            for s in d.sections:
                items: list[tuple[str | None, str, Block]] = [(None, "", b) for b in s.blocks]
                prebuilt = {}
                if s.columns:
                    sfxs = [f"-{i}" for i in range(len(s.columns))]
                    prebuilt = prebuild_shared(s.columns, sfxs)
                    for (label, blocks), sfx in zip(s.columns, sfxs):
                        items += [(label, sfx, b) for b in blocks]
                notes = []
                for label, sfx, b in items:
                    if s is first and id(b) in shown:
                        continue          # already on page 1
                    head = f"{s.title}" + (f" — {label}" if label else "")
                    if isinstance(b, Figure):
                        fig = prebuilt.pop(b.id + sfx, None) or b.build()
                        try:
                            fig.suptitle(f"{head}: {b.title}" + (f" (thesis Figure {b.thesis})" if b.thesis else ""),
                                         fontsize=10)
                            render.to_pdf_page(pdf, fig)
                        finally:
                            render.close(fig)
                    elif isinstance(b, Table):
                        for pg in _table_pages(f"{head}: {b.title or b.id}", b):
                            render.to_pdf_page(pdf, pg)
                    elif isinstance(b, Note):
                        notes.append(b.text)
                if notes:
                    render.to_pdf_page(pdf, _text_page(f"{s.title}: notes", notes))
            inputs = Table("tab-inputs", "Inputs", ["session", "kind", "file", "bytes", "sha256"], d.inputs)
            for pg in _table_pages("Inputs", inputs):
                render.to_pdf_page(pdf, pg)


def summary_page(d: Document, summary: Section | None):
    """Page 1 of the PDF: the title and the summary's notes and tables (A4 portrait).

    Returns (figure, ids of the notes and tables shown whole), so that only what did not fit
    (or was cut short) is printed after it."""
    import textwrap
    fig, ax = render.new_figure(8.27, 11.69)
    ax = ax[0, 0]
    ax.axis("off")
    y = 1.0
    ax.text(0.0, y, d.title, fontsize=14, va="top", ha="left", transform=ax.transAxes, weight="bold")
    y -= 0.03
    contents = "Contents: " + ", ".join(s.title for s in d.sections)
    text = "\n".join(textwrap.wrap(d.subtitle, 110) + textwrap.wrap(contents, 110))
    ax.text(0.0, y, text, fontsize=7.5, va="top", ha="left", transform=ax.transAxes, color="#555555")
    y -= 0.014 * (text.count("\n") + 1) + 0.015
    shown: set[int] = set()   # id() of the blocks shown whole
    if summary is None:
        return fig, shown
    items: list[tuple[str | None, Block]] = [(None, b) for b in summary.blocks]
    for col_label, blocks in summary.columns or []:
        items += [(col_label, b) for b in blocks]
    row_h = 0.0165
    last_label: str | None = None
    for label, b in items:
        if y < 0.06:
            break
        if label and label != last_label:
            ax.text(0.0, y, label, fontsize=10, va="top", ha="left", transform=ax.transAxes, weight="bold",
                    color="#1f77b4")
            y -= 0.022
            last_label = label
        if isinstance(b, Note):
            lines = textwrap.wrap(b.text, 115)
            ax.text(0.0, y, "\n".join(lines), fontsize=8, va="top", ha="left", transform=ax.transAxes,
                    weight="bold" if b.kind == "session" else "normal")
            y -= 0.0135 * len(lines) + 0.008
            shown.add(id(b))
        elif isinstance(b, Table):
            fit = max(0, int((y - 0.02 - 0.05) / row_h) - 1)
            if fit < min(3, len(b.rows)):
                break             # no room for a useful part of it: it follows on its own pages
            ax.text(0.0, y, b.title or b.id, fontsize=9.5, va="top", ha="left", transform=ax.transAxes,
                    weight="bold")
            y -= 0.02
            rows = [[_clip(v, 34) for v in r] for r in b.rows[:fit]]
            h = row_h * (len(rows) + 1)
            heads = [str(c) for c in b.columns]
            # columns as wide as their text (a header may wrap onto two lines)
            chars = [max([len(r[j]) for r in rows] + [min(len(heads[j]), 14), 3]) for j in range(len(heads))]
            width = min(1.0, sum(chars) * 0.0125)
            heads = ["\n".join(textwrap.wrap(c, max(chars[j], 6))[:2]) for j, c in enumerate(heads)]
            tab = ax.table(cellText=rows, colLabels=heads, cellLoc="right", colWidths=[c / sum(chars) for c in chars],
                           bbox=[0.0, y - h, width, h])
            tab.auto_set_font_size(False)
            tab.set_fontsize(6.5)
            for (r, c), cell in tab.get_celld().items():
                cell.set_linewidth(0.3)
                if r == 0:
                    cell.get_text().set_horizontalalignment("left" if c == 0 else "center")
                elif c == 0 or not _numeric(cell.get_text().get_text()):
                    cell.get_text().set_horizontalalignment("left")
                if r == 0:
                    cell.set_facecolor("#f0f0f0")
            y -= h + 0.012
            if len(rows) < len(b.rows):
                ax.text(0.0, y, f"First {len(rows)} of {len(b.rows)} rows; the whole table follows.", fontsize=7,
                        va="top", ha="left", transform=ax.transAxes, color="#555555")
                y -= 0.016
            else:
                shown.add(id(b))
    return fig, shown


def _text_page(title, lines):
    import textwrap
    fig, ax = render.new_figure(8.27, 11.69)
    ax = ax[0, 0]
    ax.axis("off")
    wrapped = []
    for ln in lines:
        wrapped += textwrap.wrap(str(ln), 95) or [""]
    ax.text(0.0, 1.0, title, fontsize=14, va="top", ha="left", transform=ax.transAxes, weight="bold")
    ax.text(0.0, 0.95, "\n".join(wrapped[:70]), fontsize=8.5, va="top", ha="left", transform=ax.transAxes)
    return fig


def _table_pages(title, t: Table, rows_per_page=40, cols_per_page=9):
    """Pages of a table; a wide one is split into column groups (the first column repeated)."""
    rows = [[str(v) for v in r] for r in t.rows] or [["(no rows)"] + [""] * (len(t.columns) - 1)]
    cols = [str(c) for c in t.columns]
    groups = [list(range(len(cols)))] if len(cols) <= cols_per_page else \
        [[0] + list(range(j, min(len(cols), j + cols_per_page - 1))) for j in range(1, len(cols), cols_per_page - 1)]
    for gi, g in enumerate(groups):
        for start in range(0, len(rows), rows_per_page):
            chunk = rows[start:start + rows_per_page]
            fig, ax = render.new_figure(11.69, 8.27)
            ax = ax[0, 0]
            ax.axis("off")
            suffix = f" (rows {start + 1}-{start + len(chunk)} of {len(rows)})" if len(rows) > rows_per_page else ""
            if len(groups) > 1:
                suffix += f" (columns, part {gi + 1} of {len(groups)})"
            ax.set_title(title + suffix, loc="left")
            tab = ax.table(cellText=[[_clip(r[j]) for j in g] for r in chunk], colLabels=[_clip(cols[j]) for j in g],
                           loc="upper left", cellLoc="right")
            tab.auto_set_font_size(False)
            tab.set_fontsize(7)
            tab.scale(1, 1.15)
            yield fig


def _clip(s, n=40):
    s = str(s)
    return s if len(s) <= n else s[:n - 1] + "…"
