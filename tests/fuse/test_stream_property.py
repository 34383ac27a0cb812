"""Property: any split of a stream into batches gives exactly the output of one batch."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from headmon.fuse.core import Fuser, FuseParams
from headmon.fuse.synth import synthetic_imu

S = synthetic_imu(40, 100, seed=8)
N = len(S.t_ns)
T = S.t_ns.copy()
IDX = S.sample_index.copy()
T[2500:] += 90 * 10**9  # a 90 s gap
IDX[2500:] += 9000
IDX[1200:] += 4  # a few dropped samples (bridged)
IDX[2500:] += 4
GYR = S.gyro.copy()
GYR[700:703] = np.nan  # invalid samples
PARAMS = [FuseParams(), FuseParams(use_mag=False, fir_mode="zero_phase"), FuseParams(method="complementary"),
          FuseParams(method="kalman"), FuseParams(offline=True, offline_window_s=9, offline_overlap_s=2)]


def run(p, cuts):
    f = Fuser(p, rate_hz=100.0)  # (estimating the rate from a first batch of 1 sample is impossible)
    outs = []
    bounds = [0] + sorted(cuts) + [N]
    for a, b in zip(bounds[:-1], bounds[1:]):
        outs.append(f.update(T[a:b], IDX[a:b], GYR[a:b], S.accel[a:b], S.mag[a:b]))
    outs.append(f.finish())
    res = {}
    for topic in ("orientation", "imu_filtered"):
        parts = [o[topic] for o in outs if len(o[topic]["log_time"])]
        res[topic] = {k: np.concatenate([x[k] for x in parts]) for k in parts[0]}
    return res


WHOLE = {i: run(p, []) for i, p in enumerate(PARAMS)}


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, len(PARAMS) - 1), st.lists(st.integers(1, N - 1), max_size=5, unique=True))
def test_any_split_equals_whole(i, cuts):
    got = run(PARAMS[i], cuts)
    for topic, d in WHOLE[i].items():
        for k, v in d.items():
            assert len(got[topic][k]) == N
            if PARAMS[i].offline:
                assert np.allclose(got[topic][k], v, atol=1e-12, equal_nan=True), (topic, k)
            else:
                assert np.array_equal(got[topic][k], v, equal_nan=True), (topic, k)
