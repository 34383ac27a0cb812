"""`calibrate fit --method mag-gyro`: the thesis's §4.1.3 magnetometer calibration against the
calibrated gyroscope's heading, through the CLI on `headmon simulate calibration` sessions.

The simulator's truth (truth.json ``sensor.mag``: ``m = S B + h``) gives what a level turn
about z can recover per horizontal axis:

- amplitude of axis j: ``H |S[j, :2]|`` (H the horizontal field): within 0.5 %;
- offset of axis j: ``h_j + ((S - I) v)_j``, v the vertical field in the sensor frame (the
  soft iron's coupling of the vertical field is a constant offset while the device stays
  level; the table's tilt is removed): within 0.3 uT;
- the start heading: the session's compass 130 deg less the declination, within 1 deg;

and the calibrated heading follows the true magnetic heading within 2 deg RMS. The z axis is
not observable in such a turn and stays as the calibration being updated has it.
"""
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon import quat
from headmon.errors import DegenerateInput

SEEDS = (1, 3)


@pytest.fixture(scope="module", params=SEEDS)
def sessions(request, tmp_path_factory):
    """Calibration sessions of one simulated device, ingested, with accel (six-pose) and gyro
    (turntable) calibrated as the demo does (cal-ag.json), and the truth of its magnetometer."""
    pytest.importorskip("headmon.simulate")
    from headmon.cli.main import main

    seed = request.param
    d = tmp_path_factory.mktemp(f"maggyro{seed}")

    def cli(*argv):
        try:
            main([str(a) for a in argv])
        except SystemExit as e:
            assert e.code == 0, argv

    cli("-q", "simulate", "calibration", "-o", d / "C", "--seed", seed)
    for part in ("six-pose", "turntable", "mag", "multi-pose"):
        cli("-q", "ingest", d / "C" / part / "sd", "-o", d / f"cal-{part}.raw.mcap")
    cli("-q", "calibrate", "fit", "--method", "six-pose", d / "cal-six-pose.raw.mcap", "-o", d / "cal-ag.json")
    cli("-q", "calibrate", "fit", "--method", "turntable", d / "cal-turntable.raw.mcap",
        "--reference", d / "C" / "turntable" / "truth.parquet", "--update", d / "cal-ag.json")
    truth = json.loads((d / "C" / "mag" / "truth.json").read_text())
    S = np.array(truth["sensor"]["mag"]["matrix"])
    h = np.array(truth["sensor"]["mag"]["hard_iron"])
    E = np.array(truth["earth_field_enu_uT"])
    tr = pq.read_table(d / "C" / "mag" / "truth.parquet").to_pydict()
    q = np.column_stack([tr[f"quat_{c}"] for c in "wxyz"])
    up = quat.rotate_inverse(q, np.array([0.0, 0.0, 1.0])).mean(axis=0)
    v = (quat.rotate_inverse(q, E) @ up).mean() * up            # the vertical field, sensor frame
    decl = np.degrees(np.arctan2(E[0], E[1]))
    return {"dir": d, "amplitude": np.hypot(E[0], E[1]) * np.hypot(S[:2, 0], S[:2, 1]),
            "offset": (h + (S - np.eye(3)) @ v)[:2], "start_heading": (130.0 - decl) % 360,
            "true_heading": (90 - np.degrees(quat.to_rpy(q)[:, 2]) - decl) % 360}


def _mag(path):
    return json.loads(path.read_text())["sensors"]["mag"], json.loads(path.read_text())["fit_quality"]["mag"]


def test_recovers_offsets_and_scales_of_the_simulated_device(run_main, sessions):
    d = sessions["dir"]
    out = d / "mg.json"
    code, _, err = run_main("calibrate", "fit", "--method", "mag-gyro", d / "cal-mag.raw.mcap",
                                 "--update", d / "cal-ag.json", "-o", out)
    assert code == 0, err
    assert "mag (mag-gyro" in err and "x/y gains" in err  # status lines go to stderr
    cal, q = _mag(out)
    assert cal["method"] == "mag-gyro"
    np.testing.assert_allclose(q["amplitude_uT"], sessions["amplitude"], rtol=0.005)
    np.testing.assert_allclose(q["offset_uT"], sessions["offset"], atol=0.3)
    assert cal["bias"][:2] == pytest.approx(q["offset_uT"])
    # the gains equalise the two axes' amplitudes (the thesis's per-axis scale)
    M = np.array(cal["matrix"])
    assert M[0, 0] * q["amplitude_uT"][0] == pytest.approx(M[1, 1] * q["amplitude_uT"][1], rel=1e-9)
    assert M[0, 0] / M[1, 1] == pytest.approx(sessions["amplitude"][1] / sessions["amplitude"][0], rel=0.005)
    assert M[0, 1] == M[1, 0] == 0.0
    assert abs((q["start_heading_deg"][0] - sessions["start_heading"] + 180) % 360 - 180) < 1.0
    # z not observable in a turn about z: kept nominal (no --update magnetometer calibration)
    assert M[2].tolist() == [0.0, 0.0, 1.0] and cal["bias"][2] == 0.0 and cal["unobservable_axis"] == "z"
    # heading: the tilt-compensated calibrated heading against the truth and the gyroscope
    (hc,) = [c for c in q["heading_check"] if "skipped" not in c]
    assert hc["calibrated_vs_gyro_rms_deg"] <= 2.0 < hc["raw_vs_gyro_rms_deg"]
    assert _heading_vs_truth(run_main, sessions, out) <= 2.0


def _heading_vs_truth(run_main, sessions, cal):
    from headmon.calibrate import compass_heading
    from headmon.mcapio import StageFile

    d = sessions["dir"]
    dst = d / f"{cal.stem}-mag.imu.mcap"
    code, _, err = run_main("calibrate", "apply", d / "cal-mag.raw.mcap", "--cal", cal, "-o", dst)
    assert code == 0, err
    imu = StageFile(dst).read("/imu")
    err = (compass_heading(imu["accel"], imu["mag"]) - sessions["true_heading"] + 180) % 360 - 180
    return float(np.sqrt(np.mean(err ** 2)))


def test_keeps_z_of_the_calibration_it_updates_and_compares_with_the_ellipsoid(run_main, sessions):
    d = sessions["dir"]
    ell = d / "ellipsoid.json"
    code, _, err = run_main("calibrate", "fit", "--method", "mag", d / "cal-multi-pose.raw.mcap", d / "cal-mag.raw.mcap",
                            "--update", d / "cal-ag.json", "-o", ell)
    assert code == 0, err
    out = d / "mg-on-ellipsoid.json"
    code, _, err = run_main("calibrate", "fit", "--method", "mag-gyro", d / "cal-mag.raw.mcap", "--update", ell, "-o", out)
    assert code == 0, err
    prior, _ = _mag(ell)
    cal, q = _mag(out)
    # x and y come from the turn alone: the same offsets as without a prior
    np.testing.assert_allclose(q["offset_uT"], sessions["offset"], atol=0.3)
    # z: the ellipsoid's row, and the same z reading for any raw value
    M, Mp = np.array(cal["matrix"]), np.array(prior["matrix"])
    np.testing.assert_array_equal(M[2], Mp[2])
    raw = np.array([[30.0, -10.0, -40.0], [-5.0, 20.0, 60.0]])
    np.testing.assert_allclose((raw - cal["bias"]) @ M[2], (raw - prior["bias"]) @ Mp[2], atol=1e-9)
    # scale: the horizontal field as the ellipsoid (54.5-ish uT total) reads it
    assert q["scale_from"].startswith("the horizontal field as read through")
    # both methods give the heading within 2 deg on the thesis's rotation session
    assert _heading_vs_truth(run_main, sessions, ell) <= 2.0
    assert _heading_vs_truth(run_main, sessions, out) <= 2.0


def test_a_session_without_a_level_turn_is_one_clear_error(run_main, sessions):
    d = sessions["dir"]
    out = d / "none.json"
    code, _, err = run_main("calibrate", "fit", "--method", "mag-gyro", d / "cal-multi-pose.raw.mcap",
                            "--update", d / "cal-ag.json", "-o", out)
    assert code == 1 and not out.exists()
    last = err.strip().splitlines()[-1]
    assert last.startswith("Error:") and "no level turn about z" in last, err


def test_uncalibrated_gyro_is_warned(run_main, sessions):
    d = sessions["dir"]
    code, _, err = run_main("calibrate", "fit", "--method", "mag-gyro", d / "cal-mag.raw.mcap", "-o", d / "nogyro.json")
    assert code == 0 and "not calibrated" in err, err


def _turn(n=3000, seed=0):
    """A level turn through 1.5 circles: gyro heading h, readings m = g (cos, sin)(psi0 + h) + o."""
    rng = np.random.default_rng(seed)
    h = np.linspace(0.0, 540.0, n)
    psi = np.radians(47.0 + h)
    m = np.column_stack([18.0 * np.cos(psi) + 7.0, 16.5 * np.sin(psi) - 3.0, np.full(n, -50.0)])
    return m + rng.normal(0, 0.3, m.shape), h


def test_arrays_known_answer_and_two_sessions_with_their_own_start():
    from headmon.calibrate.mag import mag_gyro_fit

    m, h = _turn()
    sc = mag_gyro_fit(m, h)
    q = sc.fit_quality
    np.testing.assert_allclose(q["amplitude_uT"], [18.0, 16.5], rtol=2e-3)
    np.testing.assert_allclose(q["offset_uT"], [7.0, -3.0], atol=0.05)
    assert q["start_heading_deg"][0] == pytest.approx(47.0, abs=0.2)
    k = np.sqrt(18.0 * 16.5)
    np.testing.assert_allclose(np.diag(sc.matrix)[:2], [k / 18.0, k / 16.5], rtol=2e-3)
    assert sc.residuals["heading_vs_gyro_rms_deg"] < 1.0
    # a second turn started elsewhere (its gyro heading starts at 0 too): same device, same answer
    m2, h2 = _turn(seed=1)
    m2 = np.column_stack([18.0 * np.cos(np.radians(200.0 + h2)) + 7.0, 16.5 * np.sin(np.radians(200.0 + h2)) - 3.0,
                          m2[:, 2]])
    both = mag_gyro_fit(np.concatenate([m, m2]), np.concatenate([h, h2]), session=np.repeat([0, 1], len(h)))
    np.testing.assert_allclose(both.fit_quality["offset_uT"], [7.0, -3.0], atol=0.05)
    np.testing.assert_allclose(both.fit_quality["start_heading_deg"], [47.0, 200.0], atol=0.2)


def test_arrays_mirrored_axis_is_refused():
    from headmon.calibrate.mag import mag_gyro_fit

    m, h = _turn()
    m[:, 1] = -m[:, 1]
    with pytest.raises(DegenerateInput, match="opposite way"):
        mag_gyro_fit(m, h)
