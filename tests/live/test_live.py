"""headmon live: a pty device emulator -> live session -> Foxglove WebSocket client and MCAP.

Every test uses free ports (port 0) and its own pty, so ``pytest -n 2`` runs do not collide.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import struct
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from headmon import quat as Q
from headmon.fuse import FuseParams
from headmon.ingest.emulator import DeviceEmulator
from headmon.live.foxpub import FoxglovePublisher
from headmon.live.session import LiveParams, run_live
from headmon.live.simdev import SimDevice
from headmon.live.wsclient import FoxgloveClient
from headmon.mcapio import StageFile
from headmon.device.protocol import PacketType

REPO = Path(__file__).resolve().parents[2]


class RecordingEmulator(DeviceEmulator):
    """DeviceEmulator that remembers (first sample index, host time) of every SAMPLES packet it wrote."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.sent = []

    def _send(self, ptype, payload=b"", faults=False):
        ok = super()._send(ptype, payload, faults)
        if ok and ptype == PacketType.SAMPLES:
            self.sent.append((struct.unpack_from("<I", payload)[0], time.time_ns()))
        return ok


class Counter:
    """Sink counting the samples the session published."""

    def __init__(self):
        self.samples = 0
        self.last_index = None

    def pose(self, u):
        self.samples += len(u.t_ns)
        self.last_index = int(u.sample_index[-1])


@contextlib.contextmanager
def foxglove_client(sim, topics):
    """(a Foxglove server on a free port, a client subscribed to ``topics``); the client, the
    server and the simulated device ``sim`` are closed after, however the block ends."""
    fox = FoxglovePublisher("127.0.0.1", 0)
    try:
        with FoxgloveClient(fox.url, topics) as client:
            yield fox, client
    finally:
        fox.close()
        sim.close()


def start_session(port, out, params, sinks):
    stop = threading.Event()
    box = {}

    def target():
        try:
            box["result"] = run_live(port, out, params, sinks, should_stop=stop.is_set)
        except BaseException as e:  # re-raised by the test
            box["error"] = e

    th = threading.Thread(target=target, name="live-session", daemon=True)
    th.start()
    return stop, th, box


def finish_session(stop, th, box, timeout=15):
    stop.set()
    th.join(timeout)
    assert not th.is_alive(), "the live session did not stop"
    if "error" in box:
        raise box["error"]
    return box["result"]


def wait_until(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_pose_over_websocket_matches_truth_and_is_fast(tmp_path, capsys):
    """Client-side pose vs the emulator's truth during a 45-degree head turn; arrival -> receipt latency."""
    sim = SimDevice("dizzyfix", seed=1, start_s=8.0)      # 3 s sitting still, then the turn toward the ear
    sim.start(RecordingEmulator)
    out = tmp_path / "live.mcap"
    params = LiveParams(fuse=FuseParams(declination_deg=sim.declination_deg), flush_s=0.5)
    with foxglove_client(sim, ["/tf", "/live/pose", "/head"]) as (fox, client):
        stop, th, box = start_session(sim.port, out, params, [fox])
        # 3 s still + 1.5 s turn + hold: about 7 s of stream
        poses = client.wait_for("/live/pose", 70, timeout=20)
        res = finish_session(stop, th, box)
        tfs = client.messages("/tf")
        scenes = client.messages("/head")
    assert len(poses) >= 60, len(poses)
    idx = np.array([p["data"]["sample_index"] for p in poses])
    q = np.array([[p["data"]["quat"][k] for k in "wxyz"] for p in poses])
    truth = sim.truth_quat(idx)
    err = np.rad2deg(Q.angle_between(q, truth))
    settled = idx >= idx[0] + 100                        # after the filter's first second
    yaw_true = np.rad2deg(Q.to_rpy(truth)[:, 2])
    yaw_est = np.array([p["data"]["rpy_deg"]["yaw"] for p in poses])
    assert np.ptp(yaw_true) > 40, "the received stretch must contain the head turn"
    assert np.max(err[settled]) < 4.0, f"max error {np.max(err[settled]):.2f} deg"
    assert abs((yaw_est[-1] - yaw_est[0]) - (yaw_true[-1] - yaw_true[0])) < 4.0
    # the transform carries the same orientation (world -> head) at the same time stamps
    by_t = {m["data"]["timestamp_ns"]: m["data"] for m in tfs}
    matched = 0
    for p in poses:
        tf = by_t.get(p["data"]["t_ns"])
        if tf is None:
            continue
        matched += 1
        assert tf["parent_frame_id"] == "world" and tf["child_frame_id"] == "head"
        r = tf["rotation"]
        qt = np.array([r["w"], r["x"], r["y"], r["z"]])
        qp = np.array([p["data"]["quat"][k] for k in "wxyz"])
        assert abs(abs(qt @ qp) - 1) < 1e-9
    assert matched >= len(poses) - 2
    assert len(tfs) >= 9 * len(poses)        # one transform per sample, one pose summary per packet
    assert len(scenes) >= 3 and b"head" in scenes[0]["data"]      # the head model, re-sent every second
    # latency: host arrival of the sample's bytes -> the client has the message (same clock)
    e2e = np.array([(p["recv_ns"] - p["data"]["arrival_ns"]) / 1e6 for p in poses])
    srv = np.array([(p["data"]["publish_ns"] - p["data"]["arrival_ns"]) / 1e6 for p in poses])
    with capsys.disabled():
        print(f"\n[live] arrival -> WebSocket client: median {np.median(e2e):.2f} ms, p95 "
              f"{np.percentile(e2e, 95):.2f} ms, max {e2e.max():.2f} ms; arrival -> publish median "
              f"{np.median(srv):.2f} ms; session median {res.latency_ms['median']:.2f} ms over "
              f"{res.latency_ms['count']} updates; pose error after 1 s: median {np.median(err[settled]):.2f}, "
              f"max {err[settled].max():.2f} deg")
    assert np.median(e2e) <= 50.0
    assert res.latency_ms["median"] <= 50.0
    # the recording holds the same stream
    f = StageFile(out)
    imu = f.read("/imu")
    ori = f.read("/orientation")
    assert len(imu["log_time"]) == len(ori["log_time"]) == res.samples > 0
    assert np.all(np.diff(imu["sample_index"].astype(np.int64)) == 1)
    assert set(idx.tolist()) <= set(ori["sample_index"].tolist())
    assert f.metadata["device"]["device_id"] == sim.descriptor.device_id
    assert f.metadata["live"]["latency_ms"]["count"] == res.latency_ms["count"]
    assert f.metadata["link_stats"]["crc_errors"] == 0


def test_device_orientation_is_recorded_as_ingest_writes_it_and_shown(tmp_path):
    """--device-orientation: the device's own filter (the emulator runs it) streams ORIENTATION
    packets. The file holds them as /device_orientation, as `headmon ingest` writes a capture
    (Q14 / 16384, not renormalised), not /orientation (the pipeline's own estimate); the 3D
    view (/tf) gets the same estimates, normalised, at the same times."""
    sim = SimDevice("static", seed=2)
    sim.start()
    counter = Counter()
    out = tmp_path / "dev.mcap"
    with foxglove_client(sim, ["/tf", "/live/pose"]) as (fox, client):
        stop, th, box = start_session(sim.port, out, LiveParams(device_orientation=True, flush_s=0.3),
                                      [counter, fox])
        client.wait_for("/live/pose", 20, timeout=20)
        wait_until(lambda: counter.samples >= 200, 15, "200 device orientations")
        res = finish_session(stop, th, box)
        tfs = client.messages("/tf")
        poses = client.messages("/live/pose")
    f = StageFile(out)
    assert set(f.topics) == {"/device_orientation", "/events"}, f.topics
    assert f.topics["/device_orientation"][0] == "headmon_msgs/msg/DeviceOrientation"
    dev = f.read("/device_orientation")
    assert set(dev) == {"log_time", "stamp", "sample_index", "orientation"}
    q, idx, t = dev["orientation"], dev["sample_index"].astype(np.int64), dev["log_time"]
    assert len(t) == res.orientations >= counter.samples >= 200
    ls = f.metadata["link_stats"]
    assert ls["device_orientation_written"] == len(t) == ls["orientation_samples"]
    assert ls["device_orientation_out_of_order"] == 0
    assert f.metadata["live"]["mode"] == "device-orientation" and res.samples == 0
    assert np.all(np.diff(idx) == 1) and np.all(np.diff(t) > 0)
    assert np.array_equal(q * 16384, np.rint(q * 16384))       # the device's Q14 values, not renormalised
    # the device's STATUS packets are placed at the next frame's first sample, as in raw mode
    status = [e for e in f.events() if e["kind"] == "status"]
    assert len(status) >= 2
    assert all(e["sample_index"] == e["detail"]["sample_index"] for e in status[:-1]), status[:3]
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-3
    # the device's filter is right about the head's tilt (static scenario; heading is magnetic)
    rpy, truth = Q.to_rpy(q), Q.to_rpy(sim.truth_quat(idx))
    settled = idx >= idx[0] + 100
    assert np.rad2deg(np.abs(rpy[settled, :2] - truth[settled, :2])).max() < 3.0
    # what the 3D view shows is the recorded estimate, normalised, at the recorded times
    assert poses and all(p["data"]["source"] == "device" for p in poses)
    by_t = dict(zip(t.tolist(), Q.normalize(q)))
    assert len(tfs) >= 200
    for m in tfs:    # every pose shown is in the file (what was pending is written at the stop)
        d = m["data"]
        assert (d["parent_frame_id"], d["child_frame_id"]) == ("world", "head")
        r = d["rotation"]
        assert abs(abs(np.array([r["w"], r["x"], r["y"], r["z"]]) @ by_t[d["timestamp_ns"]]) - 1) < 1e-9


@pytest.mark.parametrize("device", ["continued", "restarted"])
def test_unplug_and_replug_keeps_the_session(tmp_path, device):
    """Close the pty (pulled cable), re-create the port at the same path: the session goes on;
    the MCAP holds every sample received before the unplug and those after."""
    res, logs, out, a, b = _record_through_an_unplug(tmp_path, device)
    assert res.connections == 2 and res.disconnects == 1
    assert b"disconnected" in logs and b"reconnected" in logs          # the Foxglove Log panel sees them
    f = StageFile(out)
    imu = f.read("/imu")
    idx = imu["sample_index"].astype(np.int64)
    assert np.all(np.diff(imu["log_time"]) > 0), "one time line across the reconnect"
    _check_both_connections(f, idx, a, b, device)
    ori = f.read("/orientation")
    assert len(ori["log_time"]) == len(idx) and np.all(np.diff(ori["log_time"]) > 0)


def _record_through_an_unplug(tmp_path, device):
    """A session on a link to an emulator that is unplugged after 100 samples; 0.6 s later a
    device (``continued``: the same counter; ``restarted``: from 0) is plugged in at the same
    path and sends 100 more. Returns the result, the bytes of the Foxglove /live/log messages,
    the MCAP's path and the two emulators (closed)."""
    link = tmp_path / "ttyHM0"          # like a /dev/serial/by-id/ link that udev re-creates
    a = RecordingEmulator(speed=1.0).start()
    os.symlink(a.port, link)
    counter = Counter()
    out = tmp_path / "live.mcap"
    params = LiveParams(flush_s=0.3, reconnect_min_s=0.05, reconnect_max_s=0.4)
    fox = FoxglovePublisher("127.0.0.1", 0)
    client = FoxgloveClient(fox.url, ["/live/log"]).__enter__()
    stop, th, box = start_session(str(link), out, params, [counter, fox])
    b = None
    try:
        wait_until(lambda: counter.samples >= 100, 15, "100 samples before the unplug")
        a.unplug()
        os.unlink(link)
        n_before = counter.samples
        time.sleep(0.6)                 # the session notices and retries meanwhile
        first = a.current_index() if device == "continued" else 0
        b = RecordingEmulator(speed=1.0, first_sample_index=first).start()
        os.symlink(b.port, link)
        wait_until(lambda: counter.samples >= n_before + 100, 15, "100 samples after the replug")
        res = finish_session(stop, th, box)
        logs = b"".join(m["data"] for m in client.wait_for("/live/log", 2, timeout=5))
    finally:
        stop.set()
        client.close()
        fox.close()
        a.close()
        if b is not None:
            b.close()
    return res, logs, out, a, b


def _check_both_connections(f, idx, a, b, device):
    """/imu's counter ``idx`` holds every sample emulator ``a`` sent up to the unplug (but the
    packet in flight) and what ``b`` sent after, each without a gap; the events and time
    anchors are those of a device that continued (a gap) or restarted (a new anchor)."""
    got_before = f.metadata["link_stats"]["per_file"][0]["samples_decoded"]
    seg1 = idx[:got_before]
    # complete up to the unplug: every sample the host received, in order, no gap
    assert np.all(np.diff(seg1) == 1)
    sent_a = np.array([i for i, _ in a.sent])
    received_a = set(seg1.tolist())
    lost_in_flight = [i for i in sent_a if i not in received_a]
    assert len(lost_in_flight) <= 1, f"packets lost beyond the one in flight at the unplug: {lost_in_flight}"
    assert seg1[0] == sent_a[0]
    # after the replug
    seg2 = idx[got_before:]
    assert len(seg2) >= 80 and np.all(np.diff(seg2) == 1)
    assert seg2[0] == b.sent[0][0]
    kinds = [e["kind"] for e in f.events()]
    assert "disconnected" in kinds and "reconnected" in kinds
    if device == "continued":
        assert seg2[0] > seg1[-1]
        assert "gap" in kinds                   # the samples lost while unplugged, never filled
        assert f.metadata["device"]["time_anchors"] == 1
    else:
        assert seg2[0] < seg1[-1]
        assert "device_restarted" in kinds
        assert f.metadata["device"]["time_anchors"] == 2


def test_stop_while_unplugged_keeps_everything_received(tmp_path):
    """Ctrl-C while the device is away: the MCAP is valid and complete up to the unplug."""
    a = RecordingEmulator(speed=1.0).start()
    link = tmp_path / "ttyHM0"          # /dev/pts numbers are machine-wide: another process may reuse ours
    os.symlink(a.port, link)
    counter = Counter()
    out = tmp_path / "live.mcap"
    stop, th, box = start_session(str(link), out, LiveParams(flush_s=5.0, reconnect_min_s=0.05), [counter])
    try:
        wait_until(lambda: counter.samples >= 120, 15, "120 samples")
        a.unplug()
        os.unlink(link)
        time.sleep(0.5)
        res = finish_session(stop, th, box)
    finally:
        stop.set()
        a.close()
    assert res.reason == "stopped" and res.connections == 1 and res.disconnects == 1
    f = StageFile(out)
    idx = f.read("/imu")["sample_index"].astype(np.int64)
    sent = [i for i, _ in a.sent]
    # flush_s 5 s: nothing had been handed to the recorder by the unplug; all of it is there
    assert len(idx) == counter.samples == f.topics["/orientation"][1]
    assert np.all(np.diff(idx) == 1) and idx[0] == sent[0]
    assert idx[-1] >= sent[-1] - 1         # at most the packet in flight at the unplug is lost
    assert [e["kind"] for e in f.events()].count("disconnected") == 1


def test_mount_and_device_id_are_recorded_as_ingest_records_them(tmp_path):
    """LiveParams.ingest's mount rotates /imu (the DeviceStream of ingest) and is recorded in the
    device metadata, as `ingest --port --mount` records it; the device id given too."""
    from headmon.ingest.core import IngestParams
    a = DeviceEmulator(speed=4).start()
    counter = Counter()
    out = tmp_path / "frd.mcap"
    params = LiveParams(ingest=IngestParams(mount="frd", device_id="HEAD-1"), flush_s=0.3)
    stop, th, box = start_session(a.port, out, params, [counter])
    try:
        wait_until(lambda: counter.samples >= 100, 20, "100 samples")
        finish_session(stop, th, box)
    finally:
        stop.set()
        a.close()
    f = StageFile(out)
    dev = f.metadata["device"]
    assert dev["mount"]["spec"] == "frd" and dev["device_id"] == "HEAD-1"
    assert dev["device_id_from_source"] == a.descriptor.device_id
    imu, raw = f.read("/imu"), f.read("/imu_raw")
    sens = np.asarray(a.descriptor.sensitivities)
    np.testing.assert_allclose(imu["accel"], raw["accel"] * sens[0:3] * [1, -1, -1], atol=2.0**-8)   # FRD -> FLU


def test_link_quality_on_a_bad_link(tmp_path):
    """Corrupted, dropped and garbage-padded packets: counted in the status and the MCAP, never invented."""
    a = DeviceEmulator(speed=2.0, drop_prob=0.05, corrupt_prob=0.05, garbage_prob=0.05, seed=3).start()
    counter = Counter()
    statuses = []

    class Status:
        def status(self, d):
            statuses.append(d)

    out = tmp_path / "bad.mcap"
    stop, th, box = start_session(a.port, out, LiveParams(flush_s=0.3, status_s=0.1), [counter, Status()])
    try:
        wait_until(lambda: counter.samples >= 400, 20, "400 samples over a bad link")
        wait_until(lambda: statuses and statuses[-1]["crc_errors"] > 0 and statuses[-1]["gaps"] > 0, 10,
                   "CRC errors and gaps in the status")
        res = finish_session(stop, th, box)
    finally:
        stop.set()
        a.close()
    assert a.corrupted_packets > 0 and a.dropped_packets > 0
    last = statuses[-1]
    assert last["crc_errors"] > 0 and last["lost_frames"] > 0 and last["bytes_skipped"] > 0
    f = StageFile(out)
    ls = f.metadata["link_stats"]
    assert ls["crc_errors"] >= last["crc_errors"] and ls["sequence_gaps"] > 0
    imu = f.read("/imu")
    ori = f.read("/orientation")
    idx = imu["sample_index"].astype(np.int64)
    assert len(idx) == res.samples and np.all(np.diff(idx) >= 1)
    assert ls["missing_samples"] == idx[-1] - idx[0] + 1 - len(idx)      # gaps counted, never filled
    assert len(ori["log_time"]) == len(idx) and np.all(np.isfinite(ori["orientation"]))
    assert "crc_error" in {e["kind"] for e in f.events()}


@pytest.mark.parametrize("which", ["this device", "another device"])
def test_calibration_is_applied_before_fusing(tmp_path, which):
    """A hard-iron offset on the magnetometer turns the heading; the device's calibration removes it."""
    from headmon.calibrate import Calibration, SensorCalibration
    sim = SimDevice("dizzyfix", seed=2, start_s=1.0)
    offset = np.array([400, -300, 250])                           # counts of hard iron
    sim.raw = sim.raw.copy()
    sim.raw[:, 6:9] += offset.astype(np.int16)
    bias_ut = offset * np.asarray(sim.descriptor.mag_sens)
    dev_id = sim.descriptor.device_id if which == "this device" else "HM-OTHER"
    cal = Calibration(device_id=dev_id, sensors={"mag": SensorCalibration("mag", "test", bias=bias_ut)})
    sim.start()
    counter = Counter()
    poses = []

    class Keep:
        def pose(self, u):
            poses.append((u.sample_index.copy(), u.orientation.copy()))

    out = tmp_path / "cal.mcap"
    params = LiveParams(fuse=FuseParams(declination_deg=sim.declination_deg), calibration=cal, flush_s=0.5)
    stop, th, box = start_session(sim.port, out, params, [counter, Keep()])
    try:
        wait_until(lambda: counter.samples >= 300, 15, "300 samples")
        finish_session(stop, th, box)
    finally:
        stop.set()
        sim.close()
    idx = np.concatenate([i for i, _ in poses])
    q = np.concatenate([x for _, x in poses])
    err = np.rad2deg(Q.angle_between(q, sim.truth_quat(idx)))[idx >= idx[0] + 200]
    f = StageFile(out)
    kinds = {e["kind"] for e in f.events()}
    if which == "this device":
        assert np.max(err) < 3.0, np.max(err)
        assert f.metadata["live_calibration"]["device_id"] == dev_id
        assert "calibration_not_applied" not in kinds
    else:
        assert np.median(err) > 10.0                              # the hard iron is still there
        assert "calibration_not_applied" in kinds and "live_calibration" not in f.metadata
    # /imu is recorded as ingest writes it (nominal SI, hard iron included)
    imu = f.read("/imu")
    rows = sim.raw[imu["sample_index"].astype(np.int64) % len(sim.raw)]
    assert np.allclose(imu["mag"], rows[:, 6:9] * np.asarray(sim.descriptor.mag_sens))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_leaves_a_valid_mcap(tmp_path, sig, headmon_cmd):
    # a real process: the signal is the point
    out = tmp_path / "session.mcap"
    p = subprocess.Popen(headmon_cmd("live", "--sim", "dizzyfix", "-o", out, "--json-lines", "--foxglove-port", 0,
                                  "--status-hz", 10),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    last = None
    try:
        deadline = time.monotonic() + 25
        while time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            d = json.loads(line)
            if d["type"] == "status" and d["samples"] >= 150:
                last = d
                break
        assert last is not None, p.stderr.read() if p.poll() is not None else "no status lines"
        p.send_signal(sig)
        rest, err = p.communicate(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert f"Stopped by {sig.name}" in err
    assert "ws://127.0.0.1:" in err
    for key in ("roll_deg", "pitch_deg", "yaw_deg", "gyro_dps", "sample_rate_hz", "crc_errors", "gaps"):
        assert key in last
    f = StageFile(out)
    assert f.topics["/imu"][1] >= last["samples"]
    assert f.topics["/orientation"][1] == f.topics["/imu"][1]
    assert f.topics["/imu_raw"][1] == f.topics["/imu"][1]
    assert f.metadata["link_stats"]["capture"]["end_reason"] == "stopped"
    assert f.metadata["device"]["start_time_source"].startswith("TIME_SYNC")
    assert not [x for x in os.listdir(tmp_path) if x.startswith(".session.mcap")], "temp file left behind"


def test_command_line_errors(tmp_path, run_main):
    """Bad invocations: one line "Error: ...", exit 1, no output file."""
    cases = [([], "--port DEV"), (["--sim", "nope"], "unknown scenario"),
             (["--port", str(tmp_path / "absent")], "cannot open the serial port"),
             (["--sim", "static", "--cal", str(tmp_path / "nocal.json")], "no such calibration file")]
    for args, msg in cases:
        r = run_main("live", *args, "-o", tmp_path / "x.mcap", "--no-foxglove")
        errors = [line for line in r.err.splitlines() if line.startswith("Error: ")]
        assert r.code == 1 and len(errors) == 1 and msg in errors[0], (args, r.output)
    assert not (tmp_path / "x.mcap").exists()


HOST_SIM = REPO / "firmware" / "target" / "release" / "host-sim"


@pytest.mark.skipif(not HOST_SIM.exists(), reason="firmware host simulator not built (cargo build --release -p host-sim)")
@pytest.mark.parametrize("device_orientation", [True, False], ids=["device-orientation", "raw"])
def test_firmware_host_sim(tmp_path, device_orientation):
    """Against the firmware's own host build: raw samples fused on the host, or (--device-orientation)
    its ORIENTATION packets (the on-device Kalman filter) recorded as they come."""
    p = subprocess.Popen([str(HOST_SIM), "--pty"], stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline().split()
        assert line and line[0] == "PTY", line
        counter = Counter()
        out = tmp_path / "dev.mcap"
        stop, th, box = start_session(line[1], out, LiveParams(device_orientation=device_orientation, flush_s=0.3),
                                      [counter])
        wait_until(lambda: counter.samples >= 50, 15, "50 live samples")
        res = finish_session(stop, th, box)
    finally:
        p.terminate()
        p.wait(5)
    f = StageFile(out)
    # the device's own estimate is /device_orientation (as ingest writes it, Q14 not renormalised)
    ori = f.read("/device_orientation" if device_orientation else "/orientation")
    assert ("/orientation" in f.topics) is not device_orientation
    assert len(ori["log_time"]) == res.orientations >= 50
    assert np.allclose(np.linalg.norm(ori["orientation"], axis=1), 1.0, atol=1e-3 if device_orientation else 1e-9)
    assert np.all(np.diff(ori["sample_index"].astype(np.int64)) > 0)
    ls = f.metadata["link_stats"]
    assert ls["crc_errors"] == 0 and ls["bytes_skipped"] == 0
    if device_orientation:
        assert ls["orientation_frames"] > 0 and res.samples == 0
        assert ls["device_orientation_written"] == res.orientations
        assert f.metadata["live"]["mode"] == "device-orientation"
    else:
        assert ls["orientation_frames"] == 0 and res.samples == len(ori["log_time"])
        assert f.metadata["live"]["mode"] == "host-fusion"
        assert f.metadata["device"]["descriptor_source"] == "DEVICE_INFO reply"
