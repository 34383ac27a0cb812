"""`headmon fuse IN -o OUT` with no options is `fuse_file(IN, OUT)` with the default FuseParams:
the command reads its defaults from the dataclass (one source), so they cannot drift apart."""
import numpy as np

from headmon.fuse.core import FuseParams
from headmon.fuse.files import fuse_file
from headmon.fuse.synth import synthetic_imu
from headmon.mcapio import StageFile, StageWriter


def _contents(path):
    f = StageFile(path)
    md = dict(f.metadata)
    md.pop("provenance")  # the command line and version that wrote the file: differs by design
    data = {t: f.read(t) for t in f.topics if t != "/events"}
    return f.topics, data, md, f.events() if "/events" in f.topics else []


def test_fuse_without_options_equals_the_library_defaults(run_main, tmp_path):
    s = synthetic_imu(20, 100, seed=7)
    t = s.t_ns.copy()
    t[1200:] += 3_000_000_000  # a gap longer than the default max_gap_s: the restart logic takes part
    src = tmp_path / "imu.mcap"
    with StageWriter(src, command="test") as w:
        w.write("/imu", "Imu", t, sample_index=s.sample_index, accel=s.accel, gyro=s.gyro, mag=s.mag)
        w.add_metadata("device", {"device_id": "HM-TEST", "rate_hz": 100.0})
    code, _, err = run_main("fuse", src, "-o", tmp_path / "cli.mcap")
    assert code == 0, err
    fuse_file(src, tmp_path / "lib.mcap", FuseParams())
    topics_cli, data_cli, md_cli, ev_cli = _contents(tmp_path / "cli.mcap")
    topics_lib, data_lib, md_lib, ev_lib = _contents(tmp_path / "lib.mcap")
    assert topics_cli == topics_lib and ev_cli == ev_lib
    assert md_cli == md_lib  # includes fusion.parameters: every FuseParams field as used
    assert len(md_lib["fusion"]["restarts"]) == 1
    for topic, cols in data_lib.items():
        assert cols.keys() == data_cli[topic].keys(), topic
        for k, v in cols.items():
            assert np.array_equal(np.asarray(v), np.asarray(data_cli[topic][k]), equal_nan=True), (topic, k)
