"""One parameter source: classify's --window and --hop come from FeatureParams."""
from __future__ import annotations

import dataclasses

import pytest


@pytest.fixture(scope="module")
def fused(tmp_path_factory, synth_fn, concat_fn, write_fused_fn):
    d = tmp_path_factory.mktemp("fused")
    rec = concat_fn([synth_fn("walk", 40, seed=1), synth_fn("run", 40, seed=11), synth_fn("still", 40, seed=21)])
    p = write_fused_fn(d / "s.mcap", rec)
    (d / "labels.csv").write_text(f"file,subject,start_s,end_s,label\n{p.name},S1,0,40,walk\n{p.name},S1,40,80,run\n"
                                  f"{p.name},S1,80,120,still\n")
    return p, d / "labels.csv"


def test_predict_without_options_is_the_library_with_default_parameters(fused, run_main, same_output, tmp_path):
    from headmon.classify.features import FeatureParams
    from headmon.classify.files import classify_file

    src, _ = fused
    code, _, err = run_main("classify", "predict", src, "-o", tmp_path / "cli.parquet")
    assert code == 0, err
    classify_file(src, "headmon-default", tmp_path / "lib.parquet")
    same_output(tmp_path / "cli.parquet", tmp_path / "lib.parquet")
    classify_file(src, "headmon-default", tmp_path / "other.parquet", params=FeatureParams(window_s=3.0))
    with pytest.raises(AssertionError):
        same_output(tmp_path / "cli.parquet", tmp_path / "other.parquet")


def test_train_takes_the_dataclass_defaults_and_predict_the_models(fused, run_main, tmp_path):
    import pyarrow.parquet as pq

    from headmon.classify.features import FeatureParams
    from headmon.classify.model import load_model

    src, labels = fused
    code, _, err = run_main("classify", "train", src, "--labels", labels, "-o", tmp_path / "m.json")
    assert code == 0, err
    assert load_model(tmp_path / "m.json").feature_params == dataclasses.asdict(FeatureParams())
    code, _, err = run_main("classify", "train", src, "--labels", labels, "--window", "4", "-o", tmp_path / "m4.json")
    assert code == 0, err
    assert load_model(tmp_path / "m4.json").params == FeatureParams(window_s=4.0)
    # predict without --window windows as the model was trained; --hop alone keeps the model's window
    for argv, width_s in (([], 4.0), (["--hop", "2"], 4.0), (["--window", "2"], 2.0)):
        code, _, err = run_main("classify", "predict", src, "--model", tmp_path / "m4.json", *argv,
                                "-o", tmp_path / "a.parquet")
        assert code == 0, err
        t = pq.read_table(tmp_path / "a.parquet")
        widths = (t.column("t_end_ns").to_numpy() - t.column("t_start_ns").to_numpy()) / 1e9
        assert abs(widths[0] - width_s) < 0.02, (argv, widths[:3])


@pytest.mark.parametrize("cmd", [["predict", "x.mcap"], ["train", "x.mcap"], ["evaluate", "x.mcap"]])
@pytest.mark.parametrize("argv", [["--hop", "inf"], ["--window", "0"], ["--window", "nan"], ["--hop", "-1"]])
def test_window_and_hop_are_checked_at_parsing(cmd, argv, run_main, tmp_path):
    code, _, err = run_main("classify", *cmd, *argv, "-o", tmp_path / "o.json")
    assert code == 2 and argv[0] in err and "Traceback" not in err, err


def test_training_defaults_are_written_once():
    """`classify train/evaluate`'s --min-purity, --name-windows and --priors defaults and the
    training functions' keyword defaults are headmon.classify.train's constants."""
    import inspect

    import click

    from headmon.classify import train as T
    from headmon.cli.classify import classify

    ctx = click.Context(classify)
    opts = {}
    for sub in ("train", "evaluate"):
        for p in classify.get_command(ctx, sub).params:
            opts.setdefault(sub, {})[p.name] = p.default
    assert opts["train"]["min_purity"] == opts["evaluate"]["min_purity"] == T.MIN_PURITY
    assert opts["train"]["name_windows"] == T.NAME_WINDOWS and opts["train"]["priors"] == T.PRIORS
    sig = {f: inspect.signature(getattr(T, f)).parameters for f in ("train_supervised", "train_em", "loso")}
    assert {sig[f]["min_purity"].default for f in sig} == {T.MIN_PURITY}
    assert sig["train_em"]["name_windows"].default == T.NAME_WINDOWS
    assert sig["train_supervised"]["priors"].default == T.PRIORS
