"""Orientation error against the simulator's truth (headmon.simulate: skate, activities)."""
import numpy as np
import pytest

from headmon import quat as Q
from headmon.fuse.core import FuseParams, fuse

simulate_mod = pytest.importorskip("headmon.simulate", reason="headmon.simulate not available")


def _session(name, **kw):
    try:
        return simulate_mod.simulate(name, seed=1, errors=False, **kw)  # ideal device: no calibration needed
    except (ImportError, ModuleNotFoundError) as e:
        pytest.skip(f"scenario {name} not available yet ({e})")


def _si(sess):
    from headmon.device import counts_to_si
    return counts_to_si(np.asarray(sess.raw), sess.descriptor)


# Stated accuracy, measured 2026-12-12 (total RMSE after the first 5 s, degrees; ideal device):
#   skate (2 laps): 9-axis total 16.3, 6-axis inclination 10.6 -- sustained centripetal
#     acceleration in the turns biases the accelerometer's gravity reference (open issue);
#   activities (1 subject): 9-axis total 5.2, 6-axis inclination 2.9.
# Limits are those figures with ~25 % margin, so a regression fails.
LIMITS = {"skate": (20.0, 13.0), "activities": (6.5, 3.6)}


@pytest.mark.parametrize("name,kw", [("skate", {"laps": 2}), ("activities", {"subjects": 1})])
def test_orientation_error_against_simulated_truth(name, kw):
    sess = _session(name, **kw)
    acc, gyr, mag = _si(sess)
    q_true = sess.truth["quat"]
    B = np.asarray(sess.truth_meta["earth_field_enu_uT"], float)  # the simulated field has a declination
    decl = float(np.rad2deg(np.arctan2(B[0], B[1])))
    r = fuse(sess.t_ns, gyr, acc, mag, sess.sample_index, rate_hz=sess.descriptor.sample_rate_hz,
             params=FuseParams(declination_deg=decl))
    tot, _, incl = Q.heading_inclination_error(r.orientation, q_true)
    sl = slice(int(5 * sess.descriptor.sample_rate_hz), None)
    total_deg = np.rad2deg(np.sqrt(np.nanmean(tot[sl] ** 2)))
    r6 = fuse(sess.t_ns, gyr, acc, None, sess.sample_index, rate_hz=sess.descriptor.sample_rate_hz,
              params=FuseParams(use_mag=False))
    _, _, incl6 = Q.heading_inclination_error(r6.orientation, q_true)
    incl6_deg = np.rad2deg(np.sqrt(np.nanmean(incl6[sl] ** 2)))
    print(f"{name}: 9-axis total RMSE {total_deg:.2f} deg, 6-axis inclination RMSE {incl6_deg:.2f} deg")
    assert total_deg < LIMITS[name][0]
    assert incl6_deg < LIMITS[name][1]
