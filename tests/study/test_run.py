"""`headmon study run` on Snakemake, locally: a damaged recording named and not stopping the
others, the hive-partitioned dataset DuckDB reads, reruns that redo only what changed,
`query` and a deterministic `report`."""
from __future__ import annotations

import csv

import duckdb
import pyarrow.parquet as pq
import pytest

pytestmark = pytest.mark.slow
GOOD = {("P01", "s1"), ("P01", "s2"), ("K01", "s1")}


def test_study_local_run_rerun_query_report(study, tmp_path, headmon, files_of):
    out = tmp_path / "out"
    r = headmon("study", "run", study, "-o", out, "--cores", "2")
    # the damaged recording fails, is named (step and error) and the exit code says so ...
    assert r.returncode == 1, r.stderr
    assert r.stdout == ""
    # not a terminal: nothing but the failure lines, the closing line and the error (no snakemake progress)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 3 and lines[0].startswith("failed: P09/s1 at ingest: ") and "no headmon SD logs" in lines[0]
    assert lines[1].startswith("study: 4 recordings: ") and lines[1].count(" failed") == 1, lines[1]
    fails = list(csv.DictReader(open(out / "failures.csv")))
    assert [(f["recording"], f["step"]) for f in fails] == [("P09/s1", "ingest")]
    assert "HMLOG" in fails[0]["error"] and (out / fails[0]["log"]).is_file()
    # ... and the others went through every stage
    for s, x in GOOD:
        d = out / "recordings" / s / x
        assert (d / "fused.mcap").is_file() and (d / "report.html").is_file()
    assert (out / "recordings/K01/s1/laps.parquet").is_file()
    assert not (out / "recordings/K01/s1/activities.parquet").exists()

    # the dataset: one glob reads every recording's partition, ids in every row, long format
    t = duckdb.sql(f"SELECT * FROM read_parquet('{out}/tables/activities/**/*.parquet', hive_partitioning=true)")
    cols = t.columns
    assert {"subject", "session", "condition", "recording", "label", "duration_s"} <= set(cols)
    assert not [c for c in cols if c.startswith(("loglik_", "posterior_"))]
    rows = duckdb.sql(f"SELECT DISTINCT subject, session, condition, recording FROM read_parquet("
                      f"'{out}/tables/activities/**/*.parquet', hive_partitioning=true) ORDER BY ALL").fetchall()
    assert rows == [("P01", "s1", "pre", "P01/s1"), ("P01", "s2", "post", "P01/s2")]
    n_windows = pq.read_table(out / "recordings/P01/s1/activities.parquet").num_rows
    part = pq.read_table(out / "tables/activities/subject=P01/session=s1/part-0.parquet")
    assert part.num_rows == n_windows > 0
    recs = duckdb.sql(f"SELECT recording, status, failed_step, duration_s FROM read_parquet("
                      f"'{out}/tables/recordings/**/*.parquet', hive_partitioning=true) ORDER BY 1").fetchall()
    # (the simulated recordings warn, about their units or their fusion: "warning", not "ok")
    assert [(a, b if b != "warning" else "ok", c) for a, b, c, _ in recs] == [
        ("K01/s1", "ok", ""), ("P01/s1", "ok", ""), ("P01/s2", "ok", ""), ("P09/s1", "failed", "ingest")]
    assert 25 < recs[1][3] < 35  # the 30 s simulated session
    laps = duckdb.sql(f"SELECT count(*), min(subject) FROM read_parquet('{out}/tables/laps/**/*.parquet')").fetchall()[0]
    assert laps[0] == pq.read_table(out / "recordings/K01/s1/laps.parquet").num_rows > 0 and laps[1] == "K01"

    # a rerun with nothing changed rewrites nothing
    before = files_of(out)
    r2 = headmon("study", "run", study, "-o", out, "--cores", "2")
    assert r2.returncode == 1
    assert files_of(out) == before

    # query: the views, as a table and as CSV
    q = headmon("study", "query", out, "SELECT recording, status FROM recordings ORDER BY 1", "-f", "csv")
    assert q.returncode == 0, q.stderr
    assert [ln.replace(",warning", ",ok") for ln in q.stdout.splitlines()] == [
        "recording,status", "K01/s1,ok", "P01/s1,ok", "P01/s2,ok", "P09/s1,failed"]
    # CSV floats exact (the table view rounds for a person)
    q = headmon("study", "query", out, "SELECT 1.0 / 3 AS third, pi() AS p", "-f", "csv")
    assert q.returncode == 0 and q.stdout.splitlines()[1] == f"{1 / 3!r},{__import__('math').pi!r}", q.stdout
    q = headmon("study", "query", out, "SELECT condition, sum(duration_s) AS s FROM activities GROUP BY 1 ORDER BY 1")
    assert q.returncode == 0 and q.stdout.splitlines()[0].split() == ["condition", "s"]
    bad = headmon("study", "query", out, "SELECT nope FROM activities")
    assert bad.returncode == 1 and bad.stderr.startswith("Error: SQL:") and len(bad.stderr.splitlines()) == 1

    # the study report: summary first, the failure listed, the same bytes twice
    for name in ("a.html", "b.html"):
        r = headmon("study", "report", out, "-o", tmp_path / name)
        assert r.returncode == 0, r.stderr
    html = (tmp_path / "a.html").read_text()
    assert (tmp_path / "a.html").read_bytes() == (tmp_path / "b.html").read_bytes()
    assert html.index('id="sec-summary"') < html.index('id="sec-recordings"')
    for tid in ("summary-time", "summary-stats", "summary-halflaps", "summary-problems"):
        assert f'id="{tid}"' in html
    problems = html[html.index('id="summary-problems"'):]
    assert "P09/s1" in problems[:problems.index("</table>")]

    # a changed option reruns the steps it reaches, and only those
    fused = (out / "recordings/P01/s1/fused.mcap").stat().st_mtime_ns
    r3 = headmon("study", "run", study, "-o", out, "--cores", "2", "--fuse-args", "--method complementary")
    assert r3.returncode == 1
    after = files_of(out)
    changed = {k for k in before if after[k][0] != before[k][0]}
    assert (out / "recordings/P01/s1/fused.mcap").stat().st_mtime_ns != fused
    assert "recordings/P01/s1/raw.mcap" not in changed and "recordings/K01/s1/raw.mcap" not in changed
    assert {f"recordings/{s}/{x}/fused.mcap" for s, x in GOOD} <= changed
