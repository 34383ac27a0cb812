"""headmon live: latency (sample arrival -> publication -> WebSocket client), pose accuracy, and
memory over a long accelerated session.

1. Real time: the ``--sim dizzyfix`` device (the ingest pty emulator fed by
   ``headmon.simulate``, 100 Hz, 10 samples per packet), a Foxglove server on a free port and
   a WebSocket client (``headmon.live.wsclient``). Printed: median / p95 / max of arrival ->
   publish (the session's own measure) and arrival -> client receipt (same host clock), and
   the pose error against the simulator's truth. Target (issue 11): median <= 50 ms.
2. Memory: a device emulator in another process streaming ``--speed`` times faster than real
   time (``python -m headmon.ingest.emulator``) into a session with Foxglove on; the RSS of
   this process is sampled while hours of device time are recorded. It must level off (the
   recorder is fed in 1 s batches, every buffer is bounded).

    python bench/bench_live.py [--seconds 20] [--memory-seconds 60] [--speed 60]
"""
import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import peak_rss_mb  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _session(port, out, params, sinks):
    from headmon.live.session import run_live
    stop = threading.Event()
    box = {}

    def target():
        box["result"] = run_live(port, out, params, sinks, should_stop=stop.is_set)

    th = threading.Thread(target=target, daemon=True)
    th.start()
    return stop, th, box


def latency(seconds: float, tmp: Path):
    from headmon import quat as Q
    from headmon.fuse import FuseParams
    from headmon.live.foxpub import FoxglovePublisher
    from headmon.live.session import LiveParams
    from headmon.live.simdev import SimDevice
    from headmon.live.wsclient import FoxgloveClient

    sim = SimDevice("dizzyfix", seed=1, start_s=8.0).start()
    fox = FoxglovePublisher("127.0.0.1", 0)
    try:
        with FoxgloveClient(fox.url, ["/live/pose", "/tf"]) as c:
            stop, th, box = _session(sim.port, tmp / "lat.mcap",
                                     LiveParams(fuse=FuseParams(declination_deg=sim.declination_deg)), [fox])
            time.sleep(seconds)
            stop.set()
            th.join(20)
            poses = c.messages("/live/pose")
            n_tf = len(c.messages("/tf"))
    finally:
        fox.close()
        sim.close()
    res = box["result"]
    e2e = np.array([(p["recv_ns"] - p["data"]["arrival_ns"]) / 1e6 for p in poses])
    pub = np.array([(p["data"]["publish_ns"] - p["data"]["arrival_ns"]) / 1e6 for p in poses])
    idx = np.array([p["data"]["sample_index"] for p in poses])
    q = np.array([[p["data"]["quat"][k] for k in "wxyz"] for p in poses])
    err = np.rad2deg(Q.angle_between(q, sim.truth_quat(idx)))[idx >= idx[0] + 100]
    print(f"real time, {seconds:g} s of dizzyfix at 100 Hz: {len(poses)} pose updates, {n_tf} transforms received")
    print(f"  arrival -> publish         median {np.median(pub):6.2f} ms  p95 {np.percentile(pub, 95):6.2f} ms  "
          f"max {pub.max():6.2f} ms")
    print(f"  arrival -> WebSocket client median {np.median(e2e):6.2f} ms  p95 {np.percentile(e2e, 95):6.2f} ms  "
          f"max {e2e.max():6.2f} ms   (target: median <= 50 ms)")
    print(f"  session's own figure       median {res.latency_ms['median']:6.2f} ms over {res.latency_ms['count']} "
          f"updates")
    print(f"  pose error vs truth after 1 s: median {np.median(err):.2f} deg, max {err.max():.2f} deg")


def memory(seconds: float, speed: float, tmp: Path):
    from headmon.live.foxpub import FoxglovePublisher
    from headmon.live.session import LiveParams
    from headmon.mcapio import StageFile

    emu = subprocess.Popen([sys.executable, "-m", "headmon.ingest.emulator", "--speed", str(speed)],
                           stdout=subprocess.PIPE, text=True)
    port = emu.stdout.readline().strip()
    fox = FoxglovePublisher("127.0.0.1", 0)
    out = tmp / "long.mcap"
    samples = {"n": 0}

    class Count:
        def pose(self, u):
            samples["n"] += len(u.t_ns)

    try:
        stop, th, box = _session(port, out, LiveParams(), [fox, Count()])
        t0 = time.monotonic()
        marks = []
        while time.monotonic() - t0 < seconds:
            time.sleep(min(5.0, seconds / 6))
            marks.append((time.monotonic() - t0, samples["n"], rss_mb()))
        stop.set()
        th.join(30)
    finally:
        fox.close()
        emu.terminate()
        emu.wait(5)
    print(f"memory: emulator at {speed:g}x real time for {seconds:g} s, Foxglove on")
    for t, n, r in marks:
        print(f"  {t:6.1f} s  {n / 100 / 3600:6.2f} h of device time ({n:,} samples)  RSS {r:7.1f} MB")
    rate = marks[-1][1] / marks[-1][0]
    print(f"  throughput {rate:,.0f} samples/s ({rate / 100:.0f}x real time); RSS growth over the last "
          f"{marks[-1][0] - marks[1][0]:.0f} s: {marks[-1][2] - marks[1][2]:+.1f} MB; peak RSS {peak_rss_mb():.0f} MB")
    f = StageFile(out)
    print(f"  {out.stat().st_size / 1e6:.1f} MB MCAP: /imu {f.topics['/imu'][1]:,}, /orientation "
          f"{f.topics['/orientation'][1]:,} rows; gaps {f.metadata['link_stats']['sequence_gaps']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="real-time latency run, s (default 20)")
    ap.add_argument("--memory-seconds", type=float, default=60.0, help="accelerated memory run, s (default 60)")
    ap.add_argument("--speed", type=float, default=60.0, help="emulator time factor of the memory run (default 60)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        latency(a.seconds, Path(d))
        memory(a.memory_seconds, a.speed, Path(d))


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
