"""Bad input to `headmon stats`: one `Error:` line naming the file and the fix, exit 1 (2 for bad
flags), and no output file left behind."""
from __future__ import annotations

import numpy as np
import pytest

from headmon.mcapio import StageWriter

NS = 10_000_000


@pytest.fixture
def fused(synth, tmp_path):
    rng = np.random.default_rng(0)
    n = 3000
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    return synth.write_fused(tmp_path / "f.fused.mcap", t, rng.standard_normal((n, 3)), rng.standard_normal((n, 3)))


def _one_line_error(code, err, *parts, exit_code=1):
    assert code == exit_code, err
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("Error"), err
    for p in parts:
        assert p in lines[0], (p, err)


def test_an_imu_only_file_asks_for_fuse(synth, run_main, tmp_path):
    p = tmp_path / "raw.mcap"
    n = 100
    with StageWriter(p) as w:
        w.write("/imu", "Imu", synth.T0 + np.arange(n, dtype=np.int64) * NS, sample_index=np.arange(n, dtype=np.uint32),
                accel=np.zeros((n, 3)), gyro=np.zeros((n, 3)), mag=np.zeros((n, 3)))
    code, _, err = run_main("stats", p, "-o", tmp_path / "s.parquet")
    _one_line_error(code, err, str(p), "/orientation", "headmon fuse")
    assert not (tmp_path / "s.parquet").exists()


def test_not_an_mcap(run_main, tmp_path):
    p = tmp_path / "x.mcap"
    p.write_text("hello")
    code, _, err = run_main("stats", p, "-o", tmp_path / "s.parquet")
    _one_line_error(code, err, str(p), "not an MCAP file")


def test_activities_without_labels(fused, run_main, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    a = tmp_path / "a.parquet"
    pq.write_table(pa.table({"window": [0], "t_start_ns": [0]}), a)
    code, _, err = run_main("stats", fused, "--activities", a, "-o", tmp_path / "s.parquet", "--spectra",
                            tmp_path / "sp.parquet")
    _one_line_error(code, err, str(a), "t_end_ns, label", "classify predict")
    assert not (tmp_path / "s.parquet").exists() and not (tmp_path / "sp.parquet").exists()
    b = tmp_path / "b.parquet"
    b.write_text("not parquet")
    code, _, err = run_main("stats", fused, "--activities", b, "-o", tmp_path / "s.parquet")
    _one_line_error(code, err, str(b), "not a Parquet file")


def test_fit_range_above_nyquist(fused, run_main, tmp_path):
    code, _, err = run_main("stats", fused, "-o", tmp_path / "s.parquet", "--fit-high", "60")
    _one_line_error(code, err, "--fit-high 60", "Nyquist", "50 Hz")
    assert not (tmp_path / "s.parquet").exists()


def test_bad_flags_and_output_over_input(fused, run_main, tmp_path):
    code, _, err = run_main("stats", fused, "-o", tmp_path / "s.parquet", "--segment", "nan")
    assert code == 2 and "--segment" in err
    code, _, err = run_main("stats", fused, "-o", fused)
    assert code == 2 and "names the input file" in err
    code, _, err = run_main("stats", fused, "-o", tmp_path / "s.parquet", "--spectra", tmp_path / "s.parquet")
    assert code == 2 and "same file" in err


def test_activities_elsewhere_in_time_warn(fused, synth, run_main, tmp_path):
    a = synth.write_activities(tmp_path / "a.parquet", [0], [2_000_000_000], ["walk"])
    code, _, err = run_main("stats", fused, "--activities", a, "-o", tmp_path / "s.parquet")
    assert code == 0 and "no activity window overlaps" in err
    import pyarrow.parquet as pq
    rows = pq.read_table(tmp_path / "s.parquet").to_pylist()
    assert [r["note"] for r in rows if r["scope"] == "walk"] == ["no data in this scope"] * 8


def test_a_suffix_that_names_another_format_is_refused_and_csv_is_honoured(fused, run_main, tmp_path):
    for args in (["-o", tmp_path / "s.mcap"], ["-o", tmp_path / "s.parquet", "--spectra", tmp_path / "sp.json"]):
        code, _, err = run_main("stats", fused, *args)
        assert code == 2 and "nothing was written" in err, err
    assert not list(tmp_path.glob("s*.*"))
    code, _, err = run_main("stats", fused, "-o", tmp_path / "s.csv", "--spectra", tmp_path / "sp.csv")
    assert code == 0, err
    head = (tmp_path / "s.csv").read_text().splitlines()[0]
    assert head.startswith('"recording"') and '"duration_s (s)"' in head
    assert (tmp_path / "sp.csv").read_text().splitlines()[0].count("freq_hz (Hz)") == 1
    assert not list(tmp_path.glob(".*.parquet"))   # the temporary tables are gone


def test_a_fused_file_without_the_imu_mcap_it_links_to(fused, run_main, tmp_path):
    """/imu is read from the fused file's input (as `headmon fuse` links it): moved away, the
    error names the missing file and nothing is written."""
    imu = tmp_path / "f.imu.mcap"
    imu.rename(tmp_path / "elsewhere.mcap")
    code, _, err = run_main("stats", fused, "-o", tmp_path / "s.parquet", "--spectra", tmp_path / "sp.parquet")
    _one_line_error(code, err, str(fused), str(imu), "missing")
    assert not (tmp_path / "s.parquet").exists() and not (tmp_path / "sp.parquet").exists()
