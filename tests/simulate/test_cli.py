"""``headmon simulate`` from the shell: exit codes, what it writes and prints."""
import json


def test_help(run_main):
    r = run_main("simulate", "--help")
    assert r.code == 0 and "Example:" in r.output and "--duration" in r.output


def test_skate_writes_the_session_and_lists_it(tmp_path, run_main):
    r = run_main("simulate", "skate", "-o", tmp_path / "s", "--seed", 1, "--laps", 1)
    assert r.code == 0, r.output
    for name in ("sd/log0000.hmlog", "serial.cap", "truth.parquet", "truth.json"):
        assert (tmp_path / "s" / name).is_file()
        assert name in r.output
    meta = json.loads((tmp_path / "s" / "truth.json").read_text())
    assert meta["scenario"] == "skate" and len(meta["half_laps"]) == 2


def test_calibration_writes_one_folder_per_part(tmp_path, run_main):
    r = run_main("simulate", "calibration", "-o", tmp_path, "--seed", 2)
    assert r.code == 0, r.output
    for part in ("six-pose", "turntable", "mag", "multi-pose"):
        assert (tmp_path / part / "truth.parquet").is_file()
    assert (tmp_path / "turntable" / "reference.csv").is_file()
    assert not (tmp_path / "mag" / "reference.csv").exists()
    metas = [json.loads((tmp_path / p / "truth.json").read_text()) for p in ("six-pose", "mag")]
    assert metas[0]["sensor"] == metas[1]["sensor"]        # one device


def test_bad_options_exit_1_with_one_line(tmp_path, run_main):
    for args in (["calibration", "--duration", "5"], ["activities", "--laps", "2"], ["skate", "--part", "mag"]):
        code, _, err = run_main("simulate", *args, "-o", tmp_path / "x")
        assert code == 1 and err.startswith("Error: ") and len(err.strip().splitlines()) == 1, err


def test_duration_and_link_options(tmp_path, run_main):
    r = run_main("simulate", "static", "-o", tmp_path, "--duration", 12, "--packet-loss", 0.05, "--csv")
    assert r.code == 0, r.output
    meta = json.loads((tmp_path / "truth.json").read_text())
    assert meta["n_samples"] == 1200 and meta["link"]["packets_lost"] > 0
    lines = (tmp_path / "session.csv").read_text().splitlines()
    assert lines[0].startswith("Time (s),Gyroscope X (deg/s)") and len(lines) == 1201


def test_quiet_prints_nothing(tmp_path, run_main):
    r = run_main("-q", "simulate", "static", "-o", tmp_path, "--duration", 2)
    assert r.code == 0 and r.output == ""
    assert (tmp_path / "truth.json").is_file()
