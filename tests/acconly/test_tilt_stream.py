"""headmon.fuse.tilt.TiltFuser: any split of a stream gives the same rows; gaps restart it;
NaN accelerometer rows are held and flagged; a tilted still sensor reads its tilt."""
from __future__ import annotations

import numpy as np
import pytest

from headmon import quat as Q
from headmon.fuse.core import FuseParams
from headmon.fuse.tilt import FLAG_INVALID, TiltFuser


def _stream(n=3000, rate=100.0, seed=0):
    rng = np.random.default_rng(seed)
    t = (np.arange(n) / rate * 1e9).astype(np.int64)
    t[1500:] += 3_000_000_000                                   # a 3 s gap
    idx = np.arange(n)
    idx[1500:] += 300
    rp = np.stack([np.radians(20) * np.sin(np.arange(n) / 300), np.radians(-10) + 0 * t, 0 * t], axis=1)
    f = Q.rotate_inverse(Q.from_rpy(rp), np.tile([0.0, 0.0, Q.GRAVITY], (n, 1)))   # specific force, sensor frame
    acc = f + rng.normal(0, 0.05, (n, 3))
    acc[700:705] = np.nan
    return t, idx, acc, rp


def _run(params, t, idx, acc, cuts):
    fu = TiltFuser(params, 100.0)
    outs = [fu.update(t[a:b], idx[a:b], np.full((b - a, 3), np.nan), acc[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    outs.append(fu.finish())
    o = {k: np.concatenate([x["orientation"][k] for x in outs if len(x["orientation"]["log_time"])])
         for k in ("log_time", "orientation", "flags", "accel_world")}
    return o, fu


@pytest.mark.parametrize("mode", ["causal", "zero_phase"])
def test_any_split_same_rows_and_gap_restarts(mode):
    t, idx, acc, rp = _stream()
    p = FuseParams(fir_mode=mode)
    whole, fu = _run(p, t, idx, acc, [0, len(t)])
    split, _ = _run(p, t, idx, acc, [0, 1, 17, 700, 702, 1499, 1500, 2222, len(t)])
    assert np.array_equal(whole["log_time"], t)          # one row per sample, in order
    for k in whole:
        assert np.array_equal(whole[k], split[k]), k
    assert [r[2] for r in fu.restarts] == ["start", "time gap of 3.01 s"]
    assert (whole["flags"][700:705] & FLAG_INVALID).all() and not (whole["flags"][710:] & FLAG_INVALID).any()
    # the tilt follows the truth (slow motion, 0.05 m/s^2 noise) to a fraction of a degree, away from the
    # filter's start and delay; yaw 0
    est = Q.to_rpy(whole["orientation"])
    lag = 0 if mode == "zero_phase" else 14
    err = np.degrees(est[100 + lag:1400 + lag, :2] - rp[100:1400, :2])
    assert np.abs(err).max() < 0.5 and np.abs(est[:, 2]).max() < 1e-9
    # still: gravity removed along the tilt leaves the noise
    assert np.abs(np.nanmean(whole["accel_world"][100:1400], axis=0)).max() < 0.05


def test_the_rate_is_told_as_fuser_tells_it():
    # every other sample dropped: the time stamps alone say 50 Hz, the sample index 100 Hz
    from headmon.fuse.core import Fuser

    idx = np.arange(0, 800, 2)
    t = (idx / 100.0 * 1e9).astype(np.int64)
    acc, gyr = np.tile([0.0, 0.0, Q.GRAVITY], (len(t), 1)), np.zeros((len(t), 3))
    tf, fu = TiltFuser(FuseParams(), None), Fuser(FuseParams(), None)
    tf.update(t, idx, gyr, acc)
    fu.update(t, idx, gyr, acc)
    assert tf.rate_hz == pytest.approx(100.0) and tf.rate_hz == fu.rate_hz
