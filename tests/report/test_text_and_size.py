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
