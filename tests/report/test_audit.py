"""Audit fixes: report writes HTML and PDF or neither; tables that are not report inputs
(predict --features output, simulator truth, laps --compare-out) get one clear line."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from headmon.report.inputs import detect_kind


def test_unwritable_pdf_writes_no_html(run_main, tmp_path, skate_dir):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")                       # a file where a folder is needed: unwritable even for root
    out = tmp_path / "r.html"
    code, _, err = run_main("report", skate_dir / "laps.parquet", "-o", out, "--pdf", blocker / "r.pdf")
    assert code == 1 and err.startswith("Error: cannot write") and "r.pdf" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["not-a-folder"]


def test_html_and_pdf_written_together(run_main, tmp_path, skate_dir):
    code, _, err = run_main("report", skate_dir / "laps.parquet", "-o", tmp_path / "r.html", "--pdf")
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html", "r.pdf"]
    assert (tmp_path / "r.pdf").read_bytes()[:5] == b"%PDF-"


def _table(path, cols):
    pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), path)
    return path


TABLES = {
    # `classify predict --features` output: window and label, but no window times
    "t52.parquet": {"window": [0, 1], "label": ["walk", "run"], "loglik_walk": [-1.0, -9.0],
                    "peak_mg_mean": [370.0, 1040.0]},
    # the simulator's truth table
    "truth.parquet": {"t_ns": [0, 10], "quat_w": [1.0, 1.0], "label": ["walk", "walk"], "speed_mps": [0.0, 0.0]},
    # `laps --compare-out`: half_lap, but one row per distance step
    "c.parquet": {"half_lap": [3, 7], "phase": ["a", "b"], "time_s": [0.0, 0.0], "distance_m": [0.0, 0.0],
                  "speed_mps": [9.0, 8.0]},
}


@pytest.mark.parametrize("name,hint", [("t52.parquet", "classify predict --features"),
                                       ("truth.parquet", "simulator truth"), ("c.parquet", "laps --compare-out")])
def test_tables_that_are_not_report_inputs(run_main, tmp_path, name, hint):
    p = _table(tmp_path / name, TABLES[name])
    assert detect_kind(p) is None
    code, _, err = run_main("report", p, "-o", tmp_path / "r.html")
    assert code == 1 and err.startswith(f"Error: {p}: not a headmon stage output that a report can show")
    assert hint in err and len(err.strip().splitlines()) == 1 and "FieldRef" not in err
    assert not (tmp_path / "r.html").exists()


def test_real_laps_and_activities_tables_still_detected(skate_dir):
    assert detect_kind(skate_dir / "laps.parquet") == "laps"
    assert detect_kind(skate_dir / "activities.parquet") == "activities"


def test_each_mcap_is_opened_once_per_report(skate_dir, monkeypatch):
    """The report opened each MCAP three or four times (its kind, its time range, its
    provenance, then the sections); now once, and the sections read that reader."""
    from collections import Counter

    from headmon import mcapio
    from headmon.report import build_html

    opened = Counter()
    real = mcapio.StageFile.__init__

    def counting(self, path, *a, **kw):
        opened[Path(path).resolve()] += 1
        real(self, path, *a, **kw)

    monkeypatch.setattr(mcapio.StageFile, "__init__", counting)
    build_html([skate_dir])
    mcaps = sorted(p.resolve() for p in skate_dir.glob("*.mcap"))
    assert mcaps and {p: opened[p] for p in mcaps} == {p: 1 for p in mcaps}, opened


def test_the_gyroscope_is_asked_about_once_per_session(skate_dir, monkeypatch):
    """Whether the recording has a gyroscope (a read of /imu's first samples) was asked by the
    summary's notes, the summary section and the motion section, each anew; now once per session."""
    from headmon.fuse import tilt
    from headmon.report import build_html

    asked = []
    real = tilt.no_gyroscope

    def counting(f, *a, **kw):
        asked.append(Path(f.path).name)
        return real(f, *a, **kw)

    monkeypatch.setattr(tilt, "no_gyroscope", counting)
    build_html([skate_dir])
    assert asked == ["fused.mcap"], asked
