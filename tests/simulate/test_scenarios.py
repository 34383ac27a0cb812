"""Each scenario's motion is what the thesis describes (and what the downstream stages need)."""
import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks

from headmon import quat as Q
from headmon.quat import GRAVITY
from headmon.simulate import simulate

DEG = np.pi / 180


# ------------------------------------------------------------------------------ skate
def test_skate_track_geometry_is_the_111_m_oval(skate):
    tr = skate.truth_meta["track"]
    assert tr["length_m"] == pytest.approx(111.12)
    assert 2 * tr["straight_m"] + 2 * np.pi * tr["radius_m"] == pytest.approx(111.12, abs=1e-9)
    # the centre line closes and has the stated length
    from headmon.simulate.skate import _line
    s, x, y, psi, k = _line()
    seg = np.hypot(np.diff(x), np.diff(y)).sum() + np.hypot(x[0] - x[-1], y[0] - y[-1])
    assert seg == pytest.approx(111.12, abs=0.01)
    assert (k.max() - 1 / 8.5) < 0.02


def test_half_lap_mean_speeds_equal_distance_over_time(skate):
    m, tr = skate.truth_meta, skate.truth
    t = (skate.t_ns - skate.start_time_ns) / 1e9
    halves = m["half_laps"]
    assert len(halves) == 2 * m["laps"] == 6
    for h in halves:
        assert 5.5 <= h["mean_speed_mps"] <= 10.0
        # from the truth track distance at the boundaries (interpolated between samples)
        d0, d1 = np.interp([h["t_start_s"], h["t_end_s"]], t, tr["distance_m"])
        assert d1 - d0 == pytest.approx(55.56, abs=0.01)
        assert h["mean_speed_mps"] == pytest.approx((d1 - d0) / (h["t_end_s"] - h["t_start_s"]), rel=1e-3)
        # and from the head's truth positions: the path is the line plus sway (<= 1 % longer)
        i0, i1 = h["sample_start"], h["sample_end"]
        p = tr["position"][i0:i1, :2]
        path = np.hypot(*np.diff(p, axis=0).T).sum()
        dt = (skate.t_ns[i1 - 1] - skate.t_ns[i0]) / 1e9
        assert path / dt == pytest.approx(h["head_mean_speed_mps"], rel=0.01)
        assert 1.0 <= h["head_path_distance_m"] / 55.56 < 1.01
        assert set(np.unique(tr["half_lap"][i0 + 1:i1 - 1])) == {h["half_lap"]}
    # speed changes from half lap to half lap, with realistic acceleration
    speeds = [h["mean_speed_mps"] for h in halves]
    assert np.ptp(speeds) > 0.3
    acc = np.gradient(tr["speed"], t)
    assert np.abs(acc).max() < 4.0 and tr["speed"].min() > -1e-3


def test_skate_head_leans_into_curves_and_tilts_forward(skate):
    tr, m = skate.truth, skate.truth_meta
    mount = np.asarray(m["mount_quat_sensor_to_head"])
    head = Q.mul(tr["quat"], Q.conj(mount))
    roll, pitch, _ = Q.to_rpy(head).T
    v = tr["speed"]
    # in the middle of each curve (max line curvature), roll ~ -ratio * atan(v^2 / (r g))
    from headmon.simulate.skate import HALF_M, STRAIGHT_M, RADIUS_M
    s = tr["distance_m"]
    u = np.mod(s, HALF_M)
    mid = (np.abs(u - (STRAIGHT_M + np.pi * RADIUS_M / 2)) < 1.0) & (tr["half_lap"] > 0)
    expect = -m["head_lean_ratio"] * np.arctan(v[mid] ** 2 / (RADIUS_M * GRAVITY))
    assert np.abs(roll[mid] - expect).max() < 4.5 * DEG      # +-3 deg stroke roll on top
    assert np.median(roll[mid]) < -25 * DEG
    # tilted forward at speed, straight at the start
    assert np.median(pitch[v > 6]) > 15 * DEG and np.abs(pitch[:200]).max() < 5 * DEG
    # mount a few degrees off
    assert 0.5 * DEG < Q.angle_between(mount, np.array([1.0, 0, 0, 0])) < 20 * DEG


def test_skate_lateral_head_acceleration_minimum_follows_each_curve_exit(skate):
    """The thesis's event: head-frame lateral acceleration (gravity removed with the initial
    orientation) has its minimum just after each curve exit = half-lap boundary."""
    tr = skate.truth
    t = (skate.t_ns - skate.start_time_ns) / 1e9
    f = tr["specific_force"]
    lat = uniform_filter1d(f[:, 1] - f[:300, 1].mean(), 50)
    for h in skate.truth_meta["half_laps"][1:]:
        i0 = h["sample_start"]
        w = slice(i0 - 300, i0 + 300)
        j = np.argmin(lat[w])
        assert 0.0 <= t[w][j] - h["t_start_s"] < 0.6
        assert lat[w][j] < -1.5


def test_skate_duration_fits_laps():
    sess = simulate("skate", seed=1, duration=60)
    assert sess.n == 6000 and sess.truth_meta["laps"] >= 2


# ------------------------------------------------------------------------- activities
def test_activity_bouts_labels_and_subjects(acts):
    m, tr = acts.truth_meta, acts.truth
    labels = {b["label"] for b in m["bouts"]}
    assert labels == {"walk", "run", "sprint", "bike", "drive", "jump"}
    assert {b["subject"] for b in m["bouts"]} == {"S1", "S2"} and len(m["subjects"]) == 2
    for b in m["bouts"]:
        i0, i1 = b["sample_start"], b["sample_end"]
        assert set(np.unique(tr["label"][i0:i1])) == {b["label"]}
        assert set(np.unique(tr["subject"][i0:i1])) == {b["subject"]}
    assert "still" in set(np.unique(tr["label"]))


def _vertical_peaks(acts, b, prominence_frac=0.5):
    az = acts.truth["accel_world"][:, 2] / GRAVITY * 1000
    i0, i1 = b["sample_start"] + 250, b["sample_end"] - 250
    seg = az[i0:i1]
    p, _ = find_peaks(seg, prominence=prominence_frac * b["peak_mg"])
    return seg, p


def test_walk_single_and_run_double_extremum_with_table_5_1_sizes(acts):
    walk_peaks, run_peaks = [], []
    for b in acts.truth_meta["bouts"]:
        if b["label"] == "walk":
            seg, p = _vertical_peaks(acts, b)
            # one peak per step
            assert np.median(np.diff(p)) * 10 == pytest.approx(b["step_period_ms"], rel=0.08)
            walk_peaks.append(seg[p].mean())
            # no second extremum: between steps nothing else reaches 60 % of the peak
            q, _ = find_peaks(seg, height=0.6 * b["peak_mg"])
            assert len(q) <= len(p) * 1.05
        if b["label"] == "run":
            seg, p = _vertical_peaks(acts, b)
            assert np.median(np.diff(p)) * 10 == pytest.approx(b["step_period_ms"], rel=0.08)
            run_peaks.append(seg[p].mean())
            # heel strike then push-off: two maxima 50-120 ms apart within each step
            q, _ = find_peaks(seg, height=0.3 * b["peak_mg"], prominence=50)
            pairs = np.diff(q) * 10
            assert np.mean((pairs > 50) & (pairs < 120)) > 0.4
    # Table 5.1: walk 369 mg, run 1043 mg (subject means spread 60-70 mg)
    assert 220 < np.mean(walk_peaks) < 560 and 850 < np.mean(run_peaks) < 1250
    assert np.mean(run_peaks) > 2 * np.mean(walk_peaks)


def test_driving_adds_a_car_field(acts):
    tr, m = acts.truth, acts.truth_meta
    earth = np.array(m["earth_field_enu_uT"])
    b_world = Q.rotate(tr["quat"], tr["mag"])
    dist = np.linalg.norm(b_world - earth, axis=1)
    drive = tr["label"] == "drive"
    assert dist[drive].max() > 5 and dist[tr["label"] == "walk"].max() < 1e-6


def test_day_long_activities_are_generated_in_chunks():
    sess = simulate("activities", seed=1, duration=86400)
    assert sess.n == 8_640_000
    it = sess.iter_chunks()
    first = next(it)
    assert len(first["raw"]) == 131_220
    assert len(sess.scenario.bouts) > 500


# ------------------------------------------------------------------------ calibration
def test_six_poses_are_still_with_one_axis_up(cal):
    tr, m = cal.truth, cal.truth_meta
    seg = tr["segment"]
    for pose in m["six_pose"]:
        sel = seg == f"six-pose/{pose['name']}"
        assert sel.sum() >= 2990                       # 30 s at 100 Hz (thesis: 3000 samples)
        f = tr["specific_force"][sel]
        assert np.abs(tr["gyro"][sel]).max() == 0
        axis = np.asarray(pose["axis_up_sensor"])
        assert np.degrees(np.arccos(f.mean(0) @ axis / GRAVITY)) < 1.0


def test_turntable_oscillations_and_reference_rate(cal):
    tr, m = cal.truth, cal.truth_meta
    seg = tr["segment"]
    assert len(m["turntable"]) == 9
    for test in m["turntable"]:
        sel = seg == f"turntable/{test['segment']}" if not test["segment"].startswith("turntable/") else seg == test["segment"]
        ref = tr["reference_rate"][sel]
        assert np.degrees(np.abs(ref).max()) == pytest.approx(test["amplitude_dps"], rel=0.02)
        k = "xyz".index(test["sensor_axis"])
        g = tr["gyro"][sel][:, k]
        assert np.abs(g - ref).max() < np.abs(ref).max() * 0.01      # clamp error 0.3 deg
        # frequency
        spec = np.abs(np.fft.rfft(ref))
        f = np.fft.rfftfreq(ref.size, 0.01)[np.argmax(spec)]
        assert f == pytest.approx(test["freq_hz"], rel=0.05)
    assert set(np.unique(tr["reference_axis"])) == {"", "x", "y", "z"}


def test_magnetometer_rotation_profile(cal):
    tr, m = cal.truth, cal.truth_meta
    sel = np.char.startswith(tr["segment"].astype(str), "mag/") & (tr["segment"] != "mag/place")
    yaw = np.unwrap(Q.to_rpy(tr["quat"][sel])[:, 2])
    yaw0 = yaw[0]
    assert tr["segment"][sel][0] == "mag/start-130deg"
    assert np.degrees(yaw0) == pytest.approx(-40, abs=1.5)        # compass 130 deg
    assert np.degrees(yaw.min() - yaw0) == pytest.approx(-300, abs=1)
    assert np.degrees(yaw.max() - yaw0) == pytest.approx(300, abs=1)
    assert np.degrees(yaw[-1] - yaw0) == pytest.approx(0, abs=0.5)


def test_multi_pose_has_at_least_12_distinct_still_poses(cal):
    tr, m = cal.truth, cal.truth_meta
    poses = m["multi_pose"]
    assert len(poses) >= 12
    ups = []
    for p in poses:
        sel = tr["segment"] == f"multi-pose/{p['name']}"
        assert np.abs(tr["gyro"][sel]).max() == 0 and sel.sum() >= 590
        ups.append(tr["specific_force"][sel].mean(0) / GRAVITY)
    ups = np.array(ups)
    assert np.linalg.svd(ups - ups.mean(0))[1].min() > 0.5      # spread over the sphere


def test_calibration_parts_share_the_device_and_reject_duration():
    from headmon.errors import ConfigError
    a = simulate("calibration", seed=3, part="six-pose")
    assert a.truth_meta["part"] == "six-pose"
    with pytest.raises(ConfigError):
        simulate("calibration", seed=3, duration=10)
    with pytest.raises(ConfigError):
        simulate("calibration", seed=3, part="multi-pose", poses=8)


# --------------------------------------------------------------------------- dizzyfix
def test_dizzyfix_epley_sequence(dizzy):
    tr, m = dizzy.truth, dizzy.truth_meta
    mount = np.asarray(m["dizzyfix"]["mount_quat_sensor_to_head"])
    head = Q.mul(tr["quat"], Q.conj(mount))
    seg = tr["segment"]
    up = Q.rotate_inverse(head, np.array([0, 0, 1.0]))   # world up in head coordinates
    hang = up[seg == "hanging"].mean(0)
    # lying back with the head hanging 20 deg below horizontal (the crown points down 20 deg),
    # still turned 45 deg: the nose is up by asin(cos 45 sin 110) = 41.6 deg
    crown = Q.rotate(head[seg == "hanging"], np.array([0, 0, 1.0])).mean(0)
    assert np.degrees(np.arcsin(crown[2])) == pytest.approx(-20, abs=1)
    nose_elev = np.degrees(np.arcsin(Q.rotate(head[seg == "hanging"], np.array([1.0, 0, 0]))[:, 2].mean()))
    assert nose_elev == pytest.approx(41.6, abs=1)
    side = Q.rotate(head[seg == "side"], np.array([1.0, 0, 0]))[:, 2].mean()
    assert np.degrees(np.arcsin(side)) < -20   # nose toward the floor on the side
    assert tr["position"][seg == "hanging"][:, 2].mean() < 0.8  # the head travelled down
    assert np.linalg.norm(hang) == pytest.approx(1.0)


def test_rink_field_option_disturbs_the_magnetometer_only():
    a = simulate("skate", seed=2, laps=1)
    b = simulate("skate", seed=2, laps=1, rink_field_uT=2.0)
    np.testing.assert_array_equal(a.truth["quat"], b.truth["quat"])
    d = np.linalg.norm(Q.rotate(b.truth["quat"], b.truth["mag"]) - Q.rotate(a.truth["quat"], a.truth["mag"]), axis=1)
    assert 0.5 < d.mean() < 10


def test_simulated_walking_resembles_the_real_ear_worn_recording(acts):
    """tests/data/eargait (a real hearing-aid IMU, walking): its upward vertical-acceleration
    peaks and step period fall inside the ranges the simulated walkers are drawn from."""
    import csv
    from pathlib import Path
    path = (Path(__file__).resolve().parents[1] / "data" / "eargait"
            / "aligned_calibrated_earframe_50Hz_walking_data_single_walkingbout.csv")
    rows = [r for r in csv.DictReader(path.open()) if r["side"] == "left"]
    a = -np.array([float(r["acc_si"]) for r in rows])       # superior-inferior: up positive
    v = (a - a.mean()) / GRAVITY * 1000
    p, _ = find_peaks(v, prominence=200)
    real_peak, real_period_ms = v[p].mean(), np.median(np.diff(p)) * 20
    sim = [b for b in acts.truth_meta["bouts"] if b["label"] == "walk"]
    periods = [b["step_period_ms"] for b in sim]
    assert 1000 / 2.1 <= real_period_ms <= 1000 / 1.7          # the simulator's cadence range
    assert min(periods) < real_period_ms * 1.1 and max(periods) > real_period_ms * 0.9
    assert 220 <= real_peak <= 560 + 100                        # the simulator's peak range (+ sd)


# ------------------------------------------------------------------ turns while walking
def _turn_windows(acts, label):
    for b in acts.truth_meta["bouts"]:
        if b["label"] == label:
            for tn in b.get("turns", ()):
                yield b, tn


def test_walks_and_runs_turn_90_to_180_degrees(acts):
    walks = [b for b in acts.truth_meta["bouts"] if b["label"] == "walk"]
    assert walks and all(len(b.get("turns", ())) >= 1 for b in walks)
    tr = acts.truth
    t = (acts.t_ns - acts.t_ns[0]) / 1e9
    yaw = np.unwrap(Q.to_rpy(tr["quat"])[:, 2])
    for b, tn in list(_turn_windows(acts, "walk")) + list(_turn_windows(acts, "run")):
        assert 90 <= abs(tn["angle_deg"]) <= 180
        t0, t1 = tn["t_start_s"], tn["t_start_s"] + tn["duration_s"]
        assert b["t_start_s"] + 1.5 < t0 - tn["head_lead_s"] and t1 < b["t_end_s"] - 1.5
        # the walking direction (velocity) turns by the angle; so does the head. Both averaged
        # over a stride (about 1 s: the sway and head oscillations are at the stride rate)
        pre = (t > t0 - 1.6) & (t < t0 - 0.5)
        post = (t > t1 + 0.5) & (t < t1 + 1.6)
        v0, v1 = tr["velocity"][pre, :2].mean(axis=0), tr["velocity"][post, :2].mean(axis=0)
        course = np.degrees(np.arctan2(v0[0] * v1[1] - v0[1] * v1[0], v0 @ v1))
        if abs(tn["angle_deg"]) < 175:  # the sign of a 180-degree course change is ambiguous
            assert course == pytest.approx(tn["angle_deg"], abs=5)
        assert np.degrees(yaw[post].mean() - yaw[pre].mean()) == pytest.approx(tn["angle_deg"], abs=5)
        # a 180-degree turn in 1-3.5 s: mean rate 50-180 deg/s
        assert 50 <= abs(tn["angle_deg"]) / tn["duration_s"] <= 180


def test_turning_steps_are_slower_smaller_and_the_head_leads(acts):
    tr = acts.truth
    t = (acts.t_ns - acts.t_ns[0]) / 1e9
    az = tr["accel_world"][:, 2]
    speed = np.linalg.norm(tr["velocity"][:, :2], axis=1)
    yaw = np.unwrap(Q.to_rpy(tr["quat"])[:, 2])
    checked = 0
    for b, tn in _turn_windows(acts, "walk"):
        t0, t1 = tn["t_start_s"], tn["t_start_s"] + tn["duration_s"]
        mid = (t > t0 + 0.25 * tn["duration_s"]) & (t < t1 - 0.25 * tn["duration_s"])
        before = (t > t0 - 5) & (t < t0 - 1.5) & (t > b["t_start_s"] + 2)
        if before.sum() < 150:
            continue
        assert np.mean(speed[mid]) < (1 - 0.5 * tn["speed_drop"]) * np.mean(speed[before])
        assert np.std(az[mid]) < 0.8 * np.std(az[before])
        # the head is half-way through the turn head_lead_s before the walking direction is
        # (both averaged over one stride, which removes the stride-rate sway and yaw wobble)
        sel = (t > t0 - 3) & (t < t1 + 3)
        v = tr["velocity"][sel, :2]
        stride = np.ones(int(round(2 / b["step_hz"] * acts.rate_hz))) / int(round(2 / b["step_hz"] * acts.rate_hz))
        course = np.convolve(np.unwrap(np.arctan2(v[:, 1], v[:, 0])), stride, "same")
        head = np.convolve(yaw[sel], stride, "same")
        ts = t[sel]
        half = np.radians(tn["angle_deg"]) / 2

        def crossing(x):
            m = len(stride)
            x, tt = (x[m:-m] - x[m]) * np.sign(half), ts[m:-m]  # away from the filter's edges
            i = int(np.argmax(x >= abs(half)))
            return tt[i - 1] + (abs(half) - x[i - 1]) / (x[i] - x[i - 1]) * (tt[i] - tt[i - 1])

        assert crossing(course) - crossing(head) == pytest.approx(tn["head_lead_s"], abs=0.05)
        checked += 1
    assert checked >= 3


def test_a_turn_is_exact_at_1khz(acts):
    """Over a turn (the quadrature part of the path) acceleration double-integrates to the
    position and the gyro integrates to the orientation."""
    from scipy.integrate import cumulative_simpson

    b, tn = next(_turn_windows(acts, "walk"))
    t = tn["t_start_s"] - 1.0 + np.arange(int((tn["duration_s"] + 2.0) * 1000)) / 1000.0
    mo = acts.scenario.evaluate(t)
    v = mo["vel"][0] + cumulative_simpson(mo["acc"], x=t, axis=0, initial=0)
    p = mo["pos"][0] + cumulative_simpson(mo["vel"], x=t, axis=0, initial=0)
    assert np.abs(v - mo["vel"]).max() < 1e-5
    assert np.abs(p - mo["pos"]).max() < 1e-6
    # bout ends where the integrated path says (advance vector and heading carried over)
    tt = np.array([b["t_end_s"] - 1e-6, b["t_end_s"] + 1e-6])
    m2 = acts.scenario.evaluate(tt)
    assert np.abs(m2["pos"][1] - m2["pos"][0]).max() < 1e-4
    assert Q.angle_between(m2["quat"][:1], m2["quat"][1:])[0] < 1e-4
