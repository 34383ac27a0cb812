"""`headmon report` takes the tables the commands write as CSV: `laps -o laps.csv` of a
simulated skating session gives the same summary as laps.parquet, named on the command line or
found in a folder, and a laps CSV missing a column is one clear error naming the column."""
from __future__ import annotations

import csv
import re
import shutil

import pytest

import headmon.simulate as sim


@pytest.fixture(scope="module")
def skate(tmp_path_factory, run_main_ok):
    """fused.mcap of a simulated two-lap skating session, with laps.parquet and laps.csv of it."""
    d = tmp_path_factory.mktemp("skate")
    sim.write_session(sim.simulate("skate", seed=11, errors=False, laps=2), d / "sess")
    run_main_ok("-q", "ingest", d / "sess" / "sd", "-o", d / "raw.mcap")
    run_main_ok("-q", "fuse", d / "raw.mcap", "-o", d / "fused.mcap")
    for name in ("laps.parquet", "laps.csv"):
        run_main_ok("-q", "laps", d / "fused.mcap", "-o", d / name, "--no-speed-out")
    return d


def _summary(html: str) -> str:
    m = re.search(r'<section id="summary".*?</section>', html, re.S)
    assert m, "no summary section"
    return m.group(0)


def _report(run_main, out, *inputs):
    r = run_main("report", *inputs, "-o", out)
    assert r.code == 0, r.err
    return _summary(out.read_text())


def test_laps_csv_gives_the_summary_of_laps_parquet(skate, run_main, tmp_path):
    assert (skate / "laps.csv").read_text().startswith('"half_lap (')   # units in the header
    a = _report(run_main, tmp_path / "a.html", skate / "laps.parquet")
    b = _report(run_main, tmp_path / "b.html", skate / "laps.csv")
    assert 'id="summary-halflaps"' in a and "fastest" in a     # the half-lap table is there to compare
    assert a == b


def test_a_folder_holding_laps_csv_is_a_skating_session(skate, run_main, tmp_path):
    runs = {}
    for which in ("parquet", "csv"):
        d = tmp_path / which / "skate"             # one folder name: one session name in both reports
        d.mkdir(parents=True)
        for name in ("raw.mcap", "fused.mcap"):     # fused.mcap reads /imu from its raw.mcap
            shutil.copy(skate / name, d / name)
        shutil.copy(skate / f"laps.{which}", d / f"laps.{which}")
        runs[which] = _report(run_main, tmp_path / f"{which}.html", d)
    assert 'id="summary-halflaps"' in runs["csv"] and runs["csv"] == runs["parquet"]
    # the CSV exported beside its Parquet is the same table, not a second laps input
    shutil.copy(skate / "laps.csv", tmp_path / "parquet" / "skate" / "laps.csv")
    assert _report(run_main, tmp_path / "both.html", tmp_path / "parquet" / "skate") == runs["parquet"]


def test_a_laps_csv_missing_a_column_is_one_clear_error(skate, run_main, tmp_path):
    with open(skate / "laps.csv", newline="") as f:
        rows = list(csv.reader(f))
    k = next(i for i, c in enumerate(rows[0]) if c.startswith("speed_mps"))
    bad = tmp_path / "laps.csv"
    with open(bad, "w", newline="") as f:
        csv.writer(f).writerows([c for i, c in enumerate(row) if i != k] for row in rows)
    r = run_main("report", bad, "-o", tmp_path / "r.html")
    err = [x for x in r.err.splitlines() if x]
    assert r.code == 1 and len(err) == 1, r.err
    assert err[0].startswith(f"Error: {bad}: not a headmon stage output") and "has no speed_mps" in err[0]
    assert not (tmp_path / "r.html").exists()


def test_a_daily_table_missing_a_column_says_which(run_main, tmp_path):
    """A daily table (`stats --daily`) is a kind a report takes: one lacking valid_day is told so."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    bad = tmp_path / "daily.parquet"
    pq.write_table(pa.table({"date": ["2026-12-01"], "wear_h": [9.5]}), bad)
    r = run_main("report", bad, "-o", tmp_path / "r.html")
    err = [x for x in r.err.splitlines() if x]
    assert r.code == 1 and len(err) == 1, r.err
    assert err[0].startswith(f"Error: {bad}: not a headmon stage output that a report can show: a daily table needs "
                             "columns date, wear_h, valid_day and it has no valid_day")
    assert "stats, spectra or daily table" in err[0]
