"""`headmon report` on the command line."""
from __future__ import annotations

import re

from click.testing import CliRunner

from headmon.cli.main import cli, main


def test_cli_report_and_pdf(skate_dir, tmp_path):
    out = tmp_path / "r.html"
    r = CliRunner().invoke(cli, ["report", str(skate_dir / "laps.parquet"), str(skate_dir / "speed.mcap"),
                                 "-o", str(out), "--pdf"])
    assert r.exit_code == 0, r.output
    assert "2 figures, sections summary, skating" in r.output
    assert out.exists() and (tmp_path / "r.pdf").read_bytes()[:5] == b"%PDF-"
    import os
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask   # a file to share, not mkstemp's 0600


def test_cli_compare_files_grouped_by_folder(skate_dir, skate_dir_b, tmp_path):
    out = tmp_path / "c.html"
    r = CliRunner().invoke(cli, ["report", "--compare", str(skate_dir / "laps.parquet"), str(skate_dir / "fused.mcap"),
                                 str(skate_dir_b / "laps.parquet"), str(skate_dir_b / "fused.mcap"),
                                 "-o", str(out), "--name", "before", "--name", "after"])
    assert r.exit_code == 0, r.output
    html = out.read_text()
    assert 'data-session="before"' in html and 'data-session="after"' in html
    assert "fig-fast-slow-a" in html and "fig-fast-slow-b" in html


def test_cli_error_is_one_line(tmp_path, capsys):
    junk = tmp_path / "x.parquet"
    junk.write_bytes(b"PAR1 nonsense")
    try:
        main(["report", str(junk), "-o", str(tmp_path / "r.html")])
    except SystemExit as e:
        assert e.code == 1
    err = capsys.readouterr().err
    assert re.match(r"Error: .*x\.parquet: not a readable Parquet file", err)
    assert not (tmp_path / "r.html").exists()


def test_cli_help():
    r = CliRunner().invoke(cli, ["report", "--help"])
    assert r.exit_code == 0 and "INPUT... -> report.html" in r.output and "Example:" in r.output
