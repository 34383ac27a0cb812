"""The study's daily table and wear time (issue 29): `headmon study run` runs `stats --daily` for
every recording with activities (the sheet's timezone as --tz), writes OUT/tables/daily/ long (a
row per day and activity, 'all' the worn time), the recordings table gets worn_h and non_wear_h,
`study query` and headmon.study.open see the view, and the study report says how much non-wear
was excluded per recording. One run for the module: a 60 s session with 300 s off the head
(non-wear found from 120 s: classify --non-wear-min 120) and a skater's session (no activities:
an empty daily partition)."""
from __future__ import annotations

import html
import re

import pyarrow.parquet as pq
import pytest

import headmon.study as study_api
from headmon.study.sheet import SheetError, read_sheet

pytestmark = pytest.mark.slow
OFF_S = 300


@pytest.fixture(scope="module")
def run(tmp_path_factory, headmon_exe, run_main_ok):
    root = tmp_path_factory.mktemp("daily")
    run_main_ok("-q", "simulate", "activities", "-o", root / "a", "--seed", 3, "--duration", 60, "--subjects", 1,
                "--off-s", OFF_S)
    run_main_ok("-q", "simulate", "skate", "-o", root / "sk", "--seed", 3, "--laps", 1)
    sheet = root / "study.csv"
    sheet.write_text("subject,session,source,condition,kind,timezone\n"
                     "P01,s1,a/sd,pre,activities,Europe/Zurich\n"
                     "K01,s1,sk/sd,,skating,\n")
    out = root / "out"
    r = headmon_exe("study", "run", sheet, "-o", out, "--cores", "2", "--classify-args", "--non-wear-min 120")
    assert r.returncode == 0, r.stderr
    rep = headmon_exe("study", "report", out, "-o", root / "study.html")
    assert rep.returncode == 0, rep.stderr
    return root, out


def test_daily_partitions_long_with_ids(run):
    _, out = run
    p = out / "tables" / "daily" / "subject=P01" / "session=s1" / "part-0.parquet"
    t = pq.read_table(p).to_pylist()
    assert t and {r["recording"] for r in t} == {"P01/s1"} and {r["condition"] for r in t} == {"pre"}
    assert {r["subject"] for r in t} == {"P01"} and {r["session"] for r in t} == {"s1"}
    assert {r["timezone"] for r in t} == {"Europe/Zurich"}
    days = {r["date"] for r in t}
    for d in days:
        rows = [r for r in t if r["date"] == d]
        acts = [r["activity"] for r in rows]
        assert acts[0] == "all" and len(set(acts)) == len(acts) and "non-wear" not in acts
        a = rows[0]
        assert a["time_h"] == pytest.approx(a["wear_h"])
        # the activities' time: the worn time but the samples outside every window (the edges)
        assert a["wear_h"] - 10 / 3600 <= sum(r["time_h"] for r in rows[1:]) <= a["wear_h"] + 1e-9
        assert a["partial_day"] is True and a["valid_day"] is False
        assert a["non_wear_h"] * 3600 >= 120
    # a recording without activities: an empty partition with the same columns
    k = pq.read_table(out / "tables" / "daily" / "subject=K01" / "session=s1" / "part-0.parquet")
    assert k.num_rows == 0 and k.schema.names == pq.read_schema(p).names


def test_recordings_worn_and_query_and_open(run, headmon):
    _, out = run
    r = headmon("study", "query", out, "SELECT recording, worn_h, non_wear_h FROM recordings ORDER BY recording",
                "-f", "csv")
    assert r.returncode == 0, r.stderr
    rows = {ln.split(",")[0]: [float(x) for x in ln.split(",")[1:]] for ln in r.stdout.splitlines()[1:]}
    worn, off = rows["P01/s1"]
    assert 120 <= off * 3600 <= OFF_S + 1 and worn * 3600 > 30
    assert rows["K01/s1"][1] == 0
    with study_api.open(out) as s:
        assert "daily" in s.tables
        got = s.execute("SELECT sum(non_wear_h) FROM daily WHERE activity = 'all' AND recording = 'P01/s1'") \
               .fetchone()[0]
        assert got == pytest.approx(off, abs=1 / 3600)


def test_report_says_non_wear_excluded(run):
    root, _ = run
    page = html.unescape(re.sub(r"<[^>]+>", " ", (root / "study.html").read_text()))
    assert re.search(r"Non-wear .* excluded from every statistic and daily summary: [0-9.]+ h of [0-9.]+ h recorded, "
                     r"in 1 of 2 recordings", page)
    assert "non-wear excluded, h" in page


def test_sheet_timezone_checked(tmp_path):
    (tmp_path / "src").mkdir()
    sheet = tmp_path / "s.csv"
    sheet.write_text("subject,session,source,timezone\nP01,s1,src,+01:00\nP01,s2,src,\n")
    assert [r.timezone for r in read_sheet(sheet)] == ["+01:00", ""]
    sheet.write_text("subject,session,source,timezone\nP01,s1,src,Mars/Olympus\n")
    with pytest.raises(SheetError, match=r"line 2: timezone 'Mars/Olympus'"):
        read_sheet(sheet)
