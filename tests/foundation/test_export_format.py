"""`headmon export`: --format must agree with the output's suffix (audit finding: --format csv
-o x.parquet wrote CSV into a .parquet file)."""
import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon.mcapio import StageWriter


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    p = tmp_path_factory.mktemp("export") / "raw.mcap"
    n = 50
    t = 1_765_555_200_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    with StageWriter(p) as w:
        w.write("/imu", "Imu", t, sample_index=np.arange(n, dtype=np.uint32), accel=np.tile([0, 0, 9.81], (n, 1)),
                gyro=np.zeros((n, 3)), mag=np.tile([20.0, 0, -40], (n, 1)))
    return p


@pytest.mark.parametrize("fmt,name", [("csv", "x.parquet"), ("parquet", "x.csv"), ("csv", "x.PQ"), ("parquet", "X.CSV")])
def test_format_contradicting_the_suffix_is_refused(raw, tmp_path, run_main, fmt, name):
    code, _, err = run_main("export", raw, "--format", fmt, "-o", tmp_path / name)
    last = err.strip().splitlines()[-1]
    assert code == 2 and "--format" in last and "suffix" in last and name in last, err
    assert list(tmp_path.iterdir()) == []


def test_agreeing_or_neutral_suffixes_still_work(raw, tmp_path, run_main):
    for args in (["--format", "parquet", "-o", tmp_path / "a.parquet"], ["--format", "csv", "-o", tmp_path / "a.txt"],
                 ["-o", tmp_path / "b.csv"]):
        run_main("export", raw, *args, check=True)
    assert pq.read_table(tmp_path / "a.parquet").num_rows == 50
    # a '# headmon {...}' line of device facts, then the header
    assert (tmp_path / "a.txt").read_text().splitlines()[1].startswith("log_time_ns")


def test_a_pq_name_writes_parquet_as_the_suffix_table_says(raw, tmp_path, run_main):
    """.pq names Parquet for the CLI's check (headmon.mcapio.SUFFIX_FORMATS): the library's
    format choice reads the same table (it took 'pq' for an unknown format)."""
    run_main("export", raw, "-o", tmp_path / "a.pq", check=True)
    assert pq.read_table(tmp_path / "a.pq").num_rows == 50
