"""What a person reads in the report: one duration style, commands as code, figures not
heavier than the screen needs (issue 28)."""
from headmon.report import util


def test_durations_have_one_style_under_and_over_a_minute():
    assert util.duration(48) == "48.0 s"
    assert util.duration(294) == "4 min 54.0 s"
    assert util.duration(3723.5) == "1 h 02 min 03.5 s"


def test_backquoted_commands_are_code_not_raw_backquotes():
    from headmon.report.document import prose
    h = prose("the pair `headmon laps` compares; a < b")
    assert h == "the pair <code>headmon laps</code> compares; a &lt; b"
    assert "`" not in prose("run `headmon fuse` then `headmon laps`")


def test_svg_coordinates_are_rounded_to_a_hundredth_of_a_point():
    """matplotlib writes 6 decimals per coordinate; 0.01 pt is finer than any screen. Path data
    and marker positions are rounded, glyph transforms (scale(...)) are left as written."""
    import re

    import numpy as np

    from headmon.report import render
    fig, ax = render.new_figure(6.0, 3.0)
    ax = ax[0, 0]
    t = np.linspace(0, 1, 500)
    ax.plot(t, np.sin(7 * t) / 3.0)
    ax.scatter(t[::50], t[::50] / 3.0)
    ax.set_title("a title")
    svg = render.to_svg(fig, "fig-t")
    render.close(fig)
    coords = re.findall(r'\s(?:d|x|y)="([^"]*)"', svg)
    assert coords and not any(re.search(r"\d\.\d{3}", c) for c in coords)
