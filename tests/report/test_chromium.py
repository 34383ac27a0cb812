"""The report renders in headless Chromium: no console errors, no requests, every figure drawn."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

from headmon.report import report_file

EXPECTED = {"fig-coverage": "", "fig-accel": "5.6", "fig-gyro": "5.7", "fig-orientation": "5.8",
            "fig-orientation-zoom": "5.9", "fig-halflap-speed": "5.10", "fig-kalman-speed": "5.12",
            "fig-fast-slow": "5.13", "fig-track-map": "5.14", "fig-activity-timeline": "",
            "fig-activity-time": "", "fig-feature-scatter": "5.3", "fig-spectrum-walk": "", "fig-spectrum-run": ""}


def _keep(path: Path):
    """Copy an artefact to $HEADMON_TEST_ARTIFACTS when set (CI keeps the screenshots)."""
    dst = os.environ.get("HEADMON_TEST_ARTIFACTS")
    if dst:
        Path(dst).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(dst) / path.name)


def test_report_renders_in_chromium(skate_dir, tmp_path, chromium, write_stats):
    folder = tmp_path / skate_dir.name
    shutil.copytree(skate_dir, folder)
    write_stats(folder)
    html = tmp_path / "report.html"
    report_file([folder], html)
    shot = tmp_path / "report.png"
    res = chromium(html, shot)
    _keep(shot)
    print(f"screenshot: {shot}")
    assert res["console"] == []
    assert res["requests"] == []
    figs = {f["id"]: f for f in res["probe"]["figs"]}
    assert set(figs) == set(EXPECTED)
    for fid, thesis in EXPECTED.items():
        f = figs[fid]
        assert f["thesis"] == thesis
        assert f["width"] > 300 and f["height"] > 100, f          # laid out, not collapsed
        assert f["paths"] > 20, f                                   # something was drawn
    assert res["probe"]["sections"] == ["summary", "motion", "skating", "activities", "stats", "recording", "inputs"]
    # the summary renders first (at the top of the page, above every other section) and holds its tables
    tops = res["probe"]["tops"]
    assert tops[0]["id"] == "summary" and all(t["top"] >= tops[0]["top"] + tops[0]["height"] - 1 for t in tops[1:])
    assert tops[0]["top"] < 400
    summ = {t["id"]: t for t in res["probe"]["summary"]}
    assert {"summary-halflaps", "summary-activities", "summary-stats", "fig-spectrum-walk"} <= set(summ)
    import pyarrow.parquet as pq
    n_half = pq.read_table(skate_dir / "laps.parquet").num_rows
    assert summ["summary-halflaps"]["rows"] == n_half + 1                       # header + one per half lap
    assert summ["summary-halflaps"]["cells"][0][:3] == ["half lap", "lap", "half-lap time (s)"]
    assert summ["summary-activities"]["rows"] == 4                              # walk, run, unknown
    assert summ["summary-stats"]["rows"] == 1 + 3 * 2          # all, walk, run x angular velocity, acceleration
    assert all(t["width"] > 200 and t["height"] > 50 for t in summ.values())    # laid out, not collapsed
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 50_000


def test_compare_renders_in_chromium(skate_dir, skate_dir_b, tmp_path, chromium):
    html = tmp_path / "compare.html"
    report_file([[skate_dir], [skate_dir_b]], html, compare=True)
    shot = tmp_path / "compare.png"
    res = chromium(html, shot)
    _keep(shot)
    assert res["console"] == [] and res["requests"] == []
    ids = {f["id"] for f in res["probe"]["figs"]}
    assert {"fig-compare-halflap-speed", "fig-track-map-a", "fig-track-map-b"} <= ids
    assert res["probe"]["sections"][0] == "summary"
    assert {"summary-halflaps-a", "summary-halflaps-b"} <= {t["id"] for t in res["probe"]["summary"]}
    # side by side: the two columns' figures are narrower than the single-session ones
    w = {f["id"]: f["width"] for f in res["probe"]["figs"]}
    assert 300 < w["fig-track-map-a"] < 800 and abs(w["fig-track-map-a"] - w["fig-track-map-b"]) < 5
