"""Real ear-worn walking (tests/data/eargait): cadence, and walking recognised by a model
trained only on simulated data.

The hearing-aid frame is mapped onto FLU by :func:`headmon.classify.tilt.mount_rotation`
(up = mean specific force, forward = main horizontal axis of the step-band acceleration),
the 200 Hz recordings are decimated to the headmon device's 100 Hz, and headmon.fuse (VQF,
6-axis) removes gravity. Every walking bout of the data set is a walk down a corridor, a
180-degree turn (about 2 s at 60-85 deg/s) and the walk back.

The model is trained on the simulator's data only (its default window features, 2 s
windows); nothing of the eargait data is used to fit it.
"""
from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from headmon import quat as Q
from headmon.classify.features import FeatureParams, extract
from headmon.classify.model import predict
from headmon.classify.tilt import gravity_free, load_eargait, mount_rotation

EAR = Path(__file__).resolve().parents[1] / "data" / "eargait"
RECORDINGS = list(itertools.product(["slow", "normal", "fast"], ["left", "right"]))


@pytest.fixture(scope="module")
def ear():
    from headmon.fuse import FuseParams, fuse

    out = {}
    for speed, side in RECORDINGS:
        r = load_eargait(EAR, speed, side)
        acc = signal.decimate(r["accel"], 2, axis=0, zero_phase=True)
        gyr = signal.decimate(r["gyro"], 2, axis=0, zero_phase=True)
        t = r["t_ns"][::2]
        m = mount_rotation(acc, r["fs"] / 2)
        fz = fuse(t, Q.rotate(m, gyr), Q.rotate(m, acc), None, params=FuseParams(use_mag=False))
        out[speed, side] = {"t_ns": fz.log_time, "accel_world": fz.accel_world, "gyro": fz.imu_filtered["gyro"],
                            "quat": fz.orientation, "bouts_ns": [(r["t_ns"][a], r["t_ns"][b]) for a, b in r["bouts"]],
                            "raw": r, "mount": m}
    return out


def bout_windows(w, bouts_ns):
    inb = np.zeros(len(w["window"]), bool)
    for a, b in bouts_ns:
        inb |= (w["t_start_ns"] >= a) & (w["t_end_ns"] <= b)
    return inb


def test_cadence_agrees_with_the_step_rate_in_the_spectrum(ear):
    """Per bout: the median of the windows' cadence_spm (autocorrelation, 2 s windows) vs
    60 x the frequency of the highest peak of the bout's vertical-acceleration spectrum in
    0.8-3.5 Hz (Welch, 4 s segments, 0.003 Hz bins). And left vs right ear, two sensors."""
    med = {}
    for key, d in ear.items():
        w, _ = extract(d["t_ns"], d["accel_world"], d["gyro"], d["quat"])
        per_bout = []
        for a, b in d["bouts_ns"]:
            sel = (w["t_start_ns"] >= a) & (w["t_end_ns"] <= b)
            s = (d["t_ns"] >= a) & (d["t_ns"] < b)
            az = d["accel_world"][s, 2]
            f, P = signal.welch(az - az.mean(), fs=100.0, nperseg=400, nfft=2**15)
            band = (f > 0.8) & (f < 3.5)
            spectral = 60 * f[band][np.argmax(P[band])]
            cad = np.median(w["cadence_spm"][sel])
            assert cad == pytest.approx(spectral, rel=0.03), (key, a)
            per_bout.append(cad)
        med[key] = np.median(per_bout)
    for speed in ("slow", "normal", "fast"):
        assert med[speed, "left"] == pytest.approx(med[speed, "right"], rel=0.02)
    assert 90 < med["slow", "left"] < med["normal", "left"] < med["fast", "left"] < 130


def test_tilt_estimate_matches_fuse(ear):
    """The simple tilt estimate gives the same vertical acceleration as headmon.fuse."""
    d = ear["normal", "left"]
    r = d["raw"]
    acc = signal.decimate(r["accel"], 2, axis=0, zero_phase=True)
    gyr = signal.decimate(r["gyro"], 2, axis=0, zero_phase=True)
    aw, _, _, m = gravity_free(acc, gyr, 100.0)
    np.testing.assert_allclose(Q.rotate(m, [0, 0, 1.0]), Q.rotate(d["mount"], [0, 0, 1.0]), atol=1e-9)
    a, b = d["bouts_ns"][0]
    s = (d["t_ns"] >= a) & (d["t_ns"] < b)
    assert np.corrcoef(aw[s, 2], d["accel_world"][s, 2])[0, 1] > 0.99
    # gravity is gone: the vertical acceleration averages to ~0 over a bout
    assert abs(np.mean(d["accel_world"][s, 2])) < 0.15


@pytest.fixture(scope="module")
def sim_record():
    from headmon.classify.simdata import simulated_session

    return simulated_session(seed=1, subjects=8, source="pipeline")


def _walk_share(ear, model, params, smooth=0):
    n = k = 0
    for d in ear.values():
        w, e = extract(d["t_ns"], d["accel_world"], d["gyro"], d["quat"], params)
        lab = np.asarray(predict(model, w, e, smooth=smooth)["label"])[bout_windows(w, d["bouts_ns"])]
        n += np.sum(lab == "walk")
        k += lab.size
    return n / k, k


def test_real_walking_is_walking_for_a_model_trained_on_simulated_data(ear, sim_record, capsys):
    """Full covariance (eq. 23, the default) and naive Bayes. With the full covariance the
    figure depends on the simulated cohort it was trained on (2 s windows, simulation seeds
    1-6: 0.87-0.97; seed 1, used here: 0.968): the real fast walkers bounce more than most
    simulated ones, and a cohort without a vigorous walker calls some of their windows
    running. Naive Bayes, which does not carry the simulator's feature correlations over to
    another device, gave 0.978-0.986 for every one of those seeds."""
    from headmon.classify.train import build_dataset, train_supervised

    six = ["walk", "run", "sprint", "bike", "drive", "jump"]
    figures = {}
    for window_s in (4.0, 2.0):
        p = replace(FeatureParams(), window_s=window_s)
        ds = build_dataset([sim_record], p)
        train = ds.subset(np.isin(ds.windows["label"], six))
        model = train_supervised(train)
        nb = train_supervised(train, covariance="diag")
        figures[window_s] = (_walk_share(ear, model, p), _walk_share(ear, model, p, smooth=1), _walk_share(ear, nb, p))
    with capsys.disabled():
        for wnd, ((raw, n), (sm, _), (nbr, _)) in figures.items():
            print(f"\neargait walking-bout windows ({wnd:g} s, {n}): walk {raw:.3f}, with +-1 window smoothing {sm:.3f},"
                  f" naive Bayes {nbr:.3f}")
    # the thesis's 2 s windows, raw (no smoothing): a whole window can be inside the bout's
    # 180-degree turn (60-85 deg/s, little and irregular vertical acceleration); the
    # simulator's walks turn too, so such windows are walking to the model (issue 8: >= 95 %)
    assert figures[2.0][0][0] >= 0.95 and figures[2.0][2][0] >= 0.95
    # 4 s windows: the turns share their window with steps
    assert figures[4.0][0][0] >= 0.95 and figures[4.0][2][0] >= 0.95


def test_real_walking_is_walking_for_the_built_in_default_model(ear, capsys):
    """headmon-default (trained on simulated subjects only, see headmon.classify.default_model)
    on every walking bout of the six recordings, 2 s windows, no smoothing (0.982, 278 windows;
    printed: the README's figure)."""
    from headmon.classify.model import DEFAULT_MODEL, load_model

    share, n = _walk_share(ear, load_model(DEFAULT_MODEL), FeatureParams())
    with capsys.disabled():
        print(f"\neargait walking-bout windows (2 s, {n}), {DEFAULT_MODEL}: walk {share:.3f}")
    assert n > 250 and share >= 0.95


SINGLE_BOUT = EAR / "aligned_calibrated_earframe_50Hz_walking_data_single_walkingbout.csv"
# its columns: n_samples (a 50 Hz counter), acc_pa/ml/si (m/s^2), gyr_pa/ml/si (deg/s), side.
# The ear frame (pa, ml, si) reads -9.8 m/s^2 on si at rest (si points down). It is eargait's
# "ear body frame", not a right-handed one (its ML axis points lateral on each ear and its yaw
# rate has the other sign; the README's recipe fixes that per ear, tests/calibrate/
# test_pair_eargait.py), but on both ears its rates about the two horizontal axes explain how
# its gravity direction turns, and the features are world-vertical and world-horizontal
# magnitudes, so here the axes are ingested as they are (--trust-units: ingest's gyroscope
# consistency test refuses the mirrored yaw rate otherwise).
SINGLE_BOUT_COLUMNS = "time=n_samples@samples,accel=acc_pa;acc_ml;acc_si@m/s^2,gyro=gyr_pa;gyr_ml;gyr_si@deg/s"


def test_the_single_walking_bout_is_walking_through_the_command_line(tmp_path, run_main):
    """The data set's 50 Hz ear-frame CSV (one 16 s bout, both ears) through the CLI: ingest
    (--columns), fuse --no-mag, classify predict without --model: every window but at most 5 %
    is walk. The thesis's Table 5.1 Gaussians call the same windows running (and warn)."""
    import pyarrow.parquet as pq

    lines = SINGLE_BOUT.read_text().splitlines()
    share = {}
    for side in ("left", "right"):
        part = tmp_path / f"{side}.csv"  # one ear per file: ingest takes one recording at a time
        part.write_text("\n".join([lines[0]] + [r for r in lines[1:] if r.endswith("," + side)]) + "\n")
        raw, fused = tmp_path / f"{side}.raw.mcap", tmp_path / f"{side}.fused.mcap"
        for argv in (("ingest", part, "--columns", SINGLE_BOUT_COLUMNS, "--rate", "50", "--trust-units", "-o", raw),
                     ("fuse", raw, "--no-mag", "-o", fused),
                     ("classify", "predict", fused, "-o", tmp_path / f"{side}.parquet"),
                     ("classify", "predict", fused, "--model", "thesis-table-5.1", "-o", tmp_path / f"{side}.t51.parquet")):
            code, _, err = run_main(*argv)
            assert code == 0, (argv, err)
        assert "Warning:" in err and "thesis-table-5.1" in err
        for m in ("", ".t51"):
            lab = pq.read_table(tmp_path / f"{side}{m}.parquet").column("label").to_pylist()
            share.setdefault(m, []).extend(lab)
    default, thesis = np.array(share[""]), np.array(share[".t51"])
    assert default.size == 16  # 2 x 16 s in 2 s windows
    assert np.mean(default == "walk") >= 0.95, default.tolist()
    assert np.mean(thesis == "run") >= 0.9, thesis.tolist()
