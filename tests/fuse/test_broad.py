"""BROAD benchmark (optical ground truth): our default vs the vqf package, scored as BROAD does."""
from pathlib import Path

import numpy as np
import pytest

from headmon import quat as Q
from headmon.fuse.core import FuseParams, fuse
from headmon.fuse.evaluate import broad_rmse, load_broad

DATA = Path(__file__).resolve().parents[1] / "data" / "broad"
TRIALS = ["02_undisturbed_slow_rotation_B", "15_undisturbed_fast_translation_A", "21_undisturbed_fast_combined",
          "25_disturbed_tapping_B", "32_disturbed_attached_magnet_1cm"]
# PROVENANCE.md: vqf total RMSE, 9-axis / 6-axis, on these trials
QUOTED_9 = [1.38, 2.31, 4.08, 1.62, 7.67]
QUOTED_6 = [0.63, 1.51, 4.22, 1.74, 2.09]


def _broad_errors(imu_quat, opt_quat):
    """Independent transcription of broad_utils.py (calculateErrorQuatEarth and friends)."""
    imu_quat = imu_quat / np.linalg.norm(imu_quat, axis=1)[:, None]
    opt_quat = opt_quat / np.linalg.norm(opt_quat, axis=1)[:, None]
    w1, x1, y1, z1 = imu_quat.T
    w2, x2, y2, z2 = (opt_quat * [1, -1, -1, -1]).T
    e = np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)
    e = e / np.linalg.norm(e, axis=1)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        total = 2 * np.arccos(np.clip(np.abs(e[:, 0]), 0, 1))
        heading = 2 * np.arctan(np.abs(e[:, 3] / e[:, 0]))
        incl = 2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1))
    return total, heading, incl


def test_quat_heading_inclination_error_matches_broad_code():
    rng = np.random.default_rng(0)
    a = Q.normalize(rng.normal(size=(2000, 4)))
    b = Q.normalize(rng.normal(size=(2000, 4)))
    b[::7] = np.nan  # lost markers
    ours = Q.heading_inclination_error(a, b)
    ref = _broad_errors(a, b)
    for o, r in zip(ours, ref):
        assert np.allclose(o, r, atol=1e-9, equal_nan=True)


@pytest.fixture(scope="module")
def results():
    from vqf import VQF

    out = {}
    for name in TRIALS:
        d = load_broad(DATA / f"{name}.mat")
        t = np.round(np.arange(len(d["gyr"])) * 1e9 / d["rate_hz"]).astype(np.int64)
        ref = VQF(1.0 / d["rate_hz"]).updateBatch(d["gyr"], d["acc"], d["mag"])  # package, online, defaults
        ours9 = fuse(t, d["gyr"], d["acc"], d["mag"], rate_hz=d["rate_hz"]).orientation
        ours6 = fuse(t, d["gyr"], d["acc"], d["mag"], rate_hz=d["rate_hz"], params=FuseParams(use_mag=False)).orientation
        out[name] = {
            "vqf9": broad_rmse(ref["quat9D"], d["opt_quat"], d["movement"]),
            "vqf6": broad_rmse(ref["quat6D"], d["opt_quat"], d["movement"], six_axis=True),
            "ours9": broad_rmse(ours9, d["opt_quat"], d["movement"]),
            "ours6": broad_rmse(ours6, d["opt_quat"], d["movement"], six_axis=True),
        }
    return out


def test_scorer_reproduces_quoted_vqf_figures(results):
    for name, q9, q6 in zip(TRIALS, QUOTED_9, QUOTED_6):
        assert round(results[name]["vqf9"]["total_rmse_deg"], 2) == q9, name
        assert round(results[name]["vqf6"]["total_rmse_deg"], 2) == q6, name


def test_default_method_no_worse_than_vqf_plus_0_1_deg(results):
    for name in TRIALS:
        r = results[name]
        assert r["ours9"]["total_rmse_deg"] <= r["vqf9"]["total_rmse_deg"] + 0.1, (name, r)
        assert r["ours6"]["total_rmse_deg"] <= r["vqf6"]["total_rmse_deg"] + 0.1, (name, r)
