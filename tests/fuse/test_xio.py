"""Real 9-axis recording with a magnetic disturbance (xio Fusion's sensor_data.csv)."""
from pathlib import Path

import numpy as np
import pytest

from headmon.fuse.core import FLAG_MAG_REJECTED, FuseParams, fuse

CSV = Path(__file__).resolve().parents[1] / "data" / "xio" / "sensor_data.csv"


@pytest.mark.parametrize("offline", [False, True], ids=["online", "offline"])
def test_magnetic_disturbance_near_105_s_is_flagged(offline):
    d = np.genfromtxt(CSV, delimiter=",", skip_header=1)
    t_s = d[:, 0]
    t = np.round(t_s * 1e9).astype(np.int64)
    r = fuse(t, np.deg2rad(d[:, 1:4]), d[:, 4:7] * 9.80665, d[:, 7:10], params=FuseParams(offline=offline))
    fl = (r.flags & FLAG_MAG_REJECTED).astype(bool)
    # PROVENANCE.md: about 20 s of disturbance near t = 105-125 s; we see it at 100.5-116.7 s
    assert fl[(t_s > 102) & (t_s < 116)].mean() > 0.95
    assert fl[t_s > 125].mean() < 0.01
    if offline:  # knows the undisturbed field from the start; online VQF takes ~55 s to trust it here
        assert fl[(t_s > 10) & (t_s < 60)].mean() < 0.05
    assert np.all(np.isfinite(r.orientation))
