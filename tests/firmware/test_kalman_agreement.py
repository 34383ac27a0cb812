"""One Kalman filter (schemas/kalman.md): the device's COMPUTE_ORIENTATION estimate and
`headmon fuse --method kalman` agree, run through the commands users run.

host-sim records its SD log and streams its ORIENTATION packets on stdout at the same time;
`headmon ingest` turns the capture into /device_orientation and the SD log into /imu;
`headmon fuse --method kalman` on the SD log must give the device's orientation within
0.5 deg RMS (after the first 10 %), sample for sample by index.
"""
import subprocess

import numpy as np
import pytest

from headmon import quat as Q
from headmon.mcapio import StageFile

RMS_LIMIT_DEG = 0.5


def run(cmd, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, timeout=300, **kw)
    assert r.returncode == 0, r.stderr.decode(errors="replace")[-3000:]
    return r


def rms_after_first_tenth(device_mcap, fused_mcap):
    dev = StageFile(device_mcap).read("/device_orientation")
    fus = StageFile(fused_mcap).read("/orientation")
    common, a, b = np.intersect1d(dev["sample_index"].astype(np.int64), fus["sample_index"].astype(np.int64),
                                  return_indices=True)
    assert len(common) == len(dev["sample_index"]) == len(fus["sample_index"]), "sample indices do not match"
    # the packet's Q14 quaternion is not exactly unit: normalise before comparing
    err = np.rad2deg(Q.angle_between(Q.normalize(dev["orientation"][a]), fus["orientation"][b]))
    return float(np.sqrt(np.mean(err[len(err) // 10:] ** 2)))


@pytest.fixture(scope="module", params=["euler", "thesis"])
def session(request, host_sim, headmon_cli, tmp_path_factory):
    """60 s of host-sim in orientation mode: its capture and SD log, both ingested."""
    tilt = request.param
    d = tmp_path_factory.mktemp(f"kalman-{tilt}")
    cap = run([host_sim, "--stdio", "--fast", "--record", "--transmit", "--orientation", "--duration", "60",
               "--sd-dir", "sd", "--tilt", tilt], cwd=d, stdin=subprocess.DEVNULL).stdout
    assert cap, "host-sim sent nothing on stdout"
    (d / "capture.bin").write_bytes(cap)
    run([*headmon_cli, "ingest", d / "capture.bin", "-o", d / "capture.mcap"])
    run([*headmon_cli, "ingest", d / "sd", "-o", d / "sd.mcap"])
    return tilt, d


def test_capture_keeps_the_device_orientation(session):
    _, d = session
    f = StageFile(d / "capture.mcap")
    dev = f.read("/device_orientation")
    idx = dev["sample_index"].astype(np.int64)
    assert len(idx) == 6000 and np.all(np.diff(idx) == 1)
    norm = np.linalg.norm(dev["orientation"], axis=1)
    assert np.all(np.abs(norm - 1) < 1e-3)   # unit quaternions, up to Q14 rounding
    assert f.metadata["link_stats"]["device_orientation_written"] == 6000


def test_fuse_kalman_on_the_sd_log_agrees_with_the_device(session, headmon_cli):
    tilt, d = session
    run([*headmon_cli, "fuse", d / "sd.mcap", "-o", d / "fused.mcap", "--method", "kalman", "--kalman-tilt", tilt])
    rms = rms_after_first_tenth(d / "capture.mcap", d / "fused.mcap")
    assert rms < RMS_LIMIT_DEG, f"device vs host Kalman ({tilt} tilt): {rms:.3f} deg RMS"


def test_the_comparison_sees_a_different_filter(session, headmon_cli):
    """The same comparison against another filter (VQF) is far outside the limit, so agreement
    within it is not a property of the motion alone."""
    _, d = session
    run([*headmon_cli, "fuse", d / "sd.mcap", "-o", d / "vqf.mcap", "--method", "vqf"])
    assert rms_after_first_tenth(d / "capture.mcap", d / "vqf.mcap") > RMS_LIMIT_DEG
