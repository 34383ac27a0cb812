"""The recorded error model: undoing it recovers the truth within noise and quantisation."""
import numpy as np
import pytest
from scipy.stats import kurtosis

from headmon.device import counts_to_si
from headmon.simulate import invert, simulate


def _lsb_sd(desc):
    s = np.asarray(desc.sensitivities)
    return s[0:3] / np.sqrt(12), s[3:6] / np.sqrt(12), s[6:9] / np.sqrt(12)


@pytest.mark.parametrize("name", ["skate", "acts", "cal", "dizzy", "static"])
def test_inverse_error_model_recovers_truth_within_noise(name, request):
    sess = request.getfixturevalue(name)
    meta, tr = sess.truth_meta, sess.truth
    a, g, m = counts_to_si(sess.raw, sess.descriptor)
    f, w, b = invert(meta["sensor"], a, g, m, gyro_bias=tr["gyro_bias"])
    full = sess.descriptor.full_scale_si
    unsat = (np.abs(a) < 0.98 * full[0:3]).all(1) & (np.abs(g) < 0.98 * full[3:6]).all(1)
    lsb = _lsb_sd(sess.descriptor)
    for est, true, key, q in ((f, tr["specific_force"], "accel", lsb[0]), (w, tr["gyro"], "gyro", lsb[1]),
                              (b, tr["mag"], "mag", lsb[2])):
        r = (est - true)[unsat]
        sd = np.asarray(meta["sensor"][key]["noise_sd"])
        # residual = C (noise + quantisation): allow the inverse matrix's gain (< 1.1) and 15 %
        expected = np.sqrt(sd**2 + q**2) * 1.1
        assert np.all(r.std(axis=0) < 1.15 * expected), (key, r.std(axis=0), expected)
        assert np.all(np.abs(r.mean(axis=0)) < 0.2 * expected + 4 * expected / np.sqrt(len(r))), key


def test_errors_are_of_the_thesis_size(cal):
    s = cal.truth_meta["sensor"]["thesis_form"]
    C = np.asarray(s["accel_C"])
    assert np.all(np.abs(np.diag(C) - 0.96) < 0.05) and np.abs(C - np.diag(np.diag(C))).max() < 0.1
    gb = np.degrees(np.asarray(s["gyro_c_t0"]))
    assert 2 < np.abs(gb[:2]).max() < 25                   # thesis: 5.6 and -12.8 deg/s


def test_ideal_device_has_only_quantisation(tmp_path):
    sess = simulate("dizzyfix", seed=1, errors=False, noise=False)
    a, g, m = counts_to_si(sess.raw, sess.descriptor)
    lsb = np.asarray(sess.descriptor.sensitivities)
    assert np.abs(a - sess.truth["specific_force"]).max() <= lsb[0] / 2 + 1e-9
    assert np.all(np.abs(g - sess.truth["gyro"]).max(axis=0) <= lsb[3:6] / 2 + 1e-9)
    np.testing.assert_array_equal(np.diff(sess.t_ns), 10_000_000)   # no clock errors


def test_same_seed_same_device_across_scenarios(skate, cal):
    assert skate.truth_meta["sensor"] != {}  # noqa
    a = simulate("skate", seed=5, laps=1).truth_meta["sensor"]
    b = simulate("calibration", seed=5, part="mag").truth_meta["sensor"]
    assert a == b


def test_static_noise_matches_table_4_2_character(static):
    """Quantised MEMS noise: the roll/pitch gyro noise is a fraction of an LSB (most readings
    on one or two counts: far from Gaussian, as Table 4.2's kurtosis says), the
    magnetometer's several LSB (kurtosis near 3, Table 4.2: 3.1-4.4)."""
    raw = static.raw.astype(int)
    for j in (3, 4):
        counts = np.bincount(raw[:, j] - raw[:, j].min())
        assert np.sort(counts)[-2:].sum() > 0.8 * len(raw), counts
    _, _, m = counts_to_si(static.raw, static.descriptor)
    k_m = kurtosis(m, axis=0, fisher=False)
    assert np.all(np.abs(k_m - 3) < 0.5), k_m


def test_fast_paths_equal_the_reference_functions():
    from headmon.device import DEFAULT_DESCRIPTOR, si_to_counts
    from headmon.simulate.kinematics import chain, euler_zyx, rotate_inverse
    from headmon.simulate.session import si_to_counts_fast
    from headmon import quat as Q
    rng = np.random.default_rng(1)
    n = 5000
    a, g, m = rng.normal(0, 60, (n, 3)), rng.normal(0, 15, (n, 3)), rng.normal(0, 150, (n, 3))  # many saturate
    np.testing.assert_array_equal(si_to_counts_fast(a, g, m, DEFAULT_DESCRIPTOR), si_to_counts(a, g, m, DEFAULT_DESCRIPTOR))
    q = Q.normalize(rng.normal(size=(n, 4)))
    v = rng.normal(size=(n, 3))
    np.testing.assert_allclose(rotate_inverse(q, v), Q.rotate_inverse(q, v), atol=1e-12)
    ang = rng.uniform(-3, 3, (6, n))
    q1, w1 = euler_zyx(*ang)
    ez, ey, ex = np.eye(3)[2], np.eye(3)[1], np.eye(3)[0]
    q2, w2 = chain([("rot", ez, ang[0], ang[1]), ("rot", ey, ang[2], ang[3]), ("rot", ex, ang[4], ang[5])], n)
    np.testing.assert_allclose(q1, q2, atol=1e-12)
    np.testing.assert_allclose(w1, w2, atol=1e-12)
