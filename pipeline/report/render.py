"""Deterministic matplotlib figures for reports: fixed style, inline SVG, PDF pages, decimation.

Determinism (the same inputs give the same bytes):

- figures are plain :class:`matplotlib.figure.Figure` objects (no pyplot, no global state,
  no GUI backend), rendered inside an ``rc_context`` with a fixed style;
- SVG: ``svg.hashsalt`` is fixed (matplotlib otherwise salts clip-path ids with random
  numbers), text is drawn as paths with DejaVu Sans (ships with matplotlib, so no system
  font is looked up), ``metadata={"Date": None}``; element ids are prefixed with the
  figure's id so that several SVGs inlined in one HTML page never share an id;
- PDF: ``CreationDate`` is dropped unless ``SOURCE_DATE_EPOCH`` is set (matplotlib honours it).

Day-long recordings (8.64 M samples at 100 Hz) are never plotted point by point:
:class:`Envelope` reduces a stream, batch by batch, to the min, max and mean of each of a
fixed number of time bins, and the figures draw the min/max band with the mean line.
"""
from __future__ import annotations

import io
import re
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from headmon.errors import InputError

HASH_SALT = "headmon-report"

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

STYLE: dict[RcKeyType, Any] = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 10.0,
    "axes.labelsize": 9.0,
    "legend.fontsize": 8.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 0.9,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100.0,
    "savefig.dpi": 100.0,
    "svg.hashsalt": HASH_SALT,
    "svg.fonttype": "path",
    "svg.image_inline": True,
    "pdf.fonttype": 42,
    "path.simplify": True,
    "axes.formatter.useoffset": False,
    "image.cmap": "viridis",
}

# Fixed colours: axis x/y/z (or roll/pitch/yaw) and the activity classes.
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
CLASS_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                 "#7f7f7f", "#bcbd22", "#17becf")

MAX_POINTS = 20_000   # above this, draw an envelope instead of the samples
ENVELOPE_BINS = 800   # bins of a min/max envelope across the plot's width (~650 pt; 1500 doubled the bytes)


_FONT_PINNED = False


def pin_font():
    """Make "DejaVu Sans" resolve to matplotlib's own copy (mpl-data), never to a system
    DejaVu of another version (Debian's chromium pulls one in): the glyph outlines written
    into the SVG must not depend on the machine. Returns the font file used."""
    global _FONT_PINNED
    import matplotlib
    from matplotlib import font_manager as fm
    data = str(Path(matplotlib.get_data_path()) / "fonts" / "ttf")
    if not _FONT_PINNED:
        ours = [f for f in fm.fontManager.ttflist if f.fname.startswith(data)]
        if ours and fm.fontManager.ttflist[:len(ours)] != ours:
            # findfont keeps the first of equally good matches: put the bundled fonts first
            fm.fontManager.ttflist = ours + [f for f in fm.fontManager.ttflist if not f.fname.startswith(data)]
            fm.fontManager._findfont_cached.cache_clear() if hasattr(fm.fontManager, "_findfont_cached") else None
            fm._findfont_cached.cache_clear() if hasattr(fm, "_findfont_cached") else None
        _FONT_PINNED = True
    return fm.findfont(fm.FontProperties(family="DejaVu Sans"))


@contextmanager
def style():
    import matplotlib
    pin_font()
    with matplotlib.rc_context(STYLE):
        yield


def new_figure(width_in=9.0, height_in=3.2, nrows=1, ncols=1, **kw):
    """A detached Figure (no pyplot) and its axes, in the report style."""
    from matplotlib.figure import Figure
    with style():
        fig = Figure(figsize=(width_in, height_in), layout="constrained")
        axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


_ID_RE = re.compile(r'\bid="([^"]+)"')


def to_svg(fig, prefix: str) -> str:
    """The figure as an SVG element for inlining (no XML prolog), ids prefixed with ``prefix``."""
    buf = io.StringIO()
    with style():
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": "headmon"})
    text = buf.getvalue()
    start = text.find("<svg")
    text = text[start:]
    ids = sorted(set(_ID_RE.findall(text)), key=len, reverse=True)
    if ids:
        mapping = {i: f"{prefix}-{i}" for i in ids}
        pattern = re.compile(r'(\bid="|href="#|url\(#)(' + "|".join(re.escape(i) for i in ids) + r')(["\)])')
        text = pattern.sub(lambda m: m.group(1) + mapping[m.group(2)] + m.group(3), text)
    # coordinates to 0.01 pt (matplotlib writes 6 decimals, a third of the report's bytes)
    text = _COORD_ATTR_RE.sub(lambda m: m.group(1) + _COORD_RE.sub(_round2, m.group(2)) + '"', text)
    # the figure's own size attributes stay; CSS makes it responsive
    return text.strip()


_COORD_ATTR_RE = re.compile(r'(\s(?:d|x|y)=")([^"]*)"')   # path data and marker positions, not transforms
_COORD_RE = re.compile(r"-?\d+\.\d{3,}")


def _round2(m) -> str:
    t = f"{float(m.group(0)):.2f}".rstrip("0").rstrip(".")
    return "0" if t == "-0" else t


def to_pdf_page(pdf, fig):
    with style():
        pdf.savefig(fig)


def close(fig):
    fig.clear()


# ------------------------------------------------------------------------------- decimation
class Envelope:
    """Streamed min/max/mean of a (N,) or (N, k) signal in ``nbins`` equal time bins.

    t0_ns, t1_ns: the time range the bins cover (e.g. ``StageFile.time_range``). Feed sorted
    batches with :meth:`add`; memory is O(nbins * k), whatever the recording's length.
    """

    def __init__(self, t0_ns: int, t1_ns: int, nbins: int = ENVELOPE_BINS, k: int = 1):
        self.t0 = int(t0_ns)
        self.span = max(1, int(t1_ns) - int(t0_ns) + 1)
        self.nbins = int(nbins)
        self.k = k
        self.lo = np.full((self.nbins, k), np.inf)
        self.hi = np.full((self.nbins, k), -np.inf)
        self.sum = np.zeros((self.nbins, k))
        self.n = np.zeros(self.nbins, np.int64)

    def add(self, t_ns, y):
        t_ns = np.asarray(t_ns, np.int64)
        if t_ns.size == 0:
            return
        y = np.asarray(y, float).reshape(len(t_ns), -1)
        b = ((t_ns - self.t0).astype(np.float64) * (self.nbins / self.span)).astype(np.int64)
        b = np.clip(b, 0, self.nbins - 1)
        if np.any(np.diff(b) < 0):
            o = np.argsort(b, kind="stable")
            b, y = b[o], y[o]
        starts = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        bins = b[starts]
        ok = np.isfinite(y).all(axis=1)
        if not ok.all():
            y = np.where(ok[:, None], y, 0.0)
            lo_src = np.where(ok[:, None], y, np.inf)
            hi_src = np.where(ok[:, None], y, -np.inf)
        else:
            lo_src = hi_src = y
        self.lo[bins] = np.minimum(self.lo[bins], np.minimum.reduceat(lo_src, starts, axis=0))
        self.hi[bins] = np.maximum(self.hi[bins], np.maximum.reduceat(hi_src, starts, axis=0))
        self.sum[bins] += np.add.reduceat(y, starts, axis=0)
        self.n[bins] += np.add.reduceat(ok.astype(np.int64), starts)

    def result(self):
        """(t_ns of bin centres, lo, hi, mean) of the non-empty bins."""
        m = self.n > 0
        centres = self.t0 + (np.arange(self.nbins) + 0.5) * (self.span / self.nbins)
        mean = self.sum[m] / self.n[m][:, None]
        return centres[m].astype(np.int64), self.lo[m], self.hi[m], mean


def envelope(t_ns, y, nbins: int = ENVELOPE_BINS):
    """Min/max/mean envelope of arrays already in memory (see :class:`Envelope`)."""
    t_ns = np.asarray(t_ns, np.int64)
    e = Envelope(t_ns[0], t_ns[-1], nbins, np.asarray(y).reshape(len(t_ns), -1).shape[1])
    e.add(t_ns, y)
    return e.result()


class Series:
    """A signal for plotting: the samples when few, else an envelope.

    ``t`` is in seconds from the report's time origin. Either ``y`` (N, k) holds the
    samples, or ``lo``/``hi``/``mean`` (B, k) an envelope of B bins.
    """

    def __init__(self, t, y=None, lo=None, hi=None, mean=None, n_samples=None):
        self.t = np.asarray(t, float)
        self.y = None if y is None else np.asarray(y, float).reshape(len(self.t), -1)
        self.lo, self.hi, self.mean = lo, hi, mean
        self.n_samples = n_samples if n_samples is not None else len(self.t)

    @property
    def decimated(self) -> bool:
        return self.y is None

    def column(self, j):
        return Series(self.t, None if self.y is None else self.y[:, j],
                      None if self.lo is None else self.lo[:, [j]], None if self.hi is None else self.hi[:, [j]],
                      None if self.mean is None else self.mean[:, [j]], self.n_samples)

    def plot(self, ax, j=0, color=None, label=None, scale=1.0, linestyle="-"):
        if self.y is not None:
            ax.plot(self.t, self.y[:, j] * scale, color=color, label=label, linestyle=linestyle)
        else:
            if linestyle == "-":   # the band of the first series only; others as mean lines
                ax.fill_between(self.t, self.lo[:, j] * scale, self.hi[:, j] * scale, color=color, alpha=0.35,
                                linewidth=0, step="mid")
            ax.plot(self.t, self.mean[:, j] * scale, color=color, label=label, linewidth=0.6, linestyle=linestyle)


def stream_series(stagefile, topic, field, t0_ns, fn=None, max_points=MAX_POINTS, nbins=ENVELOPE_BINS,
                  batch_size=1_000_000):
    """A :class:`Series` of ``topic``'s ``field`` (after ``fn``), streamed in batches.

    A topic of at most ``max_points`` messages is kept as samples; a longer one becomes an
    envelope without ever holding more than one batch in memory.
    """
    n = stagefile.topics.get(topic, ("", 0))[1]
    if n == 0:
        return None
    if n <= max_points:
        d = stagefile.read(topic)
        y = d[field] if fn is None else fn(d)
        return Series((d["log_time"] - t0_ns) / 1e9, y, n_samples=len(d["log_time"]))
    tr = stagefile.time_range
    env = None
    for d in stagefile.iter_batches(topic, batch_size=batch_size):
        y = np.asarray(d[field] if fn is None else fn(d), float)
        y = y.reshape(len(d["log_time"]), -1)
        if env is None:
            env = Envelope(tr[0], tr[1], nbins, y.shape[1])
        env.add(d["log_time"], y)
    if env is None:
        raise no_messages(stagefile, topic, n)
    tc, lo, hi, mean = env.result()
    return Series((tc - t0_ns) / 1e9, lo=lo, hi=hi, mean=mean, n_samples=n)


def no_messages(stagefile, topic: str, n: int) -> InputError:
    """The error of a topic whose summary counts ``n`` messages but whose chunks yield none."""
    return InputError(f"{stagefile.path}: {topic}: the summary counts {n:,} messages but the file's chunks hold "
                      "none of them (file truncated or corrupt)")


def time_axis(seconds_span: float):
    """(divisor, unit label) for a time axis spanning ``seconds_span`` seconds."""
    if seconds_span > 3 * 3600:
        return 3600.0, "h"
    if seconds_span > 600:
        return 60.0, "min"
    return 1.0, "s"
