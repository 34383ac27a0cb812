"""headmon.stillness is the one still detector: with each stage's parameters it decides as the
detector that stage had before (written out below as it was) on simulated recordings."""
import warnings

import numpy as np
import pytest

import headmon.simulate as sim
from headmon.calibrate.noise import STILL_LIMITS, STILL_NOISE_RATIO, check_still
from headmon.calibrate.static import StaticParams, still_mask
from headmon.device import counts_to_si
from headmon.errors import DegenerateInput
from headmon.fuse.align import still_window
from headmon.stillness import StillParams, moving_mean, moving_std
from headmon.stillness import still_mask as shared_still_mask


@pytest.fixture(scope="module", params=["calibration", "dizzyfix", "static"])
def recording(request):
    s = sim.simulate(request.param, seed=1, **({"duration": 90.0} if request.param == "static" else {}))
    a, g, _ = counts_to_si(np.asarray(s.raw), s.descriptor)
    return request.param, a, g


def _old_static(accel, gyro, fs, p):
    """calibrate/static.py's detector: windowed sd (largest axis) under an adaptive threshold,
    mean rate near the median rate of the candidate windows."""
    w = max(3, int(round(p.window_s * fs)))
    sa = moving_std(accel, w).max(axis=1)
    ok = sa <= np.clip(p.noise_factor * np.percentile(sa, 10), *p.accel_std_range_mps2)
    sg = moving_std(gyro, w).max(axis=1)
    ok &= sg <= np.clip(p.noise_factor * np.percentile(sg, 10), *p.gyro_std_range_rad_s)
    mg = moving_mean(gyro, w)
    return ok & (np.linalg.norm(mg - np.median(mg[ok], axis=0), axis=1) <= p.gyro_rate_max_rad_s)


def _old_noise_still(x, limit):
    """calibrate/noise.py's check: no axis spreads beyond both the limit and 10x its white noise."""
    sd, white = x.std(axis=0), np.diff(x, axis=0).std(axis=0) / np.sqrt(2)
    return not np.any((sd > limit) & (sd > STILL_NOISE_RATIO * white))


def _old_align_still(gyro, accel, gyro_tol, acc_tol):
    """fuse/align.py's check: every gyro norm and accelerometer-norm deviation under its tolerance."""
    g, a = np.linalg.norm(gyro, axis=1), np.linalg.norm(accel, axis=1)
    return g.max() <= gyro_tol and np.abs(a - np.median(a)).max() <= acc_tol


def test_calibration_still_periods_are_the_old_detectors(recording):
    name, a, g = recording
    for p in (StaticParams(), StaticParams(window_s=1.0, noise_factor=3.0)):
        old = _old_static(a, g, 100.0, p)
        assert np.array_equal(still_mask(a, g, 100.0, p), old)
        if name == "calibration":
            assert 0.2 < old.mean() < 0.9  # poses and the turns between them: both kinds present


def test_noise_stillness_is_the_old_check(recording):
    name, a, g = recording
    decisions = []
    for i0, n in ((0, 6000), (len(a) // 2, 3000)):
        for key, x in (("accel", a[i0:i0 + n]), ("gyro", g[i0:i0 + n])):
            limit = STILL_LIMITS[key][0]
            old = _old_noise_still(x, limit)
            p = StillParams(window_s=None, noise_factor=STILL_NOISE_RATIO, floor="diff", gyro_rate_max=None,
                            accel_sd_range=(limit, np.inf) if key == "accel" else None,
                            gyro_sd_range=(limit, np.inf) if key == "gyro" else None)
            mask = shared_still_mask(x if key == "accel" else None, x if key == "gyro" else None, 100.0, p)
            assert mask.all() == old and mask.any() == old, (key, i0)
            decisions.append(old)
        try:
            check_still({"accel": a[i0:i0 + n], "gyro": g[i0:i0 + n]}, 100.0)
            raised = False
        except DegenerateInput:
            raised = True
        assert raised == (not all(decisions[-2:]))
    assert all(decisions) == (name == "static")


def test_alignment_stillness_is_the_old_check(recording):
    _, a, g = recording
    seen = set()
    for i0 in range(0, len(a) - 200, len(a) // 7):
        for tol in ((0.1, 0.5), (0.5, 2.0)):
            old = _old_align_still(g[i0:i0 + 200], a[i0:i0 + 200], *tol)
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                still_window(g[i0:], a[i0:], 100.0, 2.0, *tol)
            assert (len(w) == 0) == old, (i0, tol)
            seen.add(old)
    assert seen == {True, False}  # both decisions are exercised
