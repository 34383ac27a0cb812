"""The magnetometer through the whole simulated chain, as `make demo` runs it.

`headmon simulate calibration` + `simulate skate` (seed 1) -> `headmon ingest` -> `calibrate fit`
six-pose, turntable, mag -> `calibrate apply` on the skating session and the rotation session.

- The recommended mag fit (the multi-pose part, whose still poses span the sphere, together
  with the thesis's rotation session) is a full ellipsoid: on the skating session the
  calibrated field norm equals the simulator's local field (truth.json ``earth_field_enu_uT``,
  54.5 uT) within 2 % with ``--field-ut``, and within the nominal sensitivities' geometric-mean
  gain error (<= 3 %) without it; the tilt-compensated heading follows the truth within 2 deg
  RMS on the rotation session.
- The rotation session alone (one rotation axis, thesis §4.1.3) fits only the plane: it warns,
  records it in the file, and leaves the calibrated z exactly as before (nominal, or the
  previous full fit, whose correct field norm then survives).
"""
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon import quat
from headmon.calibrate import compass_heading
from headmon.mcapio import StageFile

SEED = 1


@pytest.fixture(scope="module")
def chain(tmp_path_factory, run_main_ok):
    """Simulated sessions ingested, and accel + gyro calibrated (cal-ag.json), as the demo does."""
    d = tmp_path_factory.mktemp("magchain")
    cli = run_main_ok
    cli("-q", "simulate", "calibration", "-o", d / "C", "--seed", SEED)
    cli("-q", "simulate", "skate", "-o", d / "S", "--seed", SEED)
    for part in ("six-pose", "turntable", "mag", "multi-pose"):
        cli("-q", "ingest", d / "C" / part / "sd", "-o", d / f"cal-{part}.raw.mcap")
    cli("-q", "ingest", d / "S" / "sd", "-o", d / "skate.raw.mcap")
    cli("-q", "calibrate", "fit", "--method", "six-pose", d / "cal-six-pose.raw.mcap", "-o", d / "cal-ag.json")
    cli("-q", "calibrate", "fit", "--method", "turntable", d / "cal-turntable.raw.mcap",
        "--reference", d / "C" / "turntable" / "truth.parquet", "--update", d / "cal-ag.json")
    truth = json.loads((d / "C" / "mag" / "truth.json").read_text())
    E = np.array(truth["earth_field_enu_uT"])
    tr = pq.read_table(d / "C" / "mag" / "truth.parquet").to_pydict()
    q = np.column_stack([tr[f"quat_{c}"] for c in "wxyz"])
    decl = np.degrees(np.arctan2(E[0], E[1]))
    true_heading = (90 - np.degrees(quat.to_rpy(q)[:, 2]) - decl) % 360
    return {"dir": d, "field": float(np.linalg.norm(E)), "true_heading": true_heading}


def _fit_apply(run_main, chain, name, *sessions, field=None, base="cal-ag.json"):
    d = chain["dir"]
    cal = d / f"{name}.json"
    cal.write_text((d / base).read_text())
    extra = ["--field-ut", field] if field is not None else []
    code, _, err = run_main("calibrate", "fit", "--method", "mag", *[d / s for s in sessions], "--update", cal,
                       *extra)
    assert code == 0, err
    out = {}
    for s in ("skate", "cal-mag"):
        dst = d / f"{name}-{s}.imu.mcap"
        code, _, e2 = run_main("calibrate", "apply", d / f"{s}.raw.mcap", "--cal", cal, "-o", dst)
        assert code == 0, e2
        out[s] = StageFile(dst).read("/imu")
    return json.loads(cal.read_text()), out, err


def _heading_rms(chain, imu):
    """Tilt-compensated heading of the calibrated mag vs the truth, deg RMS (calibrated accel for tilt)."""
    e = (compass_heading(imu["accel"], imu["mag"]) - chain["true_heading"] + 180) % 360 - 180
    return float(np.sqrt(np.mean(e ** 2)))


def test_full_ellipsoid_gives_the_local_field(run_main, chain):
    F = chain["field"]
    cal, imu, err = _fit_apply(run_main, chain, "full", "cal-multi-pose.raw.mcap", "cal-mag.raw.mcap", field=F)
    m = cal["sensors"]["mag"]
    assert cal["fit_quality"]["mag"]["fit"] == "ellipsoid" and m["observed"] == "3-D"
    assert "one axis only" not in err
    norm = np.linalg.norm(imu["skate"]["mag"], axis=1)
    assert abs(np.mean(norm) / F - 1) <= 0.02
    assert np.percentile(np.abs(norm / F - 1), 99) <= 0.03      # per sample: noise (0.3 uT) only
    assert _heading_rms(chain, imu["cal-mag"]) <= 2.0
    # the thesis's check against the gyro ran on the rotation session (the multi-pose one has no level turn)
    hc = {h["session"].rsplit("/", 1)[-1]: h for h in cal["fit_quality"]["mag"]["heading_check"]}
    assert "skipped" in hc["cal-multi-pose.raw.mcap"]
    assert hc["cal-mag.raw.mcap"]["calibrated_vs_gyro_rms_deg"] <= 2.0


def test_full_ellipsoid_without_field_keeps_the_nominal_scale(run_main, chain):
    F = chain["field"]
    cal, imu, _ = _fit_apply(run_main, chain, "nominal", "cal-multi-pose.raw.mcap")
    norm = np.linalg.norm(imu["skate"]["mag"], axis=1)
    fitted = cal["sensors"]["mag"]["field_uT"]
    # the norm is the ellipsoid's mean radius: constant, and as right as the nominal sensitivities (sd 3 % per axis)
    assert abs(np.mean(norm) - fitted) <= 0.2 and np.std(norm) <= 0.5
    assert abs(fitted / F - 1) <= 0.03
    assert _heading_rms(chain, imu["cal-mag"]) <= 2.0


def test_planar_session_fits_the_plane_only(run_main, chain):
    raw = {s: StageFile(chain["dir"] / f"{s}.raw.mcap").read("/imu") for s in ("skate", "cal-mag")}
    cal, imu, err = _fit_apply(run_main, chain, "planar", "cal-mag.raw.mcap")
    m = cal["sensors"]["mag"]
    assert "Warning:" in err and "one axis only" in err and "sensor z axis" in err
    assert cal["fit_quality"]["mag"]["fit"] == "planar ellipse"
    assert m["observed"] == "plane" and m["unobservable_axis"] == "z" and m["unobservable_kept"].startswith("nominal")
    assert m["bias"][2] == 0.0 and m["matrix"][2] == [0.0, 0.0, 1.0]
    # z untouched: the calibrated z reading is the raw one, sample for sample (to imu.mcap's
    # stored step, 2^-8 uT: Imu.msg)
    for s in ("skate", "cal-mag"):
        assert np.abs(imu[s]["mag"][:, 2] - raw[s]["mag"][:, 2]).max() <= 2**-9
    # the vertical field is not removed (the bug: z offset = the session's mean z, norm ~20 uT)
    assert np.mean(np.abs(imu["skate"]["mag"][:, 2])) > 30.0
    assert _heading_rms(chain, imu["cal-mag"]) <= 2.0
    hc = cal["fit_quality"]["mag"]["heading_check"][0]
    assert hc["calibrated_vs_gyro_rms_deg"] <= 2.0 < hc["raw_vs_gyro_rms_deg"]


def test_planar_update_keeps_a_previous_full_fit(run_main, chain):
    F = chain["field"]
    full, imu_full, _ = _fit_apply(run_main, chain, "full2", "cal-multi-pose.raw.mcap", field=F)
    cal, imu, err = _fit_apply(run_main, chain, "full2-planar", "cal-mag.raw.mcap", base="full2.json")
    m = cal["sensors"]["mag"]
    assert "one axis only" in err and m["unobservable_kept"].startswith("the previous magnetometer calibration")
    assert m["field_uT"] == pytest.approx(F)
    # calibrated z exactly as the full fit gives it; the field norm stays right; heading as good
    np.testing.assert_allclose(imu["skate"]["mag"][:, 2], imu_full["skate"]["mag"][:, 2], atol=1e-9)
    norm = np.linalg.norm(imu["skate"]["mag"], axis=1)
    assert abs(np.mean(norm) / F - 1) <= 0.02
    assert _heading_rms(chain, imu["cal-mag"]) <= 2.0


def test_the_heading_check_uses_the_sensors_the_registry_names(chain, monkeypatch):
    """CALIBRATION_METHODS["mag"].uses_calibration picks what of --update's file the fit uses: the
    accel and gyro calibration for the thesis's heading check against the gyroscope."""
    import dataclasses

    from headmon.calibrate.files import CALIBRATION_METHODS, fit_file, load_calibration

    d = chain["dir"]
    base = load_calibration(d / "cal-ag.json")
    sessions = [d / "cal-multi-pose.raw.mcap", d / "cal-mag.raw.mcap"]
    with_cal = fit_file("mag", sessions, base=base).sensors["mag"].fit_quality
    assert with_cal["heading_check_uses"] == "the accel/gyro calibration being updated"
    monkeypatch.setitem(CALIBRATION_METHODS, "mag", dataclasses.replace(CALIBRATION_METHODS["mag"], uses_calibration=()))
    without = fit_file("mag", sessions, base=base).sensors["mag"].fit_quality
    assert without["heading_check_uses"].startswith("uncalibrated accel/gyro")
    # the gyroscope's heading without its calibration (the thesis's 5-13 deg/s biases, gains) is another
    rms = lambda fq: [c["calibrated_vs_gyro_rms_deg"] for c in fq["heading_check"] if "skipped" not in c]  # noqa: E731
    assert rms(with_cal) and rms(with_cal) != rms(without)


def test_planar_fit_with_a_nan_up_keeps_the_centre_uncorrected():
    """An ``up`` with NaN (a missing accelerometer row in the mean) cannot say which way the
    rotation axis points: the planar centre is then left as fitted, not made NaN (a split of
    mag_fit once turned this into 'non-finite values')."""
    import warnings

    from headmon.calibrate.mag import mag_fit
    rng = np.random.default_rng(1)
    th = np.linspace(0, 6 * np.pi, 3000)
    m = (np.stack([20 * np.cos(th), 20 * np.sin(th), np.full_like(th, -40.0)], 1) + [5, -3, 2]
         + rng.normal(0, 0.2, (len(th), 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = mag_fit(m, where="s")
        for up in ([np.nan, np.nan, np.nan], [0.1, np.nan, 9.8]):
            got = mag_fit(m, up=np.array(up), where="s")
            assert np.all(np.isfinite(got.bias))
            np.testing.assert_allclose(got.bias, plain.bias)
    np.testing.assert_allclose(plain.bias[:2], [5.0, -3.0], atol=0.05)
