"""One home for a stage file's sample rate (headmon.rate): stats, calibrate, fuse and study ask it."""
import numpy as np
import pytest

from headmon.errors import DegenerateInput
from headmon.rate import estimate_rate_hz, rate_from_metadata, sample_rate_hz


def test_metadata_rate_fusion_first_then_device_keys_in_order():
    assert rate_from_metadata({"fusion": {"rate_hz": 50}, "device": {"sample_rate_hz": 100}}) == 50.0
    assert rate_from_metadata({"fusion": {"rate_hz": 50}, "device": {"sample_rate_hz": 100}},
                              records=("device",)) == 100.0
    assert rate_from_metadata({"device": {"sampling_rate_hz": 200}}) == 200.0
    for bad in ({}, {"device": {"sample_rate_hz": 0}}, {"device": {"sample_rate_hz": True}}, {"device": "x"}):
        assert rate_from_metadata(bad) is None


def test_time_stamps_when_nothing_is_written_down():
    t = np.arange(100) * 10_000_000
    assert sample_rate_hz({}, t) == pytest.approx(100.0)
    assert sample_rate_hz({"device": {"sample_rate_hz": 256}}, t) == 256.0
    assert sample_rate_hz({}) is None
    # a drop of 4 samples does not bias the estimate when the sample index is known
    si = np.r_[np.arange(50), np.arange(54, 104)]
    assert estimate_rate_hz(si * 10_000_000, si) == pytest.approx(100.0)
    with pytest.raises(DegenerateInput):
        estimate_rate_hz([5])


def test_the_stages_use_it():
    from headmon.fuse import core
    assert core.estimate_rate_hz is estimate_rate_hz
