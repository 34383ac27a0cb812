"""Kaiser FIR (thesis §2.3.2 eqs. 6-8, §4.5.1)."""
import numpy as np
import pytest
import scipy.signal

from headmon.errors import ConfigError
from headmon.fuse import fir as F


def test_design_formulas_reproduce_thesis_figures():
    d = F.kaiser_design(50, 6, 11, 100)
    assert d.delta_f == pytest.approx(0.1)  # eq. (7): 5 Hz / 50 Hz
    assert d.beta_estimate == pytest.approx(4.55, abs=0.005)  # eq. (8); thesis: 4.55
    # eq. (6) as printed gives 29.28; the thesis quotes 29.8 (within 2 %, see fir.py)
    assert d.order_estimate == pytest.approx(29.28, abs=0.01)
    assert d.order_estimate == pytest.approx(29.8, rel=0.02)


def test_thesis_final_filter_m28_beta411_meets_spec_and_delays_140ms():
    h = F.kaiser_taps(F.THESIS_ORDER, F.THESIS_BETA, 6.0, 100.0)
    assert len(h) == 29 and F.THESIS_ORDER == 28 and F.THESIS_BETA == 4.11
    assert np.allclose(h, h[::-1])  # linear phase
    assert h.sum() == pytest.approx(1.0)
    w, H = scipy.signal.freqz(h, worN=1 << 14, fs=100)
    db = 20 * np.log10(np.abs(H) + 1e-300)
    assert db[np.searchsorted(w, 6.0)] == pytest.approx(-6.0, abs=0.3)  # cut-off
    assert db[w >= 11.0].max() <= -50.0  # 50 dB stop band from 11 Hz
    assert db[w <= 2.0].min() > -0.5  # pass band
    assert F.delay_s(F.THESIS_ORDER, 100.0) == pytest.approx(0.140)
    # measured: a step is half way up after 14 samples = 140 ms
    x = np.r_[np.zeros(100), np.ones(100)]
    y = F.fir_filter(x, h, "causal")
    assert np.argmax(y >= 0.5) - 100 == 14
    _, gd = scipy.signal.group_delay((h, [1.0]), w=[1.0], fs=100)
    assert gd[0] == pytest.approx(14.0)


def test_zero_phase_is_causal_shifted_and_streams_like_whole():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 3)).cumsum(axis=0)
    h = F.kaiser_taps()
    yc = F.fir_filter(x, h, "causal")
    yz = F.fir_filter(x, h, "zero_phase")
    assert yc.shape == yz.shape == x.shape
    assert np.allclose(yz[:-14], yc[14:])
    for mode in F.MODES:
        f = F.FirFilter(h, mode)
        parts = [f.update(x[a:b]) for a, b in [(0, 3), (3, 10), (10, 257), (257, 500)]]
        tail = f.finish()
        if tail is not None:
            parts.append(tail)
        assert np.allclose(np.concatenate(parts), F.fir_filter(x, h, mode))


def test_constant_input_passes_unchanged_from_the_first_sample():
    x = np.full((50, 2), 9.81)
    for mode in F.MODES:
        assert np.allclose(F.fir_filter(x, F.kaiser_taps(), mode), 9.81)


def test_bad_design_parameters_are_config_errors():
    with pytest.raises(ConfigError):
        F.kaiser_taps(order=27)
    with pytest.raises(ConfigError):
        F.kaiser_design(50, 11, 6, 100)
    with pytest.raises(ConfigError):
        F.FirFilter(F.kaiser_taps(), "filtfilt")
