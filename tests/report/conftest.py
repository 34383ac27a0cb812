"""Fixtures: small synthetic stage outputs written with the real writers (StageWriter, pyarrow).

A 100 Hz skating session on the ISU short track (same geometry as ``headmon.laps.track``): the skater's
speed oscillates around ``v_mean``; the head yaws with the direction of travel, leans into
the curves and tilts forward; the world acceleration is the centripetal plus the
along-track one. Half-lap boundaries are the curve exits, so the laps table is exact.
A gap of 50 samples is cut out of the stream (visible in the sample counter).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from headmon import quat
from headmon.mcapio import StageWriter

T0_NS = 1_765_000_000_000_000_000
RATE = 100.0
MODEL_JSON = Path(__file__).resolve().parents[2] / "pipeline" / "classify" / "thesis-table-5.1.json"


class Oval:
    """Short-track oval for the fixture (independent of headmon.laps): s from a curve exit."""

    length_m, radius_m, start_offset_m, direction, name = 111.12, 8.5, 0.0, 1, "short"
    straight_m = (111.12 - 2 * np.pi * 8.5) / 2
    half_lap_m = 111.12 / 2

    def _seg(self, s):
        s = np.mod(s, self.length_m)
        S, C = self.straight_m, np.pi * self.radius_m
        seg = np.searchsorted([S, S + C, 2 * S + C], s, side="right")
        return seg, s - np.array([0.0, S, S + C, 2 * S + C])[seg]

    def curvature(self, s):
        return np.where(self._seg(s)[0] % 2 == 1, 1 / self.radius_m, 0.0)

    def tangent_angle(self, s):
        seg, u = self._seg(s)
        return np.array([0.0, 0.0, np.pi, np.pi])[seg] + np.where(seg % 2 == 1, u / self.radius_m, 0.0)

    def from_start(self, s):
        return np.mod(s, self.length_m)

    def to_dict(self):
        return {"name": self.name, "length_m": self.length_m, "radius_m": self.radius_m,
                "straight_m": self.straight_m, "start_offset_m": 0.0, "direction": 1}


def skate_signals(duration_s=60.0, v_mean=9.0, seed=0):
    rng = np.random.default_rng(seed)
    tr = Oval()
    n = int(duration_s * RATE)
    t = np.arange(n) / RATE
    v = v_mean + 0.6 * np.sin(2 * np.pi * t / 23.0) + 0.2 * rng.standard_normal() - 0.03 * t
    s = np.concatenate([[0.0], np.cumsum((v[1:] + v[:-1]) / 2 / RATE)])
    heading = tr.tangent_angle(s) + 2 * np.pi * np.floor(s / tr.length_m)
    kappa = tr.curvature(s)
    dv = np.gradient(v, 1 / RATE)
    a_c = v ** 2 * kappa
    aw = np.stack([dv * np.cos(heading) - a_c * np.sin(heading),
                   dv * np.sin(heading) + a_c * np.cos(heading),
                   0.3 * np.sin(2 * np.pi * 1.4 * t)], axis=1)
    roll = -0.5 * np.arctan2(a_c, quat.GRAVITY) + 0.05 * np.sin(2 * np.pi * 1.4 * t)
    pitch = 0.35 + 0.03 * np.sin(2 * np.pi * 0.7 * t)
    yaw = np.angle(np.exp(1j * heading))
    rpy = np.stack([roll, pitch, yaw], axis=1)
    q = quat.from_rpy(rpy)
    accel = quat.rotate_inverse(q, aw + np.array([0, 0, quat.GRAVITY])) + 0.05 * rng.standard_normal((n, 3))
    gyro = np.stack([np.gradient(roll, 1 / RATE), np.gradient(pitch, 1 / RATE), v * kappa], axis=1)
    mag = np.tile([20.0, 0.0, -40.0], (n, 1))
    # half-lap boundaries: curve exits every L/2
    k = np.floor(s / tr.half_lap_m).astype(int)
    edges = np.flatnonzero(np.diff(k)) + 1
    return dict(t=t, v=v, s=s, aw=aw, q=q, rpy=rpy, accel=accel, gyro=gyro, mag=mag, k=k, edges=edges, track=tr)


def _device(folder):
    """The fixture's device record, a new dict per file (add_metadata is not handed one shared dict).
    Each folder is its own recording of the device (its own session id, as a device numbers its
    recordings), which the report uses to keep recordings made at the same time apart."""
    import zlib
    return {"device_id": "HM-TEST", "firmware_version": "0.1.0", "rate_hz": RATE,
            "session_id": zlib.crc32(Path(folder).resolve().name.encode()) & 0x7FFFFFFF}


def _calibration():
    """The fixture's calibration record (cal.json, and the imu.mcap's calibration metadata)."""
    return {"format": "headmon-calibration", "version": 1, "device_id": "HM-TEST", "date": "2026-12-01T10:00:00Z",
            "model": "accel_cal = Ma (a - ba)",
            "sensors": {"accel": {"method": "six-pose", "date": "2026-12-01T10:00:00Z", "unit": "m/s^2",
                                  "matrix": np.diag([1.01, 0.99, 1.0]).tolist(), "bias": [0.1, -0.05, 0.02]},
                        "gyro": {"method": "static", "date": "2026-12-01T10:00:00Z", "unit": "rad/s",
                                 "matrix": np.eye(3).tolist(), "bias": [0.01, 0.0, -0.01]}},
            "residuals": {"accel": {"unit": "mg", "rms_mg": 3.2},
                          "gyro": {"unit": "deg/s", "rms_deg_s": [0.1, 0.1, 0.2]}},
            "fit_quality": {"accel": {"iterations": 4}}}


@dataclass
class _Kept:
    """The samples kept (the gap cut out): their mask, sample indexes, times and IMU rows."""

    keep: np.ndarray
    idx: np.ndarray
    tns: np.ndarray
    acc: np.ndarray
    gyr: np.ndarray
    mag: np.ndarray


def _kept(S, gap):
    """The samples of ``S`` outside ``gap`` (a (first, end) sample range, or None)."""
    n = len(S["t"])
    keep = np.ones(n, bool)
    if gap:
        keep[gap[0]:gap[1]] = False
    idx = np.arange(n, dtype=np.int64)[keep]
    tns = T0_NS + (S["t"][keep] * 1e9).round().astype(np.int64)
    return _Kept(keep, idx, tns, S["accel"][keep], S["gyro"][keep], S["mag"][keep])


def _write_raw(folder, k, gap):
    """raw.mcap: /imu, /imu_raw counts, the gap event, device, link and source metadata."""
    with StageWriter(folder / "raw.mcap", command="test raw") as w:
        w.write("/imu", "Imu", k.tns, sample_index=k.idx, accel=k.acc, gyro=k.gyr, mag=k.mag)
        counts = np.clip(np.round(np.hstack([k.acc / 0.0024, k.gyr / 0.001, k.mag / 0.1])), -32768,
                         32767).astype(np.int16)
        w.write("/imu_raw", "RawImu", k.tns, sample_index=k.idx, accel=counts[:, :3], gyro=counts[:, 3:6],
                mag=counts[:, 6:])
        if gap:
            w.write_events("/events", [k.tns[gap[0] - 1]], [gap[0] - 1], ["gap"],
                           [{"lost": gap[1] - gap[0]}])
        w.add_metadata("device", _device(folder))
        w.add_metadata("link_stats", {"blocks": 120, "crc_errors": 1, "resyncs": 0})
        w.add_metadata("source", {"kind": "sdcard", "files": ["LOG0001.HML"]})


def _write_imu(folder, k, cal):
    """imu.mcap: the calibrated /imu with its calibration metadata."""
    with StageWriter(folder / "imu.mcap", command="test imu", inputs=[folder / "raw.mcap"]) as w:
        w.write("/imu", "Imu", k.tns, sample_index=k.idx, accel=k.acc, gyro=k.gyr, mag=k.mag)
        w.add_metadata("device", _device(folder))
        w.add_metadata("calibration", cal)


def _write_fused(folder, k, S):
    """fused.mcap: /imu, /imu_filtered, /orientation and /accel_world."""
    with StageWriter(folder / "fused.mcap", command="test fuse", inputs=[folder / "imu.mcap"]) as w:
        w.write("/imu", "Imu", k.tns, sample_index=k.idx, accel=k.acc, gyro=k.gyr, mag=k.mag)
        w.write("/imu_filtered", "Imu", k.tns, sample_index=k.idx, accel=k.acc, gyro=k.gyr, mag=k.mag)
        w.write("/orientation", "Orientation", k.tns, sample_index=k.idx, orientation=S["q"][k.keep],
                rpy=S["rpy"][k.keep], gyro_bias=np.zeros((len(k.idx), 3)), flags=np.zeros(len(k.idx), np.uint8))
        w.write("/accel_world", "AccelWorld", k.tns, sample_index=k.idx, accel=S["aw"][k.keep])
        w.add_metadata("device", _device(folder))
        w.add_metadata("fusion", {"method": "vqf"})


def _write_speed(folder, k, S):
    """speed.mcap: /speed with its variance, track position and half lap, and the track."""
    tr = S["track"]
    with StageWriter(folder / "speed.mcap", command="test laps", inputs=[folder / "fused.mcap"]) as w:
        sd = np.full(len(k.idx), 0.3)
        w.write("/speed", "Speed", k.tns, sample_index=k.idx, speed=S["v"][k.keep] + 0.05, speed_variance=sd ** 2,
                track_position=tr.from_start(S["s"][k.keep]), forward_accel=np.gradient(S["v"])[k.keep] * RATE,
                half_lap=S["k"][k.keep].astype(np.int32))
        w.add_metadata("track", tr.to_dict())


def _write_laps(folder, S):
    """laps.parquet: a row per half lap, between the curve exits."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tr = S["track"]
    tb_ns = T0_NS + (S["t"][S["edges"]] * 1e9).round().astype(np.int64)
    dur = np.diff(tb_ns) / 1e9
    tab = pa.table({"half_lap": np.arange(1, len(tb_ns), dtype=np.int64), "t_start_ns": tb_ns[:-1],
                    "t_end_ns": tb_ns[1:], "duration_s": dur, "distance_m": np.full(len(dur), tr.half_lap_m),
                    "speed_mps": tr.half_lap_m / dur})
    meta = {"track": json.dumps(tr.to_dict()), "headmon": json.dumps({"input": str(folder / "fused.mcap")})}
    pq.write_table(tab.replace_schema_metadata(meta), folder / "laps.parquet",
                   compression="zstd")


def _write_activities(folder, duration_s, seed):
    """activities.parquet: 2 s windows of walk, run and unknown in 10 s turns, with their features."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    rng = np.random.default_rng(seed + 1)
    w0 = np.arange(0, int(duration_s) - 2, 2)
    labels = np.where((w0 // 10) % 3 == 0, "walk", np.where((w0 // 10) % 3 == 1, "run", "unknown"))
    peak = np.where(labels == "walk", 370.0, 1040.0) + 100 * rng.standard_normal(len(w0))
    per = np.where(labels == "walk", 264.0, 356.0) + 30 * rng.standard_normal(len(w0))
    peak[labels == "unknown"] = np.nan
    per[labels == "unknown"] = np.nan
    tab = pa.table({"window": np.arange(len(w0), dtype=np.int64), "t_start_ns": T0_NS + w0 * 1_000_000_000,
                    "t_end_ns": T0_NS + (w0 + 2) * 1_000_000_000, "label": labels.tolist(),
                    "loglik_walk": rng.standard_normal(len(w0)), "loglik_run": rng.standard_normal(len(w0)),
                    "peak_mg": peak, "period_ms": per})
    tab = tab.replace_schema_metadata({"input": str(folder / "fused.mcap")})
    pq.write_table(tab, folder / "activities.parquet", compression="zstd")


def write_skate_session(folder: Path, duration_s=60.0, v_mean=9.0, seed=0, gap=(3000, 3050), kinds=None):
    """Write raw/imu/fused/speed MCAPs, laps/activities Parquet, cal/model JSON into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    S = skate_signals(duration_s, v_mean, seed)
    k = _kept(S, gap)
    kinds = set(kinds or ("raw", "imu", "fused", "speed", "laps", "activities", "cal", "model"))
    cal = _calibration()
    if "raw" in kinds:
        _write_raw(folder, k, gap)
    if "imu" in kinds:
        _write_imu(folder, k, cal)
    if "fused" in kinds:
        _write_fused(folder, k, S)
    if "speed" in kinds:
        _write_speed(folder, k, S)
    if "laps" in kinds:
        _write_laps(folder, S)
    if "activities" in kinds:
        _write_activities(folder, duration_s, seed)
    if "cal" in kinds:
        (folder / "cal.json").write_text(json.dumps(cal, indent=1))
    if "model" in kinds:
        (folder / "model.json").write_text(MODEL_JSON.read_text())
    return S


STAT_SIGNALS = {"angvel_x": "deg/s", "angvel_y": "deg/s", "angvel_z": "deg/s", "linacc_x": "m/s^2",
                 "linacc_y": "m/s^2", "linacc_z": "m/s^2", "pitch": "deg", "roll": "deg"}


def stats_truth(scope, signal, scale=1.0):
    """Known statistics of the fixture's (scope, signal): SD, transition frequency, slopes."""
    base = {"all": 1.0, "walk": 1.3, "run": 2.6, "unknown": 0.5}[scope]
    k = list(STAT_SIGNALS).index(signal)
    sd = scale * base * (20.0 + 5 * k if signal.startswith("angvel") else 1.2 + 0.3 * k if signal.startswith("linacc")
                         else 4.0 + k)
    return {"sd": sd, "ft": 2.0 + 0.5 * k + base, "low": -0.3 - 0.05 * k, "high": -3.0 - 0.1 * k,
            "mean": (-8.0 * scale if signal == "pitch" else 0.0)}


def write_stats(folder, scopes=("all", "walk", "run"), scale=1.0, link=True, spectra=True):
    """stats.parquet and spectra.parquet with the columns of `headmon stats` (issue 17), from
    :func:`stats_truth`: Gaussian percentiles, kurtosis 5, a two-power-law spectrum."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from scipy.stats import norm

    folder = Path(folder)
    rows = {c: [] for c in ("scope", "signal", "unit", "n_samples", "duration_s", "mean", "sd", "rms", "p01", "p05",
                            "p25", "p50", "p75", "p95", "p99", "skewness", "kurtosis", "psd_low_slope",
                            "psd_high_slope", "psd_transition_hz", "recording")}
    spec = {c: [] for c in ("scope", "signal", "freq_hz", "psd")}
    f = np.geomspace(0.1, 50.0, 120)
    dur = {"all": 60.0, "walk": 20.0, "run": 20.0, "unknown": 18.0}
    for sc in scopes:
        for sig, unit in STAT_SIGNALS.items():
            t = stats_truth(sc, sig, scale)
            rows["scope"].append(sc)
            rows["signal"].append(sig)
            rows["unit"].append(unit)
            rows["n_samples"].append(int(dur[sc] * RATE))
            rows["duration_s"].append(dur[sc])
            rows["mean"].append(t["mean"])
            rows["sd"].append(t["sd"])
            rows["rms"].append(float(np.hypot(t["sd"], t["mean"])))
            for p in (1, 5, 25, 50, 75, 95, 99):
                rows[f"p{p:02d}"].append(float(t["mean"] + t["sd"] * norm.ppf(p / 100)))
            rows["skewness"].append(0.0)
            rows["kurtosis"].append(5.0)
            rows["psd_low_slope"].append(t["low"])
            rows["psd_high_slope"].append(t["high"])
            rows["psd_transition_hz"].append(t["ft"])
            rows["recording"].append(folder.name)
            if sig in ("pitch", "roll"):
                continue
            psd = np.where(f < t["ft"], (f / t["ft"]) ** t["low"], (f / t["ft"]) ** t["high"]) * t["sd"] ** 2 / 10
            spec["scope"] += [sc] * len(f)
            spec["signal"] += [sig] * len(f)
            spec["freq_hz"] += f.tolist()
            spec["psd"] += psd.tolist()
    meta = {"units": json.dumps(STAT_SIGNALS)}
    if link:
        meta["headmon"] = json.dumps({"input": str(folder / "fused.mcap")})
    pq.write_table(pa.table(rows).replace_schema_metadata(meta), folder / "stats.parquet", compression="zstd")
    if spectra:
        pq.write_table(pa.table(spec).replace_schema_metadata(meta), folder / "spectra.parquet", compression="zstd")


@pytest.fixture(scope="session")
def skate_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("skate") / "sk1"
    write_skate_session(d)
    return d


@pytest.fixture(scope="session")
def skate_dir_b(tmp_path_factory):
    d = tmp_path_factory.mktemp("skateb") / "sk2"
    write_skate_session(d, v_mean=10.0, seed=3, gap=None)
    return d


# ----------------------------------------------------------------------------- headless Chromium
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio"]

PAGE_PROBE = """
(() => {
  const figs = [...document.querySelectorAll('figure[data-figure]')].map(f => {
    const svg = f.querySelector('svg'); const r = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
    return {id: f.id, figure: f.dataset.figure, thesis: f.dataset.thesis || '', width: r.width, height: r.height,
            paths: svg ? svg.querySelectorAll('path, use').length : 0};
  });
  const tables = [...document.querySelectorAll('table[data-table]')].map(t => ({id: t.id, rows: t.rows.length}));
  const sections = [...document.querySelectorAll('section[data-section]')].map(s => s.dataset.section);
  const tops = [...document.querySelectorAll('section[data-section]')].map(s => ({id: s.id,
    top: s.getBoundingClientRect().top + window.scrollY, height: s.getBoundingClientRect().height}));
  const summary = [...document.querySelectorAll('#summary table, #summary figure')].map(t => ({id: t.id,
    tag: t.tagName.toLowerCase(), rows: t.rows ? t.rows.length : 0,
    cells: t.rows ? [...t.rows].slice(0, 3).map(r => [...r.cells].map(c => c.textContent)) : [],
    width: t.getBoundingClientRect().width, height: t.getBoundingClientRect().height}));
  return JSON.stringify({figs, tables, sections, tops, summary, title: document.title,
                         height: document.documentElement.scrollHeight});
})()
"""


def _devtools_url(proc, timeout_s):
    """The ws:// DevTools endpoint Chromium announces on stderr (RuntimeError when it does not)."""
    import re
    import time
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        if not line:
            if proc.poll() is not None:
                raise RuntimeError(f"chromium exited with {proc.returncode} before DevTools started")
            continue
        m = re.search(r"DevTools listening on (ws://\S+)", line)
        if m:
            return m.group(1)
    raise RuntimeError("chromium did not announce its DevTools endpoint")


class _DevTools:
    """One DevTools connection: numbered calls, and the events that arrive between their answers."""

    def __init__(self, ws, timeout_s):
        self.ws, self.timeout_s = ws, timeout_s
        self.counter = 0
        self.events = []

    def call(self, method, params=None, session=None):
        """Send ``method`` and wait for its answer (RuntimeError on an error answer); keep the events meanwhile."""
        self.counter += 1
        msg = {"id": self.counter, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            r = json.loads(self.ws.recv(timeout=self.timeout_s))
            if r.get("id") == self.counter:
                if "error" in r:
                    raise RuntimeError(f"{method}: {r['error']}")
                return r.get("result", {})
            self.events.append(r)

    def wait_loaded(self):
        """Wait for Page.loadEventFired (RuntimeError after the timeout)."""
        import time
        t_end = time.monotonic() + self.timeout_s
        loaded = False
        while not loaded and time.monotonic() < t_end:
            loaded = any(e.get("method") == "Page.loadEventFired" for e in self.events)
            if not loaded:
                self.events.append(json.loads(self.ws.recv(timeout=self.timeout_s)))
        if not loaded:
            raise RuntimeError("page did not finish loading")

    def drain(self):
        """Keep the events that arrived meanwhile (until half a second passes without one)."""
        try:
            while True:
                self.events.append(json.loads(self.ws.recv(timeout=0.5)))
        except TimeoutError:
            pass


def _console_and_requests(events, page_url):
    """The console/log/exception entries and the request URLs (not the page, not data: URLs) among ``events``."""
    console = []
    requests = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "warning", "assert"):
            console.append(f"console.{p['type']}: " + " ".join(str(a.get("value", a.get("description")))
                                                             for a in p.get("args", [])))
        elif m == "Runtime.exceptionThrown":
            console.append(f"exception: {p.get('exceptionDetails', {}).get('text')}")
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") in ("error", "warning"):
            console.append(f"log.{p['entry']['level']}: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        elif m == "Network.requestWillBeSent":
            u = p.get("request", {}).get("url", "")
            if u != page_url and not u.startswith("data:"):   # inline images are not requests
                requests.append(u)
    return console, requests


def _probe_and_screenshot(dt, html_path, screenshot_path, width):
    """Open the page in a new target, run PAGE_PROBE, write the full-page screenshot; returns
    (probe, page URL)."""
    import base64
    target = dt.call("Target.createTarget", {"url": "about:blank"})["targetId"]
    sess = dt.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    for dom in ("Page", "Runtime", "Log", "Network"):
        dt.call(f"{dom}.enable", session=sess)
    page_url = Path(html_path).resolve().as_uri()
    dt.call("Page.navigate", {"url": page_url}, session=sess)
    dt.wait_loaded()
    probe = json.loads(dt.call("Runtime.evaluate", {"expression": PAGE_PROBE, "returnByValue": True},
                               session=sess)["result"]["value"])
    shot = dt.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True,
                                              "clip": {"x": 0, "y": 0, "width": width,
                                                       "height": min(probe["height"], 30000), "scale": 1}},
                   session=sess)
    Path(screenshot_path).write_bytes(base64.b64decode(shot["data"]))
    return probe, page_url


def render_in_chromium(html_path, screenshot_path, width=1400, timeout_s=60.0):
    """Open ``html_path`` in headless Chromium over the DevTools protocol.

    Returns {"probe": PAGE_PROBE's result, "console": [console/log/exception entries],
    "requests": [URLs of every request other than the page itself and inline data: URLs]} and writes a
    full-page PNG screenshot.
    """
    import shutil
    import subprocess
    import tempfile

    from websockets.sync.client import connect

    udd = tempfile.mkdtemp(prefix="chromium-")
    proc = subprocess.Popen([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={udd}", "--remote-debugging-port=0",
                             f"--window-size={width},1000", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        url = _devtools_url(proc, timeout_s)
        with connect(url, max_size=None, open_timeout=timeout_s) as ws:
            dt = _DevTools(ws, timeout_s)
            probe, page_url = _probe_and_screenshot(dt, html_path, screenshot_path, width)
            dt.drain()
            console, requests = _console_and_requests(dt.events, page_url)
            return {"probe": probe, "console": console, "requests": requests}
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(udd, ignore_errors=True)


@pytest.fixture
def chromium():
    """The DevTools renderer; skips with a reason when Chromium is missing (websockets is a dev
    dependency)."""
    import os
    if not (os.path.exists(CHROMIUM) and os.access(CHROMIUM, os.X_OK)):
        pytest.skip(f"{CHROMIUM} not installed (Debian's chromium; .ci/run installs it with apt)")
    return render_in_chromium


@pytest.fixture(scope="session", name="stats_truth")
def stats_truth_fixture():
    """stats_truth(scope, signal, scale=1): the fixture stats' known values."""
    return stats_truth


@pytest.fixture(scope="session", name="write_stats")
def write_stats_fixture():
    """write_stats(folder, **kw): stats.parquet and spectra.parquet of known statistics."""
    return write_stats


@pytest.fixture(scope="session")
def stats_dirs(tmp_path_factory):
    """Two sessions of one person (pre, post) with stats and spectra: post moves 1.5 times as much."""
    root = tmp_path_factory.mktemp("stats")
    out = []
    for name, scale, seed in (("pre", 1.0, 5), ("post", 1.5, 6)):
        d = root / name
        write_skate_session(d, seed=seed, gap=None, kinds=("fused", "activities", "model"))
        write_stats(d, scale=scale)
        out.append(d)
    return out


@pytest.fixture(scope="session")
def write_session():
    """write_skate_session(folder, **kw), for tests that need their own variant."""
    return write_skate_session
