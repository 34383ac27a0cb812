"""A malformed CSV row's ``bad_row`` event is stamped by a rule, not by what pyarrow's
streaming reader has read ahead when a batch comes (bug before issue 28's review: a bad row
of the next block took the current batch's last time, and with ``--where`` a file row number
was compared with the value's sample index): the time of the output's next sample after it
in file order and, with ``--where`` / ``--split-by``, that sample's index; after the last
sample, the last sample's time and one past its index. ``--split-by`` gives each value the
events ``--where`` gives it."""
from __future__ import annotations

import numpy as np
import pytest

from headmon.ingest.core import IngestParams, ingest, ingest_split
from headmon.mcapio import StageFile

COLUMNS = "time=t@s,accel=ax;ay;az@m/s^2,gyro=gx;gy;gz@rad/s"
BLOCK = 4096     # bytes per parser block: the file is about forty blocks
BAD = "1,2,3"


@pytest.fixture
def multi_block(tmp_path):
    """Sensors 'a' and 'b' row by row, each at 100 Hz on its own clock, and 'c' from the middle
    of the file on; malformed rows in different blocks: one before any row, some between rows,
    one just before c's first row, two in a row, and one after every row."""
    lines = ["t,ax,ay,az,gx,gy,gz,side", BAD]
    k = {"a": 0, "b": 0, "c": 0}
    rng = np.random.default_rng(7)
    for i in range(1800):
        for v in ("a", "b", "c"):
            if v == "c" and i < 900:
                continue
            if v == "c" and i == 900:
                lines.append(BAD)
            a, g = rng.normal([0.1, 0.2, 9.8], 0.05), rng.normal(0.0, 0.02, 3)
            lines.append(f"{k[v] / 100:.2f}," + ",".join(f"{x:.4f}" for x in (*a, *g)) + f",{v}")
            k[v] += 1
        if i in (150, 420, 421, 1300, 1650):
            lines.append(BAD if i != 421 else "1,2,3,4,5")
    lines.append(BAD)
    f = tmp_path / "multi.csv"
    f.write_text("\n".join(lines) + "\n")
    return f


def _expected(path, value: str, imu: dict) -> list[tuple[int, int, int]]:
    """(line, time, sample index) of each malformed row by the rule, from the file's text and
    the value's samples as written (``imu``)."""
    out, pending, k = [], [], 0
    for line, text in enumerate(path.read_text().splitlines()[1:], start=2):
        if text.count(",") != 7:
            pending.append(line)
        elif text.endswith("," + value):
            out += [(p, int(imu["log_time"][k]), int(imu["sample_index"][k])) for p in pending]
            pending, k = [], k + 1
    out += [(p, int(imu["log_time"][-1]), k) for p in pending]
    return out


def _bad_rows(f: StageFile) -> list[tuple[int, int, int]]:
    return [(e["detail"]["line"], e["log_time"], e["sample_index"]) for e in f.events("/events")
            if e["kind"] == "bad_row"]


def test_bad_rows_are_stamped_by_the_rule_and_alike_in_split_and_where(multi_block, tmp_path):
    params = IngestParams(columns=COLUMNS, csv_block_bytes=BLOCK)
    assert multi_block.stat().st_size > 30 * BLOCK
    for run in range(5):    # a timing dependence (the reader's read-ahead) would show in one of them
        res = ingest_split([multi_block], "side", lambda v, run=run: tmp_path / f"s{run}_{v}.mcap", params)
        assert [v for v, _, _ in res] == ["a", "b", "c"]
        for v in ("a", "b", "c"):
            ingest([multi_block], tmp_path / f"w{run}_{v}.mcap", IngestParams(columns=COLUMNS, csv_block_bytes=BLOCK,
                                                                             where=("side", v)))
            s, w = StageFile(tmp_path / f"s{run}_{v}.mcap"), StageFile(tmp_path / f"w{run}_{v}.mcap")
            imu = w.read("/imu")
            want = _expected(multi_block, v, imu)
            assert len(want) == 8 and _bad_rows(w) == want, (run, v, _bad_rows(w), want)
            assert _bad_rows(s) == want, (run, v)
            assert s.events("/events") == w.events("/events")
    # the rule's cases: before c's first row, c's first sample (index 0); after every row, the end
    c = StageFile(tmp_path / "w0_c.mcap")
    imu = c.read("/imu")
    first, *_, last = _bad_rows(c)
    assert first[1:] == (int(imu["log_time"][0]), 0)
    assert last[1:] == (int(imu["log_time"][-1]), len(imu["log_time"]))


def test_a_bad_row_handed_over_while_the_rows_before_are_located_is_not_lost(tmp_path, monkeypatch):
    """pyarrow calls the invalid-row handler from its own thread too (reading ahead), so a row
    can come while :meth:`_BadRows.locate` runs (bug: the list was emptied after its loop, so a
    row handed over between the two was lost: no event, no count). Here the second row is
    handed over as the file's map closes, after the loop, as the parser's thread may."""
    import mmap
    from types import SimpleNamespace

    from headmon.ingest.csvin import _BadRows
    f = tmp_path / "two.csv"
    f.write_text("t,x,side\n0,1,a\n1,2\n2,3,a\n3,4,a,9\n4,5,a\n")
    bad = _BadRows(f, line0=2)
    rows = [SimpleNamespace(text="1,2", expected_columns=3, actual_columns=2),
            SimpleNamespace(text="3,4,a,9", expected_columns=3, actual_columns=4)]

    class HandedOverOnClose(mmap.mmap):
        def __exit__(self, *exc):
            if rows:
                bad.handler(rows.pop())
            return super().__exit__(*exc)
    monkeypatch.setattr(mmap, "mmap", HandedOverOnClose)
    bad.handler(rows.pop(0))
    assert bad.locate() == [(3, 3, 2)]
    assert bad.locate() == [(5, 3, 4)]     # located by the next call, in file order
    assert bad.locate() == []
