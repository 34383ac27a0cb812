"""`headmon calibrate` end to end on simulated sessions written as MCAP (as ingest writes them)."""
import json

import numpy as np
import pytest

from headmon.mcapio import StageFile
from headmon.quat import GRAVITY


@pytest.fixture(scope="module")
def sessions(tmp_path_factory, sim):
    d = tmp_path_factory.mktemp("cal")
    out = {}
    for part in ("six-pose", "turntable", "mag"):
        sess = sim.simulate("calibration", seed=5, part=part)
        sim.write_session(sess, d / part)
        out[part] = sim.write_raw_mcap(sess, d / f"{part}.mcap")
        out[part + "-truth"] = d / part / "truth.parquet"
        out[part + "-sess"] = sess
    out["dir"] = d
    return out


def test_help(run_main):
    for sub in ("fit", "apply", "check", "noise", "show", "import", "export", "pair"):
        code, out, _ = run_main("calibrate", sub, "--help")
        assert code == 0 and "Example:" in out and "->" in out.splitlines()[2]


def test_fit_update_apply(run_main, sessions, sim, tmp_path):
    cal = tmp_path / "cal.json"
    code, _, err = run_main("calibrate", "fit", "--method", "six-pose", str(sessions["six-pose"]), "-o", str(cal))
    assert code == 0, err
    code, _, err = run_main("calibrate", "fit", "--method", "turntable", str(sessions["turntable"]),
                       "--reference", str(sessions["turntable-truth"]), "--update", str(cal))
    assert code == 0, err
    code, _, err = run_main("calibrate", "fit", "--method", "mag", str(sessions["mag"]), "--update", str(cal))
    assert code == 0, err
    assert "heading vs gyro" in err
    assert "Warning:" in err and "one axis only" in err and "axis z not observed" in err
    d = json.loads(cal.read_text())
    assert d["format"] == "headmon-calibration" and d["version"] == 1
    assert d["device_id"] == "SIM-00000005"
    assert d["method"] == "six-pose+turntable+mag"
    assert [h["method"] for h in d["history"]] == ["six-pose", "turntable", "mag"]
    hc = d["fit_quality"]["mag"]["heading_check"][0]
    assert hc["calibrated_vs_gyro_rms_deg"] < 2.0 < hc["raw_vs_gyro_rms_deg"]
    # the fitted gyro matches the simulator's truth (the file path: reference from truth.parquet)
    t = sim.truth(sessions["turntable-sess"])
    assert np.max(np.abs(np.diag(np.array(d["sensors"]["gyro"]["matrix"])) / np.diag(t.Mg) - 1)) <= 0.002

    imu = tmp_path / "imu.mcap"
    code, _, err = run_main("calibrate", "apply", str(sessions["mag"]), "--cal", str(cal), "-o", str(imu))
    assert code == 0, err
    f = StageFile(imu)
    r = f.read("/imu")
    assert f.metadata["device"]["device_id"] == "SIM-00000005"
    assert f.metadata["calibration"]["method"] == "six-pose+turntable+mag"
    # calibrated: still samples read 1 g within 2 mg; field strength constant
    norm = np.linalg.norm(r["accel"][:300], axis=1)
    assert abs(np.median(norm) - GRAVITY) / GRAVITY * 1000 < 2.0
    assert np.std(np.linalg.norm(r["mag"], axis=1)) < 1.0
    # a calibrated file is not calibrated twice
    code, _, err = run_main("calibrate", "apply", str(imu), "--cal", str(cal), "-o", str(tmp_path / "x.mcap"))
    assert code == 1 and "already calibrated" in err

    code, out, _ = run_main("calibrate", "show", str(cal))
    assert code == 0 and "SIM-00000005" in out and "accel matrix" in out
    exp = tmp_path / "imucal.json"
    code, _, _ = run_main("calibrate", "export", str(cal), "-o", str(exp))
    assert code == 0 and json.loads(exp.read_text())["cal_type"] == "Ferraris"
    back = tmp_path / "back.json"
    code, _, err = run_main("calibrate", "import", str(exp), "-o", str(back), "--device-id", "SIM-00000005")
    assert code == 0, err
    b = json.loads(back.read_text())
    np.testing.assert_allclose(b["sensors"]["accel"]["matrix"], d["sensors"]["accel"]["matrix"], rtol=1e-12)


def test_device_mismatch_and_force(run_main, sessions, sim, tmp_path):
    cal = tmp_path / "cal.json"
    assert run_main("calibrate", "fit", "--method", "six-pose", str(sessions["six-pose"]), "-o", str(cal))[0] == 0
    other = sim.write_raw_mcap(sessions["mag-sess"], tmp_path / "other.mcap", device_id="HM-OTHER")
    code, _, err = run_main("calibrate", "apply", str(other), "--cal", str(cal), "-o", str(tmp_path / "o.mcap"))
    assert code == 1
    assert err.strip() == ("Error: the calibration is for device 'SIM-00000005' but " + str(other)
                           + " was recorded by 'HM-OTHER'; use that device's calibration, or --force to apply it anyway")
    assert not (tmp_path / "o.mcap").exists()
    code, _, err = run_main("calibrate", "apply", str(other), "--cal", str(cal), "-o", str(tmp_path / "o.mcap"),
                       "--force")
    assert code == 0 and "Warning: applying the calibration of 'SIM-00000005' to data of 'HM-OTHER'" in err
    # merging a session of another device into the file
    code, _, err = run_main("calibrate", "fit", "--method", "mag", str(other), "--update", str(cal))
    assert code == 1 and "device 'HM-OTHER'" in err


def test_degenerate_session_gives_one_error_line(run_main, sessions, tmp_path):
    code, _, err = run_main("calibrate", "fit", "--method", "six-pose", str(sessions["mag"]),
                       "-o", str(tmp_path / "c.json"))
    assert code == 1
    assert err.startswith("Error: ") and "missing: +x (x axis up)" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_main("calibrate", "fit", "--method", "turntable", str(sessions["turntable"]),
                       "-o", str(tmp_path / "c.json"))
    assert code == 1 and "--reference" in err
    code, _, err = run_main("calibrate", "apply", str(sessions["mag"]), "--cal", str(sessions["mag"]),
                       "-o", str(tmp_path / "x.mcap"))
    assert code == 1 and "not a text (JSON) calibration file" in err


def test_noise_command(run_main, sim, tmp_path):
    sess = sim.simulate("static", seed=3, duration=120.0)
    raw = sim.write_raw_mcap(sess, tmp_path / "static.mcap")
    out = tmp_path / "noise.json"
    code, _, err = run_main("calibrate", "noise", str(raw), "-o", str(out))
    assert code == 0, err
    d = json.loads(out.read_text())
    assert d["format"] == "headmon-noise" and d["device_id"] == "SIM-00000003"
    assert len(d["sensors"]["gyro"]["kurtosis"]) == 3
    f = d["filter"]
    assert len(f["gyro_noise_var"]) == 3 and f["sample_rate_hz"] == 100.0
    # the fusion stage reads it
    from headmon.fuse.core import FuseParams
    from headmon.fuse.files import params_with_noise
    params_with_noise(FuseParams(method="kalman"), d)
    code, _, err = run_main("calibrate", "noise", str(raw), "-o", str(out), "--min-duration-s", "600")
    assert code == 1 and "needs at least 600 s" in err


def test_table_4_1_check(run_main, sim, tmp_path):
    """Six-pose on a levelled fixture, then the thesis's 45 deg validation pose of the same device."""
    from headmon.simulate.base import PoseScenario, PoseSequence, pose_up
    from headmon.simulate.session import Session

    seed = 11
    six = sim.write_raw_mcap(sim.fixture_session(seed, turns=False), tmp_path / "six.mcap")
    seq = PoseSequence(pose_up([-1.0, -1.0, 0.0], 0.7), p0=(0, 0, 0.75))
    seq.hold("pose-45", 30.0)
    sc = PoseScenario(seq, rate_hz=100.0)
    sc.name = sc.stream_name = "validation-45"
    sc.meta = {}
    val = sim.write_raw_mcap(Session(sc, seed=seed), tmp_path / "pose45.mcap")
    cal = tmp_path / "cal.json"
    assert run_main("calibrate", "fit", "--method", "six-pose", str(six), "-o", str(cal))[0] == 0
    code, out, err = run_main("calibrate", "check", str(val), "--cal", str(cal), "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["error_pct"][0] <= 0.1 and r["error_pct"][1] <= 0.1 and r["error_pct"][2] is None
    assert abs(r["post_error_mg"][2]) <= 1.0
    assert max(r["pre_error_pct"][:2]) > 1.0       # the nominal sensitivities are a few % off
    code, out, _ = run_main("calibrate", "check", str(val), "--cal", str(cal))
    assert code == 0 and out.splitlines()[0].split() == ["axis", "X", "Y", "Z"] and "n/a" in out
