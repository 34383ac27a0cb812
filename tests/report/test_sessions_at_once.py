"""Several headsets recording one training session: recordings at the same time stay apart, and a
table no provenance links to one of them is placed only when its time range tells (issue 28 review)."""
from __future__ import annotations

import re

import pyarrow.parquet as pq
import pytest


def _unlinked(src, dst):
    """``src`` table rewritten at ``dst`` without its metadata (no provenance link)."""
    pq.write_table(pq.read_table(src).replace_schema_metadata({}), dst)
    return dst


@pytest.mark.parametrize("kind, table", [("raw", "laps"), ("fused", "activities")])
def test_two_recordings_at_once_and_an_unlinked_table_is_one_clear_error(write_session, tmp_path, run_main, kind,
                                                                         table):
    """Two recordings of the same time and a table naming neither: a guess, refused (raw + laps),
    not one session with sk2's fused drawn as "another fusion method" of sk1 (fused + activities)."""
    for name in ("sk1", "sk2"):
        write_session(tmp_path / name, kinds=(kind, table))
    tb = _unlinked(tmp_path / "sk1" / f"{table}.parquet", tmp_path / f"{table}_unlinked.parquet")
    a, b = tmp_path / "sk1" / f"{kind}.mcap", tmp_path / "sk2" / f"{kind}.mcap"
    r = run_main("report", str(a), str(b), str(tb), "-o", str(tmp_path / "r.html"))
    assert r.code != 0 and not (tmp_path / "r.html").exists()
    msg = r.err.strip().splitlines()[-1]
    assert f"second {kind} input" not in msg
    assert str(tb) in msg and str(a) in msg and str(b) in msg
    assert "alike in time" in msg
    # the two overlaps, equal, in the reports' one duration style (headmon.report.util.duration)
    assert re.search(r"alike in time \(((?:\d+ min )?\d+\.\d s) and \1\)", msg), msg


def test_unlinked_table_joins_the_recording_it_overlaps_most(write_session, tmp_path, run_main):
    """sk1 lasts 60 s, sk2 30 s from the same start: sk1's unlinked activities overlap sk1 most and
    join it whatever the order of the inputs; two sessions, each with its own fused file."""
    from headmon.report.inputs import split_sessions
    write_session(tmp_path / "sk1", kinds=("fused", "activities"))
    write_session(tmp_path / "sk2", duration_s=30.0, gap=None, kinds=("fused",))
    act = _unlinked(tmp_path / "sk1" / "activities.parquet", tmp_path / "activities_unlinked.parquet")
    f1, f2 = tmp_path / "sk1" / "fused.mcap", tmp_path / "sk2" / "fused.mcap"
    for files in ([f1, f2, act], [f2, f1, act], [act, f2, f1]):
        ss = split_sessions(files)
        by_fused = {s.paths["fused"]: s for s in ss}
        assert len(ss) == 2 and set(by_fused) == {f1, f2}
        assert by_fused[f1].paths.get("activities") == act and "activities" not in by_fused[f2].paths
        assert not any(s.extra for s in ss)          # no fused file taken for another fusion method
    run_main("report", str(f2), str(f1), str(act), "-o", str(tmp_path / "r.html"), check=True)
    html = (tmp_path / "r.html").read_text()
    secs = re.findall(r'<section id="sec-([^"]+)"', html)
    assert {"motion-1", "motion-2", "activities-2"} <= set(secs) and "activities-1" not in secs   # sk2 first
    assert "(line styles)" not in html                # no orientation overlaid as a second fusion method


def test_a_recordings_files_join_by_its_device_and_session_id(write_session, tmp_path, run_main):
    """`make demo`'s case: a raw.mcap given with the fused.mcap made from it through an imu.mcap
    that is not among the inputs (no provenance link), and another recording at the same time
    with its activities: the raw file overlaps both alike, and its device's session id (the
    `device` metadata every stage keeps) says which recording it is; no guess, no refusal."""
    from headmon.mcapio import StageFile
    from headmon.report.inputs import split_sessions
    write_session(tmp_path / "sk1", kinds=("raw", "fused"))
    write_session(tmp_path / "sk2", kinds=("fused", "activities"))
    raw1, f1, f2 = tmp_path / "sk1" / "raw.mcap", tmp_path / "sk1" / "fused.mcap", tmp_path / "sk2" / "fused.mcap"
    act2 = tmp_path / "sk2" / "activities.parquet"
    ids = {p: StageFile(p).metadata["device"]["session_id"] for p in (raw1, f1, f2)}
    assert ids[raw1] == ids[f1] != ids[f2]
    for files in ([raw1, f1, act2, f2], [f2, act2, raw1, f1], [raw1, f2, act2, f1]):
        ss = split_sessions(files)
        by_fused = {s.paths["fused"]: s for s in ss}
        assert set(by_fused) == {f1, f2}
        assert by_fused[f1].paths.get("raw") == raw1 and "raw" not in by_fused[f2].paths
        assert by_fused[f2].paths.get("activities") == act2 and not any(s.extra for s in ss)
    run_main("report", str(raw1), str(f1), str(act2), str(f2), "-o", str(tmp_path / "r.html"), check=True)
