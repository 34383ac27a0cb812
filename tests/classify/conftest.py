"""Fixtures: small synthetic head-motion signals with known step rate (no simulator needed)."""
from __future__ import annotations


import numpy as np
import pytest

G = 9.80665
T0 = 1_700_000_000_000_000_000


def synth(activity, duration_s=60.0, fs=100.0, seed=0, cadence_spm=None, t0_ns=T0):
    """A recording dict (t_ns, accel_world, gyro, quat, label, subject) of one activity.

    walk: smooth vertical oscillation at the step rate (minima ~0.35 g deep);
    run: flight phases in free fall (a_z = -g) between short stance impacts (minima ~1 g);
    still: noise only. Subject variation comes from ``seed`` (cadence, amplitude).
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    if activity == "walk":
        cad = cadence_spm or rng.uniform(100, 120)
        f = cad / 60.0
        amp = rng.uniform(0.28, 0.42) * G
        ph = 2 * np.pi * f * t + 0.05 * np.cumsum(rng.standard_normal(n)) / np.sqrt(fs)
        az = -amp * (0.8 * np.cos(ph) + 0.2 * np.cos(2 * ph))
        ah = 0.15 * G * np.stack([np.sin(ph / 2), 0.5 * np.cos(ph)], 1)
        gyr = np.stack([0.15 * np.sin(ph / 2), 0.1 * np.sin(ph), 0.05 * np.sin(0.3 * t)], 1)
    elif activity == "run":
        cad = cadence_spm or rng.uniform(160, 180)
        f = cad / 60.0
        ph = (f * t + 0.01 * np.cumsum(rng.standard_normal(n)) / np.sqrt(fs)) % 1.0
        duty = rng.uniform(0.40, 0.48)  # stance fraction
        stance = ph < duty
        # stance: half-sine push whose area balances gravity over the step (zero mean)
        peak = G * np.pi / (2 * duty)
        az = np.where(stance, peak * np.sin(np.pi * ph / duty) - G, -G)
        az *= rng.uniform(0.95, 1.05)
        ah = 0.3 * G * np.stack([np.sin(2 * np.pi * ph), 0.4 * np.sin(np.pi * ph)], 1)
        gyr = np.stack([0.3 * np.sin(np.pi * ph), 0.3 * np.sin(2 * np.pi * ph), 0.1 * np.sin(0.3 * t)], 1)
    elif activity == "still":
        az = np.zeros(n)
        ah = np.zeros((n, 2))
        gyr = np.zeros((n, 3))
    else:
        raise ValueError(activity)
    a = np.column_stack([ah, az]) + 0.02 * G * rng.standard_normal((n, 3))
    gyr = gyr + 0.005 * rng.standard_normal((n, 3))
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    return {"t_ns": t0_ns + np.round(t * 1e9).astype(np.int64), "accel_world": a, "gyro": gyr, "quat": q,
            "label": np.full(n, activity), "subject": f"s{seed}", "session": f"{activity}-{seed}"}


def concat(recs, gap_s=0.0):
    """Recordings end to end as one (labels change at the joins)."""
    out = {k: [] for k in ("t_ns", "accel_world", "gyro", "quat", "label")}
    t_off = 0
    for r in recs:
        t = r["t_ns"] - r["t_ns"][0] + t_off
        out["t_ns"].append(t)
        for k in ("accel_world", "gyro", "quat", "label"):
            out[k].append(r[k])
        t_off = int(t[-1] + (t[1] - t[0]) + gap_s * 1e9)
    res = {k: np.concatenate(v) for k, v in out.items()}
    res["t_ns"] = res["t_ns"] + T0
    res["subject"] = recs[0]["subject"]
    res["session"] = "+".join(r["session"] for r in recs)
    return res


def write_fused(path, rec):
    from headmon.mcapio import StageWriter

    t = rec["t_ns"]
    idx = np.arange(t.size, dtype=np.uint32)
    with StageWriter(path, command="test") as w:
        w.write("/imu", "Imu", t, sample_index=idx, accel=rec["accel_world"] + [0, 0, 9.80665],
                gyro=rec["gyro"], mag=np.zeros((t.size, 3)))
        w.write("/orientation", "Orientation", t, sample_index=idx, orientation=rec["quat"],
                rpy=np.zeros((t.size, 3)), gyro_bias=np.zeros((t.size, 3)), flags=np.zeros(t.size, np.uint8))
        w.write("/accel_world", "AccelWorld", t, sample_index=idx, accel=rec["accel_world"])
    return path


@pytest.fixture(scope="session")
def write_fused_fn():
    """``write_fused(path, rec)``: a synthetic recording as a minimal fused MCAP."""
    return write_fused


@pytest.fixture(scope="session")
def synth_fn():
    return synth


@pytest.fixture(scope="session")
def concat_fn():
    return concat
