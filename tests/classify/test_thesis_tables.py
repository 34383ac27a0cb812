"""The thesis's published numbers: Table 5.2 classified with the Table 5.1 Gaussians."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from headmon.classify.model import likelihood_ratio, load_model, predict_table, window_logliks

# Table 5.2: six events of a two-second interval from a subject not in the training set
PEAK_MG = [626.5329, 537.332, 661.9986, 605.5914, 547.5217, 650.6915]
PERIOD_MS = [470, 400, 480, 570, 550, 430]
EVENTS = {"window": [0] * 6, "peak_mg": PEAK_MG, "period_ms": PERIOD_MS}
# §5.2.2: f_b(E) = p(E|run)/p(E|walk) = 2.0039e-11 / 5.0956e-19 = 3.9327e7
P_RUN, P_WALK, RATIO = 2.0039e-11, 5.0956e-19, 3.9327e7


def test_builtin_model_holds_table_5_1():
    m = load_model("thesis-table-5.1")
    assert m.classes == ["walk", "run"] and m.features == ["peak_mg", "period_ms"]
    np.testing.assert_allclose(m.means, [[369.3, 263.58], [1043.1, 356.3]])
    np.testing.assert_allclose(m.covs[0], [[10460, -521], [-521, 931]])
    np.testing.assert_allclose(m.covs[1], [[12431, -213], [-213, 1040]])
    np.testing.assert_allclose(m.priors, [0.5, 0.5])


def test_table_5_2_is_run_with_the_thesis_likelihood_ratio():
    m = load_model("thesis-table-5.1")
    out = predict_table(m, EVENTS)
    assert out["label"].tolist() == ["run"]
    ratio = likelihood_ratio(m, EVENTS, "run", "walk")
    assert ratio == pytest.approx(RATIO, rel=0.02)
    # each density on its own, as printed in §5.2.2
    assert np.exp(out["loglik_run"][0]) == pytest.approx(P_RUN, rel=0.02)
    assert np.exp(out["loglik_walk"][0]) == pytest.approx(P_WALK, rel=0.02)
    # the thesis's printed means of the evidence
    assert out["peak_mg_mean"][0] == pytest.approx(604.95, abs=0.01)
    assert out["period_ms_mean"][0] == pytest.approx(483.3, abs=0.05)
    assert out["posterior_run"][0] > 0.999999


def test_how_the_thesis_computed_it():
    """Eq. (23) at the events' mean vector reproduces the published densities; the product
    over events (independent events) does not, so that is not what the thesis did."""
    m = load_model("thesis-table-5.1")
    X = np.column_stack([PEAK_MG, PERIOD_MS])
    at_mean = [multivariate_normal(m.means[k], m.covs[k]).pdf(X.mean(axis=0)) for k in range(2)]
    assert at_mean[1] / at_mean[0] == pytest.approx(RATIO, rel=0.005)
    product = [np.prod(multivariate_normal(m.means[k], m.covs[k]).pdf(X)) for k in range(2)]
    assert product[1] < 1e-60 and abs(np.log10(product[1] / product[0]) - np.log10(RATIO)) > 30
    # with the thesis's rounded means (604.95 mg, 483.3 ms) the agreement is 0.1 %
    rounded = [multivariate_normal(m.means[k], m.covs[k]).pdf([604.95, 483.3]) for k in range(2)]
    assert rounded[1] / rounded[0] == pytest.approx(RATIO, rel=0.002)
    # the "sum" aggregation is the product over events
    from dataclasses import replace

    ms = replace(m, aggregation="sum")
    ll = window_logliks(ms, None, EVENTS)
    np.testing.assert_allclose(np.exp(ll[0]), product, rtol=1e-9)


def test_table_5_2_through_the_command_line(tmp_path, run_main):
    import pyarrow.parquet as pq


    csv = tmp_path / "table52.csv"
    csv.write_text("window,peak_mg,period_ms\n" + "".join(f"7,{p},{d}\n" for p, d in zip(PEAK_MG, PERIOD_MS)))
    out = tmp_path / "t52.parquet"
    r = run_main(*["classify", "predict", "--features", str(csv), "--model", "thesis-table-5.1",
                                 "-o", str(out)])
    assert r.code == 0, r.output
    tb = pq.read_table(out)
    row = tb.to_pylist()[0]
    assert row["window"] == 7 and row["label"] == "run"
    assert np.exp(row["loglik_run"] - row["loglik_walk"]) == pytest.approx(RATIO, rel=0.02)
    assert tb.schema.field("peak_mg_mean").metadata[b"unit"] == b"mg"
    assert b"units" in tb.schema.metadata
    # the units of every column from the one list classify predict on a fused file uses too
    import json

    from headmon.classify.files import activity_units
    units = json.loads(tb.schema.metadata[b"units"])
    want = activity_units(["run", "walk"])
    assert units == {c: want[c] for c in tb.column_names if c in want} and set(units) == set(tb.column_names)


def test_a_window_level_model_given_only_events_is_a_clear_error():
    """A window-level model reads window features: with only events it says so (it was a TypeError)."""
    from headmon.classify.model import Model
    from headmon.errors import InputError

    m = Model(classes=["walk", "run"], features=["cadence_spm"], means=np.array([[100.0], [160.0]]),
              covs=np.array([[[25.0]], [[36.0]]]), priors=np.array([0.5, 0.5]), level="window")
    with pytest.raises(InputError, match="window-level model needs the window feature table"):
        window_logliks(m, None, EVENTS)
    with pytest.raises(InputError, match="window-level model needs the window feature table"):
        likelihood_ratio(m, EVENTS, "run", "walk")
    # with the table it classifies
    ll = window_logliks(m, {"window": [0, 1], "cadence_spm": [101.0, 158.0]})
    assert np.argmax(ll, axis=1).tolist() == [0, 1]
