"""`headmon stats` on the real ear-worn walking recordings (tests/data/eargait): written as an
imu.mcap (the hearing-aid frame mapped onto FLU and decimated to 100 Hz as in
tests/classify/test_eargait.py), fused by `headmon fuse --no-mag`, then `headmon stats` with
the data set's walking bouts as the 'walk' activity. The figures must be those of walking:
vertical head acceleration of a few m/s^2 whose spectrum is the step peak (reported as a
peak, not as power laws), the step frequency rising from slow to fast walking, and the 180-degree turn of every bout."""
from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def walks(tmp_path_factory, real_data, run_main_ok):
    import pyarrow as pa
    from scipy import signal

    from headmon import quat as Q
    from headmon.classify.tilt import load_eargait, mount_rotation
    from headmon.mcapio import StageWriter

    d = tmp_path_factory.mktemp("eargait")
    out = {}
    for speed in ("slow", "normal", "fast"):
        r = load_eargait(real_data / "eargait", speed, "left")
        acc = signal.decimate(r["accel"], 2, axis=0, zero_phase=True)
        gyr = signal.decimate(r["gyro"], 2, axis=0, zero_phase=True)
        t = T0 + r["t_ns"][::2]
        m = mount_rotation(acc, r["fs"] / 2)
        n = len(t)
        with StageWriter(d / f"{speed}.imu.mcap", command="test") as w:
            w.write("/imu", "Imu", t, sample_index=np.arange(n, dtype=np.uint32), accel=Q.rotate(m, acc),
                    gyro=Q.rotate(m, gyr), mag=np.full((n, 3), np.nan))
            w.add_metadata("device", {"device_id": "eargait-left", "sample_rate_hz": 100.0})
        run_main_ok("fuse", d / f"{speed}.imu.mcap", "-o", d / f"{speed}.fused.mcap", "--no-mag")
        bouts = [(T0 + r["t_ns"][a], T0 + r["t_ns"][b]) for a, b in r["bouts"]]
        pq.write_table(pa.table({"window": np.arange(len(bouts)), "t_start_ns": [a for a, _ in bouts],
                                 "t_end_ns": [b for _, b in bouts], "label": ["walk"] * len(bouts)}),
                       d / f"{speed}.act.parquet")
        run_main_ok("stats", d / f"{speed}.fused.mcap", "--activities", d / f"{speed}.act.parquet",
                    "-o", d / f"{speed}.stats.parquet", "--spectra", d / f"{speed}.spectra.parquet")
        rows = {(x["scope"], x["signal"]): x for x in pq.read_table(d / f"{speed}.stats.parquet").to_pylist()}
        sp = pq.read_table(d / f"{speed}.spectra.parquet").to_pydict()
        out[speed] = {"rows": rows, "spectra": {k: np.array(v) for k, v in sp.items()}, "n_bouts": len(bouts)}
    return out


def _step_hz(spectra, sig="linacc_z"):
    """The highest peak of the walking spectrum in 0.8-3.5 Hz: the step frequency."""
    s = (spectra["scope"] == "walk") & (spectra["signal"] == sig) & (spectra["freq_hz"] > 0.8) & \
        (spectra["freq_hz"] < 3.5)
    return spectra["freq_hz"][s][np.argmax(spectra["psd"][s])]


def test_vertical_acceleration_of_walking(walks):
    sd = {}
    for speed, w in walks.items():
        walk, whole = w["rows"]["walk", "linacc_z"], w["rows"]["all", "linacc_z"]
        assert 1.0 < walk["sd"] < 4.5, speed                  # m/s^2: about 0.1-0.45 g
        assert walk["sd"] > whole["sd"], speed               # the recording also holds standing
        assert walk["p95"] > 1.5 and walk["p05"] < -1.5, speed
        sd[speed] = walk["sd"]
    assert sd["slow"] < sd["normal"] < sd["fast"]


def test_the_step_is_a_peak_not_a_power_law(walks):
    """Vertical head acceleration while walking is the step frequency and its harmonics (issue
    26): stats reports the peak (``peak_hz`` at the step frequency, most of the band's power)
    and no power laws for it, where a fit used to put a "transition" on the step peak with a
    rising low slope of +3.5."""
    steps = {}
    for speed, w in walks.items():
        f_step = _step_hz(w["spectra"])
        steps[speed] = f_step
        assert 1.4 < f_step < 2.4, speed                     # 85-145 steps per minute
        r = w["rows"]["walk", "linacc_z"]
        assert r["peak_hz"] == pytest.approx(f_step, abs=0.2), speed
        assert r["peak_share"] > 0.5, speed
        assert np.isnan(r["psd_transition_hz"]) and np.isnan(r["psd_low_slope"]), speed
        assert "dominant peak" in r["note"] and "not two power laws" in r["note"], speed
        # every fitted walking row that has a gait peak says what was done with it
        for sig in ("angvel_x", "angvel_y", "angvel_z", "linacc_x", "linacc_y"):
            x = w["rows"]["walk", sig]
            if np.isfinite(x["peak_hz"]):
                assert "dominant peak" in x["note"], (speed, sig)
            if np.isfinite(x["psd_transition_hz"]):
                assert x["psd_transition_lo_hz"] <= x["psd_transition_hz"] <= x["psd_transition_hi_hz"], (speed, sig)
    assert steps["slow"] < steps["normal"] < steps["fast"]


def test_every_bout_turns_the_head_by_half_a_turn(walks):
    for speed, w in walks.items():
        r = w["rows"]["walk", "angvel_z"]
        assert r["turns_n"] >= w["n_bouts"], speed
        assert 130 < r["turn_amp_p95_deg"] < 200, speed
        assert 60 < r["turn_peak_p95_dps"] < 300, speed
        assert r["kurtosis"] > 3, speed                         # the turns make yaw heavy-tailed
        for sig in ("pitch", "roll"):
            assert w["rows"]["walk", sig]["sd"] < 15, (speed, sig)
