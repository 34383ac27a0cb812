"""Ingest what `headmon simulate` writes and compare with its truth (skipped until simulate lands)."""
import numpy as np
import pytest

import headmon.simulate as sim
from headmon.ingest.core import ingest
from headmon.mcapio import StageFile


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    sess = sim.simulate("static", seed=3, duration=120.0, packet_loss=0.03, corrupt_rate=1e-4,
                        samples_per_file=4000)
    sim.write_session(sess, out)
    return out


def test_sd_logs_ingest_to_the_truth_sample_count(session_dir, tmp_path):
    truth, meta = sim.read_truth(session_dir)
    files = sorted((session_dir / "sd").glob("*.hmlog"))
    assert len(files) >= 3
    ingest(list(reversed(files)), tmp_path / "sd.mcap")
    f = StageFile(tmp_path / "sd.mcap")
    d = f.read("/imu")
    assert len(d["sample_index"]) == len(truth["sample_index"])
    np.testing.assert_array_equal(d["sample_index"], truth["sample_index"])
    ls = f.metadata["link_stats"]
    assert ls["sequence_gaps"] == 0 and ls["bad_blocks"] == 0
    # nominal times: start + index / rate; the truth's true instants differ by the clock drift and jitter only
    assert np.max(np.abs(d["log_time"] - truth["t_ns"])) < 0.01e9


def test_serial_capture_keeps_exactly_the_packets_that_arrived(session_dir, tmp_path):
    truth, meta = sim.read_truth(session_dir)
    ingest([session_dir / "serial.cap"], tmp_path / "ser.mcap")
    f = StageFile(tmp_path / "ser.mcap")
    d = f.read("/imu")
    received = np.asarray(truth["serial_received"], bool)
    np.testing.assert_array_equal(d["sample_index"], truth["sample_index"][received])
    ls = f.metadata["link_stats"]
    link = meta["link"]
    if link["packets_corrupted"]:
        assert ls["crc_errors"] >= 1
    assert ls["lost_frames"] >= link["packets_lost"]
    missing_within = int((~received[truth["sample_index"] >= d["sample_index"][0]]
                          [: d["sample_index"][-1] - d["sample_index"][0] + 1]).sum())
    assert ls["missing_samples"] == missing_within
    assert ls["bytes_in"] == ls["frame_bytes"] + ls["bytes_skipped"]
    assert f.metadata["device"]["descriptor_source"] == "DEVICE_INFO packet"
    assert f.metadata["device"]["device_id"].startswith("SIM-")
