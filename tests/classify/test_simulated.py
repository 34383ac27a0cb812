"""On the simulator's activity sessions: Table 5.1 in kind, leave-one-subject-out accuracy,
and the real pipeline path (device counts -> headmon.fuse -> features -> classes)."""
from __future__ import annotations

import numpy as np
import pytest

from headmon.classify.simdata import simulated_session
from headmon.classify.train import build_dataset, format_confusion, loso, train_em, train_supervised

SIX = ["walk", "run", "sprint", "bike", "drive", "jump"]

# Table 5.1: supervised and unsupervised (EM) walk/run parameters of the thesis
T51 = {  # class: (mean peak, mean period, var peak, var period, cov) supervised, unsupervised
    "walk": ((369.3, 263.58, 10460, 931, -521), (368.36, 263.59, 9632.8, 917.5, -527.1)),
    "run": ((1043.1, 356.3, 12431, 1040, -213), (1043.7, 356.3, 12205, 1057, -251)),
}


def _thesis_gaps():
    """The largest EM-vs-supervised differences in Table 5.1: relative for means and
    variances, in correlation units for the covariance."""
    mean_rel = var_rel = corr = 0.0
    for s, u in T51.values():
        mean_rel = max(mean_rel, *(abs(u[i] - s[i]) / s[i] for i in (0, 1)))
        var_rel = max(var_rel, *(abs(u[i] - s[i]) / s[i] for i in (2, 3)))
        corr = max(corr, abs(u[4] - s[4]) / np.sqrt(s[2] * s[3]))
    return mean_rel, var_rel, corr


@pytest.fixture(scope="module")
def sim_truth_record():
    """Eight subjects, every activity once (about 50 min at 100 Hz), true signals."""
    return simulated_session(seed=1, subjects=8, source="truth")


@pytest.fixture(scope="module")
def sim_truth(sim_truth_record):
    return build_dataset([sim_truth_record])


def _turning(ds, rec):
    """Windows that overlap a turn of a walking or running bout."""
    w = ds.windows
    out = np.zeros(len(w["window"]), bool)
    for a, b in rec["turns_ns"]:
        out |= (w["t_start_ns"] < b) & (w["t_end_ns"] > a)
    return out


@pytest.fixture(scope="module")
def sim_pipeline():
    """The same session through the device's counts and headmon.fuse."""
    return build_dataset([simulated_session(seed=1, subjects=8, source="pipeline")])


def test_table_5_1_in_kind_em_agrees_with_supervised(sim_truth, sim_truth_record):
    """Eight simulated subjects' walk and run events: EM (Figure 2.6, no labels) finds the
    same Gaussians as supervised training, at least as closely as the thesis's did.
    Steady gait, as Table 5.1's: windows overlapping a turn (whose short, slow steps are
    neither class's Gaussian) are left out."""
    ds = sim_truth
    turning = _turning(ds, sim_truth_record)
    assert 0.03 < turning[ds.windows["label"] == "walk"].mean() < 0.4  # the walks do turn
    wr = ds.subset(np.isin(ds.windows["label"], ["walk", "run"]) & (ds.windows["purity"] >= 0.99) & ~turning)
    sup = train_supervised(wr, level="event", min_sd=None)
    em, r = train_em(wr, 2, level="event")
    assert r.converged and r.n_iter >= 2 and np.isfinite(r.loglik)
    assert sorted(em.classes) == ["run", "walk"]  # named from five labelled windows per class
    mean_rel, var_rel, corr = _thesis_gaps()
    for c in ("walk", "run"):
        ms, Ss = sup.means[sup.classes.index(c)], sup.covs[sup.classes.index(c)]
        mu, Su = em.means[em.classes.index(c)], em.covs[em.classes.index(c)]
        np.testing.assert_array_less(np.abs(mu - ms) / ms, mean_rel)
        np.testing.assert_array_less(np.abs(np.diag(Su) - np.diag(Ss)) / np.diag(Ss), var_rel)
        assert abs(Su[0, 1] - Ss[0, 1]) / np.sqrt(Ss[0, 0] * Ss[1, 1]) < corr
    # and the simulated events are Table 5.1's in kind: run peaks ~1 g with a 356 ms step,
    # walk peaks ~370 mg (its period is the step time here, not Table 5.1's 264 ms half step)
    run = sup.means[sup.classes.index("run")]
    walk = sup.means[sup.classes.index("walk")]
    assert run[1] == pytest.approx(356.3, rel=0.03)
    assert run[0] == pytest.approx(1043.1, rel=0.1) and walk[0] == pytest.approx(369.3, rel=0.1)


def test_loso_walk_vs_run_and_six_activities(sim_truth):
    ds = sim_truth
    thesis = loso(ds, classes=["walk", "run"], level="event")  # peak_mg, period_ms, as the thesis
    window = loso(ds, classes=["walk", "run"])
    six = loso(ds, classes=SIX)
    print(format_confusion(thesis), format_confusion(six), sep="\n")
    assert len(six["per_subject"]) == 8
    assert thesis["accuracy"] >= 0.97 and window["accuracy"] >= 0.97  # thesis: 29 of 30
    assert six["accuracy"] >= 0.90
    assert min(six["recall"].values()) >= 0.8


def test_end_to_end_from_device_counts_through_fuse(sim_pipeline):
    """Counts -> nominal SI -> headmon.fuse (FIR, VQF, gravity removal) -> features."""
    ds = sim_pipeline
    wr = loso(ds, classes=["walk", "run"], level="event")
    six = loso(ds, classes=SIX)
    print(format_confusion(six))
    assert wr["accuracy"] >= 0.97
    assert six["accuracy"] >= 0.90


def test_naive_bayes_variant(sim_truth):
    res = loso(sim_truth, classes=SIX, covariance="diag")
    assert res["accuracy"] >= 0.90


@pytest.mark.slow
def test_command_line_on_a_simulated_session(tmp_path, run_main):
    """headmon simulate -> ingest -> fuse -> classify train/predict/evaluate."""
    import pyarrow.parquet as pq

    sess = tmp_path / "sess"
    for args in (["simulate", "activities", "-o", str(sess), "--seed", "3", "--subjects", "3"],
                 ["ingest", str(sess / "sd"), "-o", str(sess / "raw.mcap")],
                 ["fuse", str(sess / "raw.mcap"), "-o", str(sess / "fused.mcap")]):
        res = run_main(*args)
        assert res.code == 0, (args, res.output)
    model = tmp_path / "m.json"
    res = run_main(*["classify", "train", str(sess), "-o", str(model)])  # folder: its fused.mcap + truth
    assert res.code == 0, res.output
    out = tmp_path / "act.parquet"
    res = run_main(*["classify", "predict", str(sess / "fused.mcap"), "--model", str(model), "-o", str(out)])
    assert res.code == 0, res.output
    tb = pq.read_table(out)
    from headmon.classify.files import read_truth
    from headmon.classify.train import window_labels

    tr = read_truth(sess / "truth.parquet")
    lab, pur = window_labels(tb.column("t_start_ns").to_numpy(), tb.column("t_end_ns").to_numpy(), tr["t_ns"], tr["label"])
    pred = np.asarray(tb.column("label").to_pylist())
    ok = pur >= 0.8
    assert np.mean(pred[ok] == lab[ok]) >= 0.9  # resubstitution on the training session
    res = run_main(*["classify", "evaluate", str(sess), "--only", "walk,run", "--level", "event"])
    assert res.code == 0, res.output
    assert "leave-one-subject-out" in res.output
