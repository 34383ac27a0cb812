"""Audit fixes: unreadable label/feature/model files named, feature names listed, --min-purity
range, readable help, evaluate's output folder checked first, a meaningful evaluate example."""
from __future__ import annotations

import os

import numpy as np
import pytest



@pytest.fixture(scope="module")
def sessions(tmp_path_factory, synth_fn, concat_fn, write_fused_fn):
    """Three subjects: 30 s walk + 30 s run each, with a labels CSV."""
    d = tmp_path_factory.mktemp("audit")
    rows = ["file,subject,start_s,end_s,label"]
    paths = []
    for s in range(3):
        rec = concat_fn([synth_fn("walk", 30, seed=s), synth_fn("run", 30, seed=10 + s)])
        p = write_fused_fn(d / f"subj{s}.mcap", rec)
        paths.append(p)
        rows += [f"{p.name},S{s},0,30,walk", f"{p.name},S{s},30,60,run"]
    labels = d / "labels.csv"
    labels.write_text("\n".join(rows) + "\n")
    junk = d / "random.bin"
    junk.write_bytes(bytes([0x9c, 0x00, 0xff]) + np.random.default_rng(0).bytes(500))
    return paths, labels, junk


def _one_error_line(code, err, *needles):
    assert code == 1, err
    assert err.startswith("Error: ") and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)


@pytest.mark.parametrize("cmd", ["train", "evaluate"])
def test_binary_labels_file_is_named(run_main, tmp_path, sessions, cmd):
    paths, _, junk = sessions
    extra = ["-o", str(tmp_path / "m.json")] if cmd == "train" else []
    code, _, err = run_main("classify", cmd, str(paths[0]), "--labels", str(junk), *extra)
    _one_error_line(code, err, "random.bin: not a text CSV labels file")
    assert "codec" not in err


def test_predict_bad_feature_tables_and_model_folder(run_main, tmp_path, sessions):
    paths, _, junk = sessions
    out = tmp_path / "p.parquet"
    code, _, err = run_main("classify", "predict", "--features", str(junk), "--model", "thesis-table-5.1",
                       "-o", str(out))
    _one_error_line(code, err, "random.bin: not a text CSV feature table")
    wrong = tmp_path / "session.csv"
    wrong.write_text("Time (s),Gyroscope X (deg/s)\n0.0,1.0\n0.01,2.0\n")
    code, _, err = run_main("classify", "predict", "--features", str(wrong), "--model", "thesis-table-5.1",
                       "-o", str(out))
    _one_error_line(code, err, "session.csv", "window")
    wrong.write_text("window,peak_mg\n0,300\n")
    code, _, err = run_main("classify", "predict", "--features", str(wrong), "--model", "thesis-table-5.1",
                       "-o", str(out))
    _one_error_line(code, err, "session.csv lacks the model's feature(s) period_ms")
    code, _, err = run_main("classify", "predict", str(paths[0]), "--model", str(tmp_path), "-o", str(out))
    _one_error_line(code, err, "is a directory, not a model JSON file", "--model takes a model JSON file")
    assert "Errno" not in err and not out.exists()


@pytest.mark.parametrize("level,bad,valid", [("window", "bogus", "cadence_spm"), ("event", "cadence_spm", "period_ms")])
def test_unknown_feature_names_list_the_valid_ones(run_main, tmp_path, sessions, level, bad, valid):
    paths, labels, _ = sessions
    code, _, err = run_main("classify", "train", str(paths[0]), "--labels", str(labels), "--level", level,
                       "--features", bad, "-o", str(tmp_path / "m.json"))
    _one_error_line(code, err, "--features", f"unknown {level} feature(s) {bad}", f"valid {level} features:", valid)


@pytest.mark.parametrize("cmd", ["train", "evaluate"])
@pytest.mark.parametrize("value", ["2", "-1"])
def test_min_purity_must_be_a_fraction(run_main, tmp_path, sessions, cmd, value):
    paths, labels, _ = sessions
    code, _, err = run_main("classify", cmd, str(paths[0]), "--labels", str(labels), "--min-purity", value,
                       "-o", str(tmp_path / "m.json"))
    assert code == 2 and "Invalid value for '--min-purity'" in err and "0<=x<=1" in err


@pytest.mark.parametrize("cmd", ["train", "evaluate"])
def test_help_does_not_break_feature_names(run_main, cmd):
    from headmon.classify.train import DEFAULT_LOG_FEATURES, DEFAULT_WINDOW_FEATURES
    code, out, _ = run_main("classify", cmd, "--help")
    assert code == 0
    words = set(out.replace(",", " ").replace("(", " ").replace(")", " ").replace(".", " ").split())
    for name in (*DEFAULT_WINDOW_FEATURES, *DEFAULT_LOG_FEATURES, "peak_mg", "period_ms"):
        assert name in words, name


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_evaluate_checks_its_output_folder_first_unprivileged(run_main, tmp_path, sessions):
    paths, labels, _ = sessions
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        code, out, err = run_main("classify", "evaluate", *map(str, paths), "--labels", str(labels),
                             "-o", str(ro / "r.json"))
        _one_error_line(code, err, "permission denied")
        assert "recall" not in out
    finally:
        ro.chmod(0o700)


def test_evaluate_checks_its_output_folder_first(run_main, tmp_path, sessions):
    paths, labels, _ = sessions
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")                      # a file where a folder is needed: unwritable even for root
    code, out, err = run_main("classify", "evaluate", *map(str, paths), "--labels", str(labels),
                         "-o", str(blocker / "sub" / "r.json"))
    _one_error_line(code, err, "cannot write", "a file stands where a folder is needed")
    assert "recall" not in out and "samples" not in err      # nothing was read or evaluated
    code, out, err = run_main("classify", "evaluate", *map(str, paths), "--labels", str(labels),
                         "-o", str(tmp_path / "new" / "r.json"))
    assert code == 0 and (tmp_path / "new" / "r.json").exists()   # a missing folder is created, as elsewhere


def test_evaluate_help_example_is_meaningful(run_main, tmp_path, sessions):
    """The old example (`evaluate ... --model thesis-table-5.1 --only walk,run`) calls this
    detector's walking running: Table 5.1's walking period is half a step. The example now
    trains a walk/run model here and evaluates it; on held-out subjects it separates them."""
    code, out, _ = run_main("classify", "evaluate", "--help")
    assert "--model thesis-table-5.1 --only walk,run" not in out and "half" in out
    paths, labels, _ = sessions
    model = tmp_path / "walkrun.json"
    code, _, err = run_main("classify", "train", *map(str, paths[:2]), "--labels", str(labels), "--level", "event",
                       "--only", "walk,run", "-o", str(model))
    assert code == 0, err
    code, out, err = run_main("classify", "evaluate", str(paths[2]), "--labels", str(labels), "--model", str(model),
                         "--only", "walk,run")
    assert code == 0, err
    recall = {ln.split()[0]: float(ln.split()[-1]) for ln in out.splitlines() if ln.split()[:1] in (["walk"], ["run"])}
    assert recall["walk"] > 0.8 and recall["run"] > 0.8, out
