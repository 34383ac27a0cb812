"""One parameter source: `headmon stats`'s options come from StatsParams."""
from __future__ import annotations

import numpy as np
import pytest

NS = 10_000_000


def test_cli_without_options_is_the_library_with_default_parameters(synth, run_main, same_output, tmp_path):
    from headmon.stats import StatsParams, stats_file

    rng = np.random.default_rng(4)
    n = 4000   # 40 s at 100 Hz: above the default --min-duration, so the statistics are numbers
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    src = synth.write_fused(tmp_path / "f.fused.mcap", t, 30 * rng.standard_normal((n, 3)), rng.standard_normal((n, 3)))
    code, _, err = run_main("stats", src, "-o", tmp_path / "cli.parquet", "--spectra", tmp_path / "cli_spec.parquet")
    assert code == 0, err
    stats_file(src, tmp_path / "lib.parquet", spectra_out=tmp_path / "lib_spec.parquet")
    same_output(tmp_path / "cli.parquet", tmp_path / "lib.parquet")
    same_output(tmp_path / "cli_spec.parquet", tmp_path / "lib_spec.parquet")
    # and the comparison can fail: another parameter gives another table
    stats_file(src, tmp_path / "other.parquet", params=StatsParams(segment_s=2.56))
    with pytest.raises(AssertionError):
        same_output(tmp_path / "cli.parquet", tmp_path / "other.parquet")


def test_options_are_the_dataclass_fields():
    from headmon.cli.stats import stats
    from headmon.params import option_name, user_fields
    from headmon.stats import StatsParams

    opts = {o.opts[0]: o for o in stats.params}
    p = StatsParams()
    for f in user_fields(StatsParams):
        assert opts[option_name(f)].default == getattr(p, f.name)
    assert opts["--segment"].default == 5.12 and opts["--turn-end"].default == p.turn_end_dps
