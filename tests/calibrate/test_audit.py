"""Audit fixes: malformed calibration files, moving noise recordings, fused inputs, pose
mismatch in check, option ranges, unknown sensor ranges (CSV), nine multi-pose poses."""
import json
import warnings

import numpy as np
import pytest

from headmon.calibrate import Calibration, SensorCalibration, multi_pose
from headmon.calibrate.files import apply_file
from headmon.cli.main import main
from headmon.errors import DegenerateInput, HeadmonWarning, InputError
from headmon.mcapio import StageWriter

DEG = np.pi / 180
FERRARIS_COLUMNS = "time=n_samples@samples,gyro=gyr_x;gyr_y;gyr_z@deg/s,accel=acc_x;acc_y;acc_z@m/s^2"


def _write(path, a, g, m=None, fs=100.0, orientation=False, device=None):
    n = len(a)
    t = 1_600_000_000_000_000_000 + np.arange(n, dtype=np.int64) * int(1e9 / fs)
    with StageWriter(path, command="test") as w:
        mag = np.random.default_rng(9).normal([20, 0, -40], 0.3, (n, 3)) if m is None else m
        w.write("/imu", "Imu", t, sample_index=np.arange(n), accel=a, gyro=g, mag=mag)
        if orientation:
            w.write("/orientation", "Orientation", t, sample_index=np.arange(n),
                    orientation=np.tile([1.0, 0, 0, 0], (n, 1)), rpy=np.zeros((n, 3)))
        w.add_metadata("device", device or {"device_id": "HM-T", "sample_rate_hz": fs})
    return path


def _good_cal():
    return Calibration(device_id="HM-T", sensors={"accel": SensorCalibration("accel", "six-pose")}).to_dict()


@pytest.mark.parametrize("change,msg", [
    (lambda d: d.update(sensors="nope"), '"sensors" is str'),
    (lambda d: d["sensors"]["accel"].update(matrix=[[1, 0], [0, 1]]), "matrix is 2x2, expected 3x3"),
    (lambda d: d["sensors"].update(accel=[1, 2, 3]), "sensors.accel is list"),
    (lambda d: d["sensors"]["accel"].update(bias="x"), "bias is not numbers"),
    (lambda d: d["sensors"]["accel"].update(matrix=[[0, 0, 0]] * 3), "singular or near zero"),
    (lambda d: d["sensors"]["accel"].update(matrix=[[1, 0, 0], [0, 1, 0], [1, 0, 0]]), "singular or near zero"),
])
def test_malformed_calibration_named_in_one_line(run_main, tmp_path, change, msg):
    d = _good_cal()
    change(d)
    cal = tmp_path / "broken-cal.json"
    cal.write_text(json.dumps(d))
    with pytest.raises(InputError, match=msg):
        Calibration.from_dict(d, str(cal))
    raw = _write(tmp_path / "raw.mcap", np.tile([0, 0, 9.8], (200, 1)), np.zeros((200, 3)))
    for argv in (("calibrate", "show", str(cal)), ("calibrate", "apply", str(raw), "--cal", str(cal), "-o",
                                                     str(tmp_path / "imu.mcap"))):
        code, _, err = run_main(*argv)
        assert code == 1 and err.startswith("Error: ") and "broken-cal.json" in err and msg in err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "imu.mcap").exists()


def test_noise_refuses_a_moving_recording(run_main, tmp_path):
    fs, n = 100.0, 7000
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs
    still_a = np.tile([0, 0, 9.8], (n, 1)) + rng.normal(0, 0.02, (n, 3))
    still_g = rng.normal(0, 0.004, (n, 3))
    moving_g = still_g + np.stack([np.sin(2 * np.pi * 0.5 * t)] * 3, axis=1) * 2.0   # head turns, rad/s
    _write(tmp_path / "still.mcap", still_a, still_g)
    _write(tmp_path / "moving.mcap", still_a, moving_g)
    code, _, err = run_main("calibrate", "noise", str(tmp_path / "moving.mcap"), "-o", str(tmp_path / "n.json"))
    assert code == 1 and "not still" in err and "gyro" in err and "moving.mcap" in err
    assert not (tmp_path / "n.json").exists()
    code, _, err = run_main("calibrate", "noise", str(tmp_path / "still.mcap"), "-o", str(tmp_path / "n.json"))
    assert code == 0, err


def test_noise_minimum_duration_is_not_rounded(run_main, tmp_path):
    n = 5999                                          # 59.99 s at 100 Hz
    rng = np.random.default_rng(1)
    _write(tmp_path / "short.mcap", np.tile([0, 0, 9.8], (n, 1)) + rng.normal(0, 0.02, (n, 3)),
           rng.normal(0, 0.004, (n, 3)))
    code, _, err = run_main("calibrate", "noise", str(tmp_path / "short.mcap"), "-o", str(tmp_path / "n.json"))
    assert code == 1 and "59.99 s of data" in err and "at least 60 s" in err


def test_apply_refuses_a_fused_file(run_main, tmp_path):
    src = _write(tmp_path / "fused.mcap", np.tile([0, 0, 9.8], (300, 1)), np.zeros((300, 3)), orientation=True)
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(_good_cal()))
    for extra in ((), ("--force",)):
        code, _, err = run_main("calibrate", "apply", str(src), "--cal", str(cal), "-o", str(tmp_path / "o.mcap"),
                           *extra)
        assert code == 1 and "fused.mcap is already fused" in err and "before fuse" in err
    assert not (tmp_path / "o.mcap").exists()
    with pytest.raises(InputError, match="already fused"):
        apply_file(src, Calibration.from_dict(_good_cal()), tmp_path / "o.mcap")


def test_check_warns_when_the_pose_is_not_the_expected_one(run_main, tmp_path):
    rng = np.random.default_rng(2)
    a = np.tile([0, 0, 9.80665], (1000, 1)) + rng.normal(0, 0.01, (1000, 3))     # flat, z up
    src = _write(tmp_path / "flat.mcap", a, rng.normal(0, 0.001, (1000, 3)))
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(_good_cal()))
    code, _, err = run_main("calibrate", "check", str(src), "--cal", str(cal))      # default: the 45 deg pose
    assert code == 0 and "Warning:" in err and "90 deg from the expected pose" in err and "--expect-mg" in err
    code, out, err = run_main("calibrate", "check", str(src), "--cal", str(cal), "--expect-mg", "0,0,1000")
    assert code == 0 and "Warning" not in err


@pytest.mark.parametrize("argv,option", [
    (("fit", "--method", "six-pose", "--gravity", "0"), "--gravity"),
    (("fit", "--method", "mag", "--field-ut", "-50"), "--field-ut"),
    (("fit", "--method", "six-pose", "--min-still-s", "-1"), "--min-still-s"),
    (("fit", "--method", "six-pose", "--window-s", "0"), "--window-s"),
    (("apply", "--cal", "c.json", "--batch-size", "0"), "--batch-size"),
    (("noise", "--min-duration-s", "-1"), "--min-duration-s"),
])
def test_bad_option_values_rejected_at_parsing(run_main, tmp_path, argv, option):
    src = _write(tmp_path / "raw.mcap", np.tile([0, 0, 9.8], (200, 1)), np.zeros((200, 3)))
    code, _, err = run_main("calibrate", *argv, str(src), "-o", str(tmp_path / "out"))
    assert code == 2 and f"Invalid value for '{option}'" in err
    assert not (tmp_path / "out").exists()


def test_turntable_reference_that_is_not_parquet(run_main, tmp_path):
    src = _write(tmp_path / "tt.mcap", np.tile([0, 0, 9.8], (200, 1)), np.zeros((200, 3)))
    ref = tmp_path / "random.parquet"
    ref.write_bytes(np.random.default_rng(0).bytes(3000))
    code, _, err = run_main("calibrate", "fit", "--method", "turntable", str(src), "--reference", str(ref),
                       "-o", str(tmp_path / "c.json"))
    assert code == 1 and "random.parquet: not a readable Parquet reference file" in err
    assert len(err.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def ferraris_mcap(tmp_path_factory, real_data):
    csv = real_data / "imucal" / "example_ferraris_session.csv"
    out = tmp_path_factory.mktemp("ferr") / "ferr.mcap"
    main(["-q", "ingest", str(csv), "--columns", FERRARIS_COLUMNS, "--rate", "102.4", "-o", str(out)])
    return out, csv


@pytest.mark.parametrize("regions", [False, True])
def test_ferraris_cli_on_a_csv_session_agrees_with_the_library(run_main, tmp_path, ferraris_mcap, real_data, regions):
    """CSV ingest says no sensor range: no false saturation at 895 deg/s (the thesis board's 300
    deg/s is not assumed), and the CLI result equals the library's (tests/calibrate/test_imucal.py)
    on the same numbers within float32-free round-off: gains rtol 1e-6, biases 1e-6 m/s^2 / rad/s."""
    from headmon.calibrate import ferraris
    mcap, csv = ferraris_mcap
    listed = real_data / "imucal" / "example_ferraris_session_list.json"
    out = tmp_path / "c.json"
    extra = ["--regions", str(listed)] if regions else []
    code, _, err = run_main("calibrate", "fit", "--method", "ferraris", str(mcap), "-o", str(out),
                       "--imucal-bias", "--rotation-deg", "-360", *extra)
    assert code == 0, err
    cli = Calibration.from_json(out.read_text())
    d = np.loadtxt(csv, delimiter=",", skiprows=1)
    reg = {k: (v["start"], v["end"]) for k, v in json.loads(listed.read_text()).items()} if regions else None
    lib_a, lib_g = ferraris(d[:, 4:7], d[:, 1:4] * DEG, 102.4, reg, rotation_rad=-2 * np.pi, local_bias=False)
    for mine, lib in ((cli.sensors["accel"], lib_a), (cli.sensors["gyro"], lib_g)):
        np.testing.assert_allclose(mine.matrix, lib.matrix, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(mine.bias, lib.bias, rtol=1e-6, atol=1e-9)


def test_clipped_gyro_is_still_found_without_a_sensor_range(run_main, tmp_path):
    n = 3000
    rng = np.random.default_rng(3)
    g = rng.normal(0, 0.003, (n, 3))
    t = np.arange(n) / 100
    g[:, 2] = np.clip(g[:, 2] + 12 * np.sin(2 * np.pi * 0.2 * t), -5.2, 5.2)     # clipped at 5.2 rad/s
    a = np.tile([0, 0, 9.8], (n, 1)) + rng.normal(0, 0.01, (n, 3))
    src = _write(tmp_path / "clip.mcap", a, g)
    code, _, err = run_main("calibrate", "fit", "--method", "ferraris", str(src), "-o", str(tmp_path / "c.json"))
    assert code == 1 and "looks saturated on axis z" in err and "flat top" in err


def test_multi_pose_accepts_nine_poses_with_a_warning(synth, truth):
    r = synth.random_pose_session(truth, n_poses=9, seed=4)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        acc, _ = multi_pose(r["accel"], r["gyro"], r["fs"])
    assert acc.fit_quality["pose_samples"] and len(acc.fit_quality["pose_samples"]) == 9
    assert any(issubclass(w.category, HeadmonWarning) and "fewer than 12" in str(w.message) for w in caught)
    r = synth.random_pose_session(truth, n_poses=12, seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HeadmonWarning)
        multi_pose(r["accel"], r["gyro"], r["fs"])
    with pytest.raises(DegenerateInput, match="at least 9"):
        multi_pose(*(synth.random_pose_session(truth, n_poses=8, seed=4)[k] for k in ("accel", "gyro", "fs")))


def test_flat_top_check_does_not_mistake_quantisation_or_silence_for_clipping():
    from headmon.calibrate.static import check_flat_top

    rng = np.random.default_rng(5)
    n = 6000
    poses = np.repeat(rng.normal(0, 5, (6, 3)), n // 6, axis=0)          # six still poses, m/s^2
    quiet = poses + rng.normal(0, 0.01, (n, 3))
    check_flat_top(np.round(quiet / 0.0765) * 0.0765, "accelerometer")   # 7.8 mg steps: most readings repeat
    check_flat_top(poses, "accelerometer")                               # no noise at all: every pose is flat
    coarse = np.round(quiet / 0.02) * 0.02                               # some repeats, some changes
    check_flat_top(coarse, "accelerometer")
    clipped = coarse.copy()
    clipped[3000:3040, 1] = clipped[:, 1].max() + 1.0                    # 40 samples pinned at a new extreme
    with pytest.raises(DegenerateInput, match="saturated on axis y"):
        check_flat_top(clipped, "accelerometer")
