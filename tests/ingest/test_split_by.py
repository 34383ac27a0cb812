"""``ingest --split-by COLUMN`` of a CSV: one read of the file, one MCAP per value, each the same
as ``--where COLUMN=VALUE`` gives (issue 28: was one full read per value)."""
from __future__ import annotations

import numpy as np
import pytest

from headmon.ingest import hashing
from headmon.ingest.core import IngestParams, ingest, ingest_split
from headmon.mcapio import StageFile

EAR_COLUMNS = "time=n_samples@samples,accel=acc_pa;acc_ml;acc_si@m/s^2,gyro=gyr_pa;gyr_ml;-gyr_si@deg/s"
VALUES = ["left", "right", "mid"]


@pytest.fixture
def three(real_data, tmp_path):
    """eargait's two ears plus a third sensor ('mid', the right ear's rows), interleaved row by
    row; ten of the left ear's rows left out (a gap) and one malformed row."""
    src = real_data / "eargait" / "aligned_calibrated_earframe_50Hz_walking_data_single_walkingbout.csv"
    head, *rows = src.read_text().splitlines()
    by = {v: [r for r in rows if r.endswith("," + v)] for v in ("left", "right")}
    by["mid"] = [r[:-len("right")] + "mid" for r in by["right"]]
    del by["left"][300:310]
    out = [head]
    for i in range(max(map(len, by.values()))):
        out += [by[v][i] for v in VALUES if i < len(by[v])]
        if i == 400:
            out.append("1,2,3")
    f = tmp_path / "three.csv"
    f.write_text("\n".join(out) + "\n")
    return f


def _count_reads(monkeypatch, path):
    """Count the opens of ``path`` (every open) and the bytes read through ingest's streaming
    reader (:func:`headmon.ingest.hashing.open_input`)."""
    import builtins
    counts = {"open": 0, "stream_opens": 0, "stream_bytes": 0}
    real_open, real_input = builtins.open, hashing.open_input

    def counting_open(file, *a, **kw):
        if str(file) == str(path):
            counts["open"] += 1
        return real_open(file, *a, **kw)

    def counting_input(p):
        f = real_input(p)
        if str(p) == str(path):
            counts["stream_opens"] += 1
            read, readinto = f.read, f.readinto

            def counted_read(n=-1):
                b = read(n)
                counts["stream_bytes"] += len(b)
                return b

            def counted_readinto(buf):
                n = readinto(buf)
                counts["stream_bytes"] += n or 0
                return n
            f.read, f.readinto = counted_read, counted_readinto
        return f
    monkeypatch.setattr(builtins, "open", counting_open)
    monkeypatch.setattr(hashing, "open_input", counting_input)
    return counts


def test_split_reads_the_file_once_for_three_values(three, tmp_path, monkeypatch):
    params = IngestParams(columns=EAR_COLUMNS, csv_rate_hz=50)
    counts = _count_reads(monkeypatch, three)
    ingest([three], tmp_path / "one.mcap", IngestParams(columns=EAR_COLUMNS, csv_rate_hz=50, where=("side", "left")))
    one = dict(counts)
    assert one["stream_opens"] == 1 and one["stream_bytes"] == three.stat().st_size
    for k in counts:
        counts[k] = 0
    res = ingest_split([three], "side", lambda v: tmp_path / f"s_{v}.mcap", params)
    assert [v for v, _, _ in res] == VALUES
    # one streaming read of the whole file, and no more opens for three values than --where's one
    assert counts["stream_opens"] == 1 and counts["stream_bytes"] == three.stat().st_size, counts
    assert counts["open"] == one["open"], (counts, one)


def test_each_value_is_what_where_gives(three, tmp_path, run_main):
    code, _, err = run_main("ingest", three, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "side",
                            "-o", tmp_path / "ear_{value}.mcap")
    assert code == 0, err
    assert err.count("skipped 1 malformed row(s)") == 3 and "792 samples with side=left" in err
    for v in VALUES:
        code, _, err = run_main("ingest", three, "--columns", EAR_COLUMNS, "--rate", "50", "--where", f"side={v}",
                                "-o", tmp_path / f"where_{v}.mcap")
        assert code == 0, err
        s, w = StageFile(tmp_path / f"ear_{v}.mcap"), StageFile(tmp_path / f"where_{v}.mcap")
        si, wi = s.read("/imu"), w.read("/imu")
        assert len(si["log_time"]) == (792 if v == "left" else 802)
        for k in ("log_time", "sample_index", "accel", "gyro"):
            np.testing.assert_array_equal(si[k], wi[k])
        assert s.events("/events") == w.events("/events")
        assert s.metadata["link_stats"] == w.metadata["link_stats"]
        assert s.metadata["source"] == w.metadata["source"]
        sd, wd = dict(s.metadata["device"]), dict(w.metadata["device"])
        # each value its own sensor: its own id, the file's kept beside it
        assert sd.pop("device_id") == f"csv:three.csv:side={v}" and sd.pop("device_id_from_source") == "csv:three.csv"
        assert sd.pop("device_id_source") == "--device-id" and wd.pop("device_id") == "csv:three.csv"
        assert sd == wd
    left = StageFile(tmp_path / "ear_left.mcap")
    assert left.metadata["link_stats"]["time_gaps"] == 1
    assert left.metadata["link_stats"]["time_gap_estimated_missing_samples"] == 10


def test_split_with_device_id_and_two_files(three, tmp_path, run_main):
    other = tmp_path / "again.csv"
    other.write_bytes(three.read_bytes())
    code, _, err = run_main("ingest", three, other, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "side",
                            "--device-id", "EAR-7", "-o", tmp_path / "e_{value}.mcap")
    assert code == 0, err
    for v in VALUES:
        f = StageFile(tmp_path / f"e_{v}.mcap")
        assert f.metadata["device"]["device_id"] == "EAR-7" and f.metadata["link_stats"]["files"] == 2
        assert len(f.read("/imu")["log_time"]) == 2 * (792 if v == "left" else 802)


def test_too_many_values_and_a_value_that_cannot_name_a_file_are_refused(three, tmp_path, run_main):
    code, _, err = run_main("ingest", three, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "acc_pa",
                            "-o", tmp_path / "x_{value}.mcap")
    assert code == 1 and "--split-by acc_pa: more than 64 distinct values" in err, err
    bad = tmp_path / "bad.csv"
    bad.write_text(three.read_text().replace(",mid\n", ",a/b\n"))
    code, _, err = run_main("ingest", bad, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "side",
                            "-o", tmp_path / "y_{value}.mcap")
    assert code == 1 and "the value 'a/b' cannot name a file" in err, err
    # all or nothing: the values before it were not written either
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "three.csv"]


def test_ingest_returns_a_frozen_typed_result(three, tmp_path):
    import dataclasses

    from headmon.ingest import IngestResult
    res = ingest([three], tmp_path / "l.mcap", IngestParams(columns=EAR_COLUMNS, csv_rate_hz=50, where=("side", "left")))
    assert isinstance(res, IngestResult)
    f = StageFile(tmp_path / "l.mcap")
    assert res.format == "csv" and res.samples == 792 == len(f.read("/imu")["log_time"])
    assert res.orientation_samples == 0
    assert res.files == f.metadata["source"]["files"] and res.files[0]["bytes"] == three.stat().st_size
    assert len(res.files[0]["sha256"]) == 64
    assert res.link_stats == f.metadata["link_stats"] and res.link_stats["time_gaps"] == 1
    assert res.device == f.metadata["device"] and res.device["where"] == {"column": "side", "value": "left"}
    assert len(res.messages) == 1 and res.messages[0].startswith(f"{three}: skipped 1 malformed row(s)")
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.samples = 0   # type: ignore[misc]
    # --split-by's results are the same kind, one per value
    split = ingest_split([three], "side", lambda v: tmp_path / f"s_{v}.mcap", IngestParams(columns=EAR_COLUMNS,
                                                                                          csv_rate_hz=50))
    assert all(isinstance(r, IngestResult) for _, _, r in split)
    assert [(v, r.samples) for v, _, r in split] == [("left", 792), ("right", 802), ("mid", 802)]
    assert split[0][2].link_stats == res.link_stats and split[0][2].files == res.files


def test_a_value_whose_output_is_the_input_is_refused(three, tmp_path, run_main):
    """Bug (before issue 28's one-pass split): each value's ingest was checked against its
    temporary file, so an output that is the input (here the left ear's) was replaced by it."""
    src = tmp_path / "t_left.mcap"     # a CSV, named like one of the outputs
    src.write_bytes(three.read_bytes())
    code, _, err = run_main("ingest", src, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "side",
                            "-o", tmp_path / "t_{value}.mcap")
    assert code == 1 and "is one of the inputs" in err, err
    assert src.read_bytes() == three.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t_left.mcap", "three.csv"]


def test_a_csv_without_rows_is_refused_not_split_into_nothing(three, tmp_path, run_main):
    """Bug (before issue 28): a header without rows gave no values, so --split-by wrote nothing,
    said nothing and exited 0 (a plain ingest of it is refused)."""
    empty = tmp_path / "empty.csv"
    empty.write_text(three.read_text().splitlines()[0] + "\n")
    code, _, err = run_main("ingest", empty, "--columns", EAR_COLUMNS, "--rate", "50", "--split-by", "side",
                            "-o", tmp_path / "e_{value}.mcap")
    assert code == 1 and "empty.csv: --split-by side: no data rows after the header" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.csv", "three.csv"]


def test_a_value_written_after_a_space_is_selected(tmp_path):
    """``t, left, ...`` (a space after each comma): the value is ``left``, as the layout checks
    and ``--where side=left`` name it, for --where and --split-by alike (were: no rows with
    side=left, 'values seen near the start: left, right')."""
    n = 600
    head = ("Time (s), side, Accelerometer X (m/s^2), Accelerometer Y (m/s^2), Accelerometer Z (m/s^2), "
            "Gyroscope X (rad/s), Gyroscope Y (rad/s), Gyroscope Z (rad/s)")
    rng = np.random.default_rng(1)
    rows = [head]
    for i in range(n):
        for side in ("left", "right"):
            a, g = rng.normal(0, 0.1, 3) + [0, 0, 9.81], rng.normal(0, 0.2, 3)
            rows.append(f"{i / 50:.3f}, {side}, " + ", ".join(f"{x:.4f}" for x in (*a, *g)))
    f = tmp_path / "spaced.csv"
    f.write_text("\n".join(rows) + "\n")
    where = ingest([f], tmp_path / "where.mcap", IngestParams(where=("side", "left")))
    assert where.samples == n
    split = ingest_split([f], "side", lambda v: tmp_path / f"split_{v}.mcap")
    assert [(v, r.samples) for v, _, r in split] == [("left", n), ("right", n)]


def test_a_source_that_is_not_a_csv_is_refused_naming_its_format(tmp_path):
    """The library refuses it as the command does (was: the command only; the library read the
    .cwa's bytes as a CSV header and listed them as its columns)."""
    from headmon.errors import InputError
    from headmon.ingest.cwa_writer import write_cwa
    src = tmp_path / "rec.cwa"
    write_cwa(src, n_samples=600)
    with pytest.raises(InputError, match=r"--split-by side splits the rows of a CSV; this is read as cwa"):
        ingest_split([src], "side", lambda v: tmp_path / f"x_{v}.mcap")
    assert not list(tmp_path.glob("x_*"))
