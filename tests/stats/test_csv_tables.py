"""The tables the commands write as CSV (`-o x.csv`) come back in: `stats --activities a.csv`
gives the statistics of `--activities a.parquet`, and a CSV that is not one of our tables is
one clear error (file, line or column, what to pass)."""
from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from headmon.mcapio.tables import read_table, write_table

NS = 10_000_000


@pytest.fixture(scope="module")
def fused(tmp_path_factory, synth):
    """Two minutes of head motion whose amplitude steps between still, walking-like and
    running-like levels every 20 s, so `classify predict` finds several activities."""
    rng = np.random.default_rng(1)
    n = 12000
    t = synth.T0 + np.arange(n, dtype=np.int64) * NS
    g = synth.burst_gain(n, 100.0, block_s=20, levels=(0.05, 1.0, 3.0))[:, None]
    ang = np.column_stack([synth.two_power_law(n, 100.0, 20, 2.0, 0, -2, rng) for _ in range(3)]) * g
    lin = np.column_stack([synth.two_power_law(n, 100.0, 1.5, 3.0, 0, -3, rng) for _ in range(3)]) * g
    return synth.write_fused(tmp_path_factory.mktemp("csv") / "m.fused.mcap", t, ang, lin)


def _same_values(a: pa.Table, b: pa.Table):
    assert a.column_names == b.column_names
    for c in a.column_names:
        x, y = a[c].to_pylist(), b[c].to_pylist()
        if pa.types.is_floating(a.schema.field(c).type):
            np.testing.assert_array_equal(np.array(x, float), np.array(y, float), err_msg=c)   # NaN == NaN here
        else:
            assert x == y, c


def test_stats_takes_the_activities_csv_of_classify_predict(fused, run_main, tmp_path):
    for name in ("a.parquet", "a.csv"):
        r = run_main("classify", "predict", fused, "-o", tmp_path / name)
        assert r.code == 0, r.err
    assert (tmp_path / "a.csv").read_text().startswith('"window","t_start_ns (ns)","t_end_ns (ns)","label"')
    for name, out in (("a.parquet", "s_pq.parquet"), ("a.csv", "s_csv.parquet")):
        r = run_main("stats", fused, "--activities", tmp_path / name, "-o", tmp_path / out)
        assert r.code == 0, r.err
    a, b = pq.read_table(tmp_path / "s_pq.parquet"), pq.read_table(tmp_path / "s_csv.parquet")
    assert len(set(a["scope"].to_pylist()) - {"all"}) >= 2   # the activities gave scopes of their own
    _same_values(a, b)
    assert a.schema.remove_metadata() == b.schema.remove_metadata()
    assert a.schema.metadata[b"units"] == b.schema.metadata[b"units"]


def test_an_activities_csv_missing_a_column_or_a_cell_is_one_clear_error(fused, run_main, tmp_path):
    r = run_main("classify", "predict", fused, "-o", tmp_path / "a.csv")
    assert r.code == 0, r.err
    lines = (tmp_path / "a.csv").read_text().splitlines()
    cells = [line.split(",") for line in lines]
    lab = cells[0].index('"label"')
    (tmp_path / "nolabel.csv").write_text("\n".join(",".join(c[:lab] + c[lab + 1:]) for c in cells) + "\n")
    r = run_main("stats", fused, "--activities", tmp_path / "nolabel.csv", "-o", tmp_path / "s.parquet")
    err = [x for x in r.err.splitlines() if x]
    assert r.code == 1 and len(err) == 1, r.err
    assert err[0].startswith(f"Error: {tmp_path / 'nolabel.csv'}: no column label") and "classify predict" in err[0]
    (tmp_path / "short.csv").write_text("\n".join(lines[:5] + [",".join(cells[5][:2])] + lines[6:]) + "\n")
    r = run_main("stats", fused, "--activities", tmp_path / "short.csv", "-o", tmp_path / "s.parquet")
    assert r.code == 1 and f"{tmp_path / 'short.csv'}, line 6: 2 cells where the header (line 1) has" in r.err
    bad_t = [list(c) for c in cells]
    bad_t[3][1] = "1.5e18"
    (tmp_path / "float.csv").write_text("\n".join(",".join(c) for c in bad_t) + "\n")
    r = run_main("stats", fused, "--activities", tmp_path / "float.csv", "-o", tmp_path / "s.parquet")
    assert r.code == 1 and "line 4: column t_start_ns holds '1.5e18', not an integer" in r.err, r.err
    assert not (tmp_path / "s.parquet").exists()


def test_read_table_gives_back_what_the_csv_of_a_table_holds(tmp_path):
    from headmon.inspect import table_to_csv

    cols = {"window": np.arange(3, dtype=np.int64),
            "t_start_ns": np.array([1_765_555_200_000_000_001, 2, 3], np.int64),
            "speed_mps": np.array([1.5, np.nan, np.inf]), "whole": np.array([1.0, 2.0, 3.0]),
            "label": np.array(["1", "walk", ""]), "device": pa.array([None, None, None], pa.string()),
            "valid": np.array([True, False, True])}
    units = {"t_start_ns": "ns", "speed_mps": "m/s", "speed_var": "(m/s)^2", "window": "1"}
    write_table(tmp_path / "t.parquet", cols, {k: v for k, v in units.items() if k != "speed_var"})
    table_to_csv(tmp_path / "t.parquet", tmp_path / "t.csv")
    tb = read_table(tmp_path / "t.csv")
    assert tb.column_names == list(cols)
    assert tb.schema.field("t_start_ns").type == pa.int64() and tb["t_start_ns"][0].as_py() == 1_765_555_200_000_000_001
    assert tb.schema.field("label").type == pa.string() and tb["label"].to_pylist() == ["1", "walk", ""]
    assert tb["device"].type == pa.string() and tb["device"].null_count == 3
    assert tb["valid"].to_pylist() == [True, False, True]
    np.testing.assert_array_equal(tb["speed_mps"].to_numpy(), [1.5, np.nan, np.inf])
    assert json.loads(tb.schema.metadata[b"units"]) == {"t_start_ns": "ns", "speed_mps": "m/s"}   # "1": no unit
    assert tb.schema.field("speed_mps").metadata == {b"unit": b"m/s"}
    assert read_table(tmp_path / "t.csv", columns=["label", "window"]).column_names == ["label", "window"]
    assert read_table(tmp_path / "t.csv", rows=0).num_rows == 0
    # a header "speed (m/s)^2" style unit in parentheses keeps its own parentheses
    (tmp_path / "v.csv").write_text("speed_var ((m/s)^2),t_ns\n0.25,7\n")
    v = read_table(tmp_path / "v.csv")
    assert json.loads(v.schema.metadata[b"units"]) == {"speed_var": "(m/s)^2"} and v["t_ns"].to_pylist() == [7]
    (tmp_path / "x.dat").write_bytes(b"\x89MCAP0\r\n")
    from headmon.errors import InputError
    with pytest.raises(InputError, match=r"x\.dat: not a Parquet file .*nor a table named \.csv; pass a table"):
        read_table(tmp_path / "x.dat", hint="pass a table")
