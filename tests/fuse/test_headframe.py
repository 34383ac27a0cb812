"""fuse --head-frame: the sensor-to-head rotation found from the recording, and stats, classify
and the report in head axes, through the commands a user runs (simulate, ingest, fuse, stats).

The simulated subjects wear the sensor ``--wear-offset PITCH,YAW`` off (an ideal device, so the
figures are the head frame's, not the uncalibrated sensor's scale and misalignment errors). The
truth is in head axes with ``headmon.simulate.activities.head_truth``: ``upright=True`` is the
frame auto defines (the head as held while still; the simulated heads are held a few degrees
nose down, which the anatomical frame keeps)."""
from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon import quat as Q
from headmon.fuse.headframe import HeadFrameAccumulator, estimate_head_frame, sensor_to_head
from headmon.mcapio import StageFile
from headmon.stats.core import N_MOTION, SIGNALS, head_signals

SD_TOL = 0.02          # the target: per-axis SDs within 2 % of the truth in head axes
ROT_TOL_DEG = 2.0      # and the rotation within 2 deg
INIT = 200             # fuse flags the first 2 s as initialising; stats leaves them out

# (seed, pitch, yaw): worn 5-10 deg off in pitch and in yaw
WORN = [(3, 8.0, -7.0), (5, -5.0, 10.0)]


def _sds(stats_path):
    rows = {r["signal"]: r for r in pq.read_table(stats_path).to_pylist() if r["scope"] == "all"}
    return np.array([rows[s]["sd"] for s in SIGNALS]), {r["frame"] for r in rows.values()}


@pytest.fixture(scope="module", params=WORN, ids=lambda w: f"pitch{w[1]:+g}-yaw{w[2]:+g}")
def worn(request, tmp_path_factory, run_main_ok):
    """A 5-minute walking session (one subject, still spans between the bouts) worn off, fused
    with and without --head-frame auto, and its statistics both ways."""
    seed, pitch, yaw = request.param
    d = tmp_path_factory.mktemp(f"worn{seed}")
    run_main_ok("-q", "simulate", "activities", "-o", d / "sim", "--seed", seed, "--subjects", 1, "--activities",
                "walk", "--duration", 300, "--wear-offset", f"{pitch},{yaw}", "--ideal")
    run_main_ok("-q", "ingest", d / "sim" / "sd", "-o", d / "s.raw.mcap")
    run_main_ok("-q", "fuse", d / "s.raw.mcap", "-o", d / "s.fused.mcap", "--head-frame", "auto")
    run_main_ok("-q", "fuse", d / "s.raw.mcap", "-o", d / "n.fused.mcap")
    run_main_ok("-q", "stats", d / "s.fused.mcap", "-o", d / "s.stats.parquet")
    run_main_ok("-q", "stats", d / "n.fused.mcap", "-o", d / "n.stats.parquet")
    from headmon.simulate import read_truth
    from headmon.simulate.activities import head_truth
    tr, tm = read_truth(d / "sim")
    return {"dir": d, "pitch": pitch, "yaw": yaw, "truth": tr, "meta": tm,
            "upright": head_truth(tr, tm, upright=True), "anatomical": head_truth(tr, tm)}


def _truth_sds(w, frame):
    h = w[frame]
    x = head_signals(h["gyro"], w["truth"]["accel_world"], h["quat"])[INIT:]
    return x.std(axis=0)


def test_simulated_offset_is_recorded(worn):
    off = worn["meta"]["wear_offset"]
    assert (off["pitch_deg"], off["yaw_deg"]) == (worn["pitch"], worn["yaw"])
    q = np.asarray(off["sensor_to_head"])
    assert np.allclose(np.degrees(Q.to_rpy(q[None]))[0], [0, worn["pitch"], worn["yaw"]], atol=1e-9)
    assert worn["meta"]["subjects"][0]["mount_quat_sensor_to_head"] == off["sensor_to_head"]


def test_the_rotation_is_found_within_2_deg(worn):
    hf = StageFile(worn["dir"] / "s.fused.mcap").metadata["fusion"]["head_frame"]
    assert hf["mode"] == "auto" and hf["confidence"] == "good" and hf["frame"] == "head (auto)"
    assert hf["vertical_source"] == "still" and hf["vertical_from_s"] >= 30 and hf["forward_from_s"] >= 60
    q = np.asarray(hf["sensor_to_head"])
    err = np.degrees(Q.angle_between(q[None], worn["upright"]["sensor_to_head"][None]))[0]
    assert err < ROT_TOL_DEG, (err, hf)
    # yaw against the offset as worn: the head's posture does not turn it
    assert abs(hf["yaw_deg"] - worn["yaw"]) < ROT_TOL_DEG
    # pitch against the offset as worn is off by the simulated head's own pitch while still
    # (the anatomical frame holds it a few degrees nose down): that is what "upright" takes out
    posture = worn["upright"]["posture_rpy_deg"][1]
    assert abs(hf["pitch_deg"] - (worn["pitch"] + posture)) < ROT_TOL_DEG
    assert 2 < posture < 6


def test_stats_sds_in_head_axes_are_within_2_percent_of_the_truth(worn):
    sd, frames = _sds(worn["dir"] / "s.stats.parquet")
    assert frames == {"head (auto)"}
    true = _truth_sds(worn, "upright")
    rel = sd[:N_MOTION] / true[:N_MOTION] - 1
    assert np.all(np.abs(rel) < SD_TOL), dict(zip(SIGNALS, np.round(100 * rel, 2)))


def test_without_the_head_frame_the_sds_are_off(worn):
    """The same recording in sensor axes misses the tolerance (so the test above can fail)."""
    sd, frames = _sds(worn["dir"] / "n.stats.parquet")
    assert frames == {"sensor"}
    true = _truth_sds(worn, "upright")
    rel = sd[:N_MOTION] / true[:N_MOTION] - 1
    assert np.max(np.abs(rel)) > SD_TOL, dict(zip(SIGNALS, np.round(100 * rel, 2)))
    assert sensor_to_head(StageFile(worn["dir"] / "n.fused.mcap").metadata) is None


def test_classify_and_report_say_the_frame(worn, run_main):
    d = worn["dir"]
    r = run_main("classify", "predict", d / "s.fused.mcap", "-o", d / "act.parquet", check=True)
    assert "head (auto) axes" in r.output
    meta = pq.read_schema(d / "act.parquet").metadata
    assert meta[b"frame"].decode() == "head (auto)"
    r = run_main("report", d / "s.fused.mcap", d / "s.stats.parquet", "-o", d / "r.html", check=True)
    html = (d / "r.html").read_text()
    assert "Axes of the statistics: head (auto)" in html and "estimated from the recording" in html


def test_no_walking_gives_a_warning_and_the_vertical_only(tmp_path, run_main):
    """Still spans but no gait (a drive): one warning line, the vertical estimated, yaw 0."""
    run_main("-q", "simulate", "activities", "-o", tmp_path / "sim", "--seed", 4, "--subjects", 1, "--activities",
             "drive", "--duration", 120, "--wear-offset", "6,8", "--ideal", check=True)
    run_main("-q", "ingest", tmp_path / "sim" / "sd", "-o", tmp_path / "raw.mcap", check=True)
    r = run_main("fuse", tmp_path / "raw.mcap", "-o", tmp_path / "fused.mcap", "--head-frame", "auto", check=True)
    lines = [ln for ln in r.err.splitlines() if "no walking" in ln and ln.startswith("Warning:")]
    assert len(lines) == 1 and "vertical only" in lines[0] and "yaw 0" in lines[0], r.err
    hf = StageFile(tmp_path / "fused.mcap").metadata["fusion"]["head_frame"]
    assert hf["confidence"] == "vertical only" and hf["forward_from_s"] == 0 and hf["vertical_from_s"] > 10
    assert hf["yaw_deg"] == pytest.approx(0, abs=0.5)   # forward: the sensor's +x laid level
    assert "no walking" in hf["note"]
    assert abs(hf["tilt_deg"] - 6) < 3                   # the worn pitch plus the seated head's own


def test_a_file_without_head_frame_metadata_reads_in_sensor_axes(tmp_path, run_main, real_data):
    """A fused file from before --head-frame (format version 2) goes through stats and classify
    as before, in sensor axes, and they say so."""
    import shutil
    for name in ("raw.mcap", "fused.mcap"):
        shutil.copy(real_data / "format_v2" / name, tmp_path / name)
    assert "head_frame" not in StageFile(tmp_path / "fused.mcap").metadata.get("fusion", {})
    r = run_main("stats", tmp_path / "fused.mcap", "-o", tmp_path / "stats.parquet", check=True)
    assert "axes: sensor (fused without a head frame" in r.output
    assert {row["frame"] for row in pq.read_table(tmp_path / "stats.parquet").to_pylist()} == {"sensor"}
    r = run_main("classify", "predict", tmp_path / "fused.mcap", "-o", tmp_path / "act.parquet", check=True)
    assert "sensor axes" in r.output
    assert pq.read_schema(tmp_path / "act.parquet").metadata[b"frame"].decode() == "sensor"


def test_head_frame_mount_is_the_identity_and_says_so(worn, run_main):
    d = worn["dir"]
    run_main("-q", "fuse", d / "s.raw.mcap", "-o", d / "m.fused.mcap", "--head-frame", "mount", check=True)
    meta = StageFile(d / "m.fused.mcap").metadata
    assert meta["fusion"]["head_frame"]["mode"] == "mount"
    assert np.allclose(sensor_to_head(meta), [1, 0, 0, 0])


def test_any_split_into_batches_gives_the_same_estimate():
    """The one-pass accumulator does not depend on how /imu is cut into batches."""
    rng = np.random.default_rng(0)
    n, fs = 6000, 100.0
    t = np.arange(n) / fs
    q = Q.from_rpy(np.radians([[2.0, 7.0, -4.0]]))[0]        # sensor -> head
    walk = (t > 20) & (t < 50)
    a_head = np.zeros((n, 3))
    a_head[walk, 0] = 1.5 * np.sin(2 * np.pi * 1.9 * t[walk])   # surge at the step rate
    a_head[walk, 2] = 2.0 * np.cos(2 * np.pi * 1.9 * t[walk])
    a_head[:, 2] += Q.GRAVITY
    acc = a_head @ Q.to_matrix(q) + 0.01 * rng.standard_normal((n, 3))   # head -> sensor
    gyr = 0.002 * rng.standard_normal((n, 3))
    whole = estimate_head_frame(acc, gyr, fs)
    parts = HeadFrameAccumulator(fs)
    for a, b in ((0, 7), (7, 1234), (1234, 1300), (1300, n)):
        parts.update(acc[a:b], gyr[a:b])
    split = parts.result()
    assert np.allclose(whole.sensor_to_head, split.sensor_to_head, atol=1e-12)
    assert np.degrees(Q.angle_between(np.asarray(whole.sensor_to_head)[None], q[None]))[0] < 0.3


def test_the_study_dataset_keeps_the_frame(worn):
    """The study's stats partition has the frame column, so a query can tell the axes apart."""
    from headmon.study.tables import stats_table
    assert set(stats_table(worn["dir"] / "s.stats.parquet")["frame"].to_pylist()) == {"head (auto)"}
    assert set(stats_table(worn["dir"] / "n.stats.parquet")["frame"].to_pylist()) == {"sensor"}
    assert stats_table(None).schema.field("frame").type == "string"


def test_no_still_span_takes_the_vertical_from_walking_and_says_so():
    """Walking throughout (no still window): the vertical is the mean accelerometer of the gait
    windows, with a warning; nothing at all (a sensor shaken about): sensor axes, with a warning."""
    rng = np.random.default_rng(1)
    n, fs = 6000, 100.0
    t = np.arange(n) / fs
    q = Q.from_rpy(np.radians([[0.0, 6.0, 9.0]]))[0]
    a_head = np.column_stack([1.5 * np.sin(2 * np.pi * 1.9 * t), 0.3 * np.sin(2 * np.pi * 0.95 * t),
                              Q.GRAVITY + 2.0 * np.cos(2 * np.pi * 1.9 * t)])
    acc = a_head @ Q.to_matrix(q) + 0.01 * rng.standard_normal((n, 3))
    gyr = 0.3 * rng.standard_normal((n, 3))
    hf = estimate_head_frame(acc, gyr, fs)
    assert hf.vertical_source == "gait" and hf.vertical_from_s >= 50
    assert hf.confidence == "fair" and hf.forward_from_s >= 50
    assert any("no upright still span" in w for w in hf.warnings) and len(hf.warnings) == 1
    assert np.degrees(Q.angle_between(np.asarray(hf.sensor_to_head)[None], q[None]))[0] < 0.5
    shaken = estimate_head_frame(3.0 * rng.standard_normal((n, 3)), gyr, fs)
    assert shaken.confidence == "none" and shaken.sensor_to_head == (1.0, 0.0, 0.0, 0.0)
    assert len(shaken.warnings) == 1 and "could not be estimated" in shaken.warnings[0]


def test_a_sensor_worn_far_from_upright_is_named():
    """Still, but the sensor's +z is 90 deg from up (an ear sensor without its --mount): no
    guess, one warning saying how far and what to give."""
    rng = np.random.default_rng(2)
    n, fs = 3000, 100.0
    acc = np.tile([Q.GRAVITY, 0.0, 0.0], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    hf = estimate_head_frame(acc, 0.002 * rng.standard_normal((n, 3)), fs)
    assert hf.confidence == "none" and hf.sensor_to_head == (1.0, 0.0, 0.0, 0.0)
    assert len(hf.warnings) == 1 and "90 deg from the sensor's +z" in hf.warnings[0]
    assert "--mount" in hf.warnings[0]
