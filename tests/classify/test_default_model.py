"""The built-in headmon-default model: retraining it as its file records gives the same model,
it is the default of `classify predict`, and thesis-table-5.1 warns on a recording's events."""
from __future__ import annotations

import json
import shlex

import numpy as np
import pyarrow.parquet as pq
import pytest

from headmon.classify.default_model import PATH, data_sha256, run_commands
from headmon.classify.model import DEFAULT_MODEL, load_model

CLASSES = ["bike", "drive", "jump", "run", "sprint", "still", "walk"]  # six activities and still


def test_the_shipped_file_is_the_default_six_activity_window_model():
    m = load_model(DEFAULT_MODEL)
    assert m.name == DEFAULT_MODEL and m.level == "window" and m.covariance == "diag"
    assert m.classes == CLASSES and np.allclose(m.priors, 1 / 7)
    assert m.features == ["cadence_spm", "acc_rms_u", "acc_rms_h", "gyro_rms_h", "turn_rate_dps"]
    assert m.params.window_s == 2.0 and m.training["rate_hz"] == 100.0
    r = m.training["recipe"]
    assert r["simulator"]["seed"] == 2012 and all(c.startswith("headmon ") for c in r["commands"])
    assert "--naive-bayes" in r["commands"][-1] and "{output}" in r["commands"][-1]
    assert len(r["data_sha256"]) == 64


@pytest.mark.slow
def test_retraining_as_recorded_gives_the_same_model(tmp_path):
    """Runs the commands recorded in the shipped file (about 10 s of CPU: two simulated
    sessions of eight subjects, ingest, fuse, train) and compares the models. Tolerance:
    class means, covariances and priors within 1e-9 relative (+1e-12 absolute), training
    window counts equal; on one machine the file comes out byte-identical, the tolerance
    is for other numpy/scipy builds."""
    shipped = json.loads(PATH.read_text())
    recipe = shipped["training"]["recipe"]
    out = tmp_path / "again.json"
    run_commands([shlex.join(shlex.split(c)[1:]) for c in recipe["commands"]], tmp_path, out)
    again = json.loads(out.read_text())
    same_data = data_sha256(tmp_path) == recipe["data_sha256"]
    hint = ("the simulator's output changed (the SD logs' sha256 differs): run `make default-model` and "
            "commit pipeline/classify/headmon-default.json" if not same_data else
            "same simulated data, different training or features: run `make default-model` if that is intended")
    for k in ("level", "covariance", "features", "log_features", "feature_params"):
        assert again[k] == shipped[k], f"{k}: {hint}"
    assert [c["name"] for c in again["classes"]] == [c["name"] for c in shipped["classes"]], hint
    for a, b in zip(again["classes"], shipped["classes"]):
        assert a["count"] == b["count"], f"{a['name']} count {a['count']} vs {b['count']}: {hint}"
        for k in ("mean", "cov", "prior"):
            np.testing.assert_allclose(a[k], b[k], rtol=1e-9, atol=1e-12, err_msg=f"{a['name']} {k}: {hint}")
    for k in ("samples", "subjects", "rate_hz", "min_sd", "min_purity", "method"):
        assert again["training"][k] == shipped["training"][k], f"training.{k}: {hint}"


def test_predict_without_model_uses_headmon_default(tmp_path, synth_fn, concat_fn, write_fused_fn, run_main):
    rec = concat_fn([synth_fn("walk", 20, seed=1), synth_fn("run", 20, seed=11)])
    p = write_fused_fn(tmp_path / "x.fused.mcap", rec)
    a, b = tmp_path / "a.parquet", tmp_path / "b.parquet"
    code, _, err = run_main("classify", "predict", p, "-o", a)
    assert code == 0, err
    code, _, err = run_main("classify", "predict", p, "--model", DEFAULT_MODEL, "-o", b)
    assert code == 0, err
    ta, tb = pq.read_table(a), pq.read_table(b)
    assert json.loads(ta.schema.metadata[b"model"])["name"] == DEFAULT_MODEL
    assert ta.column("label").to_pylist() == tb.column("label").to_pylist()
    assert sorted(c[len("posterior_"):] for c in ta.column_names if c.startswith("posterior_")) == CLASSES


def test_thesis_model_warns_in_one_line_on_a_recording_not_on_thesis_features(tmp_path, synth_fn, write_fused_fn,
                                                                              run_main):
    p = write_fused_fn(tmp_path / "x.fused.mcap", synth_fn("walk", 20, seed=1))
    code, _, err = run_main("classify", "predict", p, "--model", "thesis-table-5.1", "-o", tmp_path / "t.parquet")
    assert code == 0, err
    warn = [line for line in err.splitlines() if line.startswith("Warning:")]
    assert len(warn) == 1 and "thesis-table-5.1" in warn[0] and "half a step" in warn[0] and DEFAULT_MODEL in warn[0]
    code, _, err = run_main("classify", "predict", p, "-o", tmp_path / "d.parquet")
    assert code == 0 and "Warning" not in err
    # the thesis's own table (Table 5.2's events) is what the model is for: no warning
    csv = tmp_path / "t52.csv"
    csv.write_text("window,peak_mg,period_ms\n0,600,400\n0,610,380\n")
    code, _, err = run_main("classify", "predict", "--features", csv, "--model", "thesis-table-5.1",
                            "-o", tmp_path / "f.parquet")
    assert code == 0 and "Warning" not in err


def test_evaluate_against_a_truth_parquet(tmp_path, run_main):
    """--labels takes a simulator truth.parquet for a fused file that is not beside it (the demo's)."""
    sess = tmp_path / "sess"
    for argv in (("simulate", "activities", "-o", sess, "--seed", "5", "--subjects", "1", "--activities",
                  "walk,drive", "--bout-s", "20"),
                 ("ingest", sess / "sd", "-o", tmp_path / "x.raw.mcap"),
                 ("fuse", tmp_path / "x.raw.mcap", "-o", tmp_path / "x.fused.mcap")):
        code, _, err = run_main("-q", *argv)
        assert code == 0, (argv, err)
    code, _, err = run_main("classify", "evaluate", tmp_path / "x.fused.mcap", "--model", DEFAULT_MODEL)
    assert code == 1 and "--labels" in err  # no truth beside it
    code, out, err = run_main("-q", "classify", "evaluate", tmp_path / "x.fused.mcap", "--model", DEFAULT_MODEL,
                              "--labels", sess / "truth.parquet", "--only", "walk,drive")
    assert code == 0, err
    acc = float(out.strip().splitlines()[-1].split()[1])
    assert "fixed model headmon-default" in out and acc >= 0.9
