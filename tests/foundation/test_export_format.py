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


def test_export_to_mcap_writes_a_message_per_sample(tmp_path, run_main):
    """`export fused.mcap -o x.mcap`: every topic with one MCAP message per sample (Foxglove's
    Plot panel plots a value per message), linked /imu written out, values as stored (within
    the .msg steps for /imu, derived as float64 in raw.mcap), events and device facts kept."""
    from headmon.mcapio import StageFile
    sim = tmp_path / "s"
    run_main("simulate", "activities", "--duration", "3", "-o", sim, check=True)
    run_main("ingest", sim / "sd", "-o", tmp_path / "raw.mcap", check=True)
    run_main("fuse", tmp_path / "raw.mcap", "-o", tmp_path / "fused.mcap", check=True)
    code, out, err = run_main("export", tmp_path / "fused.mcap", "-o", tmp_path / "plot.mcap")
    assert code == 0, err
    src, dst = StageFile(tmp_path / "fused.mcap"), StageFile(tmp_path / "plot.mcap")
    assert set(dst.topics) == set(src.topics) and not dst.is_linked("/imu")
    for topic, (schema, n) in src.topics.items():
        cid = dst._channel_for(topic)[0]
        assert dst.statistics.channel_message_counts[cid] == n == 300, topic   # a message per sample
        assert dst.topics[topic] == (schema, n)
        a, b = src.read(topic), dst.read(topic)
        assert set(b) == set(a)
        for k in a:
            if topic == "/imu" and k in ("accel", "gyro", "mag"):
                step = {"accel": 2**-12, "gyro": 2**-16, "mag": 2**-8}[k]
                assert np.abs(a[k] - b[k]).max() <= step / 2, k
            else:
                np.testing.assert_array_equal(a[k], b[k], err_msg=f"{topic} {k}")
    assert dst.metadata["device"] == src.metadata["device"]
    assert "wrote 1,200 samples" in out + err
    code, _, err = run_main("export", tmp_path / "fused.mcap", "--topic", "/nope", "-o", tmp_path / "x.mcap")
    assert code != 0 and "no topic /nope" in err and not (tmp_path / "x.mcap").exists()
