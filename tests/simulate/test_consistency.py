"""Physics self-consistency of the truth: rates integrate to the orientation, acceleration
double-integrates to the path, specific force and field are the rotated world vectors."""
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from headmon import quat as Q
from headmon.quat import GRAVITY
from headmon.simulate import simulate

SESSIONS = ["skate", "acts", "cal", "dizzy", "static"]


def integrate_2nd_order(q0, w, t_s):
    """Quaternion integration with trapezoidal rates and the coning correction
    (second order; the rectangle rule of headmon.quat.integrate_gyro is first order)."""
    dt = np.diff(t_s)
    wm = 0.5 * (w[1:] + w[:-1]) * dt[:, None]
    wm = wm + np.cross(w[:-1] * dt[:, None], w[1:] * dt[:, None]) / 12.0
    steps = Q.from_rotvec(wm)
    out = np.empty((len(w), 4))
    out[0] = q0
    q = np.asarray(q0, float)
    for k in range(len(dt)):
        q = Q.mul(q, steps[k])
        out[k + 1] = q
    return out


@pytest.mark.parametrize("name", SESSIONS)
def test_integrating_true_gyro_reproduces_true_quat(name, request):
    sess = request.getfixturevalue(name)
    tr = sess.truth
    t = (sess.t_ns - sess.t_ns[0]) / 1e9
    q = integrate_2nd_order(tr["quat"][0], tr["gyro"], t)
    err = np.degrees(Q.angle_between(q, tr["quat"]))
    # 100 Hz sampling of 10 Hz turntable oscillations limits the 2nd-order scheme
    assert err.max() < (0.05 if name != "cal" else 0.2), err.max()


@pytest.mark.parametrize("name", ["skate", "acts", "cal", "dizzy"])
def test_gyro_is_exact_derivative_at_1khz(name, request):
    """At 1 kHz over the busiest 20 s the same integration agrees to a thousandth of a degree:
    the rates are the orientation's exact derivative, not an approximation."""
    sess = request.getfixturevalue(name)
    sc = sess.scenario
    rate = np.linalg.norm(sess.truth["gyro"], axis=1)
    i = int(np.argmax(np.convolve(rate, np.ones(2000), "same")))
    t0 = max(0.0, i / sess.rate_hz - 10)
    t = t0 + np.arange(20000) / 1000.0
    mo = sc.evaluate(t)
    q = integrate_2nd_order(mo["quat"][0], mo["gyro"], t)
    err = np.degrees(Q.angle_between(q, mo["quat"]))
    assert err.max() < 2e-3, err.max()


@pytest.mark.parametrize("name", ["skate", "acts", "cal", "dizzy"])
def test_double_integrating_accel_world_reproduces_position(name, request):
    sess = request.getfixturevalue(name)
    tr = sess.truth
    t = (sess.t_ns - sess.t_ns[0]) / 1e9
    a = tr["accel_world"]
    # windows of 20 s, each started from the true state (errors of 100 Hz sampling of
    # 1-30 Hz motion random-walk; at 1 kHz the same integration is sub-millimetre, below)
    worst_v = worst_p = 0.0
    for i0 in range(0, len(t) - 10, 2000):
        w = slice(i0, min(i0 + 2001, len(t)))
        v = tr["velocity"][i0] + cumulative_simpson(a[w], x=t[w], axis=0, initial=0)
        p = tr["position"][i0] + cumulative_simpson(v, x=t[w], axis=0, initial=0)
        worst_v = max(worst_v, np.abs(v - tr["velocity"][w]).max())
        worst_p = max(worst_p, np.abs(p - tr["position"][w]).max())
    assert worst_v < 0.01, worst_v
    assert worst_p < 0.03, worst_p


@pytest.mark.parametrize("name", ["skate", "acts", "dizzy"])
def test_double_integration_at_1khz_is_sub_millimetre(name, request):
    sc = request.getfixturevalue(name).scenario
    t = 8.0 + np.arange(30000) / 1000.0
    mo = sc.evaluate(t)
    v = mo["vel"][0] + cumulative_simpson(mo["acc"], x=t, axis=0, initial=0)
    p = mo["pos"][0] + cumulative_simpson(v, x=t, axis=0, initial=0)
    assert np.abs(v - mo["vel"]).max() < 1e-4
    assert np.abs(p - mo["pos"]).max() < 1e-3


@pytest.mark.parametrize("name", SESSIONS)
def test_specific_force_and_field_are_rotated_world_vectors(name, request):
    sess = request.getfixturevalue(name)
    tr = sess.truth
    f_world = Q.rotate(tr["quat"], tr["specific_force"])
    np.testing.assert_allclose(f_world, tr["accel_world"] + [0, 0, GRAVITY], atol=1e-9)
    b_world = Q.rotate(tr["quat"], tr["mag"])
    earth = np.array(sess.truth_meta["earth_field_enu_uT"])
    # disturbances (the car in activities, the rink's steel in skate) come from the scenario
    dist = sess.scenario.evaluate((sess.t_ns - sess.start_time_ns) / 1e9).get("field")
    dist = 0.0 if dist is None else dist
    np.testing.assert_allclose(b_world, np.broadcast_to(earth + dist, b_world.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(tr["quat"], axis=1), 1.0, atol=1e-12)


def test_still_is_still(static):
    tr = static.truth
    assert np.abs(tr["gyro"]).max() == 0
    assert np.abs(tr["accel_world"]).max() == 0
    np.testing.assert_allclose(np.linalg.norm(tr["specific_force"], axis=1), GRAVITY)


def test_chunked_generation_equals_whole():
    """A session spanning several chunks is continuous across their borders."""
    from headmon.simulate.session import CHUNK
    sess = simulate("activities", seed=9, subjects=1, duration=1.5 * CHUNK / 100)
    tr = sess.truth
    i = CHUNK
    d = np.abs(np.diff(tr["position"][i - 3:i + 3], axis=0)).max()
    assert d < 0.1
    # the gyro bias random walk carries its state across chunks
    jump = np.abs(tr["gyro_bias"][i] - tr["gyro_bias"][i - 1]).max()
    typical = np.abs(np.diff(tr["gyro_bias"][:i], axis=0)).max()
    assert jump <= typical * 1.5
