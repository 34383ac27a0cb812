"""A report on real data: the x-io 9-axis recording (tests/data/xio, PROVENANCE.md) ingested
from CSV and fused by the real stages."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from headmon.cli.main import cli

XIO = Path(__file__).resolve().parents[1] / "data" / "xio" / "sensor_data.csv"


def run(*args):
    r = CliRunner().invoke(cli, ["-q", *map(str, args)])
    assert r.exit_code == 0, (args, r.output, r.exception)
    return r


def test_report_on_xio_recording(tmp_path):
    for stage in ("ingest", "fuse"):
        if CliRunner().invoke(cli, [stage, "--help"]).exit_code != 0:
            pytest.skip(f"`headmon {stage}` is not installed in this checkout")
    run("ingest", XIO, "-o", tmp_path / "raw.mcap", "--start-time", "2026-12-12T10:00:00Z")
    run("fuse", tmp_path / "raw.mcap", "-o", tmp_path / "fused.mcap")
    run("report", tmp_path, "-o", tmp_path / "report.html")
    html = (tmp_path / "report.html").read_text()
    figs = set(re.findall(r'<figure id="([^"]+)"', html))
    assert figs == {"fig-coverage", "fig-accel", "fig-gyro", "fig-orientation", "fig-orientation-zoom"}
    # 13,514 rows, about 135 s (PROVENANCE.md)
    assert "<td>13,514</td>" in html
    m = re.search(r"<td[^>]*>duration</td><td[^>]*>2 min (\d\d\.\d) s</td>", html)
    assert m and 14.0 <= float(m.group(1)) <= 16.0, re.findall(r"duration</td><td[^>]*>[^<]*", html)
    assert "2026-12-12 10:00:00.000 UTC" in html
    # the gap statements agree: ingest counted time gaps in the CSV's time column, and the report
    # says that kind of gap (a CSV has no sample counter), never "0 gaps" beside them
    import html as h
    text = h.unescape(html)
    n = int(re.search(r"time_gaps</td><td[^>]*>(\d+)<", text).group(1))
    missing = int(re.search(r"time_gap_estimated_missing_samples</td><td[^>]*>(\d+)<", text).group(1))
    assert n > 0
    assert f"{n} gaps longer than 1.5 sample periods, about {missing} samples missing" in text
    assert "cannot show lost samples: a CSV's sample index is its row number" in text
    assert re.search(rf'<td class="t">gap</td><td>{n}</td><td class="t">from the time column', text)
    assert not re.search(r"\b0 gaps", text)
