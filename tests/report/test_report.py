"""headmon report: sections follow the inputs, figures carry ids, outputs are deterministic."""
from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest

from headmon.errors import InputError
from headmon.report import build_html, detect_kind, report_file
from headmon.report.render import Envelope

ALL_FIGURES = {"fig-coverage", "fig-accel", "fig-gyro", "fig-orientation", "fig-orientation-zoom",
               "fig-halflap-speed", "fig-kalman-speed", "fig-fast-slow", "fig-track-map",
               "fig-activity-timeline", "fig-activity-time", "fig-feature-scatter"}


def figures(html):
    return set(re.findall(r'<figure id="([^"]+)"', html))


def sections(html):
    """Section ids in order, without the sec- prefix (the summary's id is plain "summary")."""
    return [i[4:] if i.startswith("sec-") else i for i in re.findall(r'<section id="([^"]+)"', html)]


def test_detect_kind(skate_dir):
    want = {"raw.mcap": "raw", "imu.mcap": "imu", "fused.mcap": "fused", "speed.mcap": "speed",
            "laps.parquet": "laps", "activities.parquet": "activities", "cal.json": "cal", "model.json": "model"}
    assert {n: detect_kind(skate_dir / n) for n in want} == want


@pytest.fixture(scope="module")
def full_html(skate_dir):
    return build_html([skate_dir])


def test_full_report_has_every_figure(full_html):
    html = full_html
    assert figures(html) == ALL_FIGURES
    assert sections(html) == ["summary", "motion", "skating", "activities", "recording", "inputs"]
    # thesis figure numbers ride along for the checks and the reader
    for fid, num in (("fig-accel", "5.6"), ("fig-gyro", "5.7"), ("fig-orientation", "5.8"),
                     ("fig-orientation-zoom", "5.9"), ("fig-halflap-speed", "5.10"), ("fig-kalman-speed", "5.12"),
                     ("fig-fast-slow", "5.13"), ("fig-track-map", "5.14"), ("fig-feature-scatter", "5.3")):
        assert f'id="{fid}" data-figure="{fid}" data-thesis="{num}"' in html
    for tid in ("tab-recording", "tab-link-stats", "tab-gaps", "tab-calibration", "tab-cal-residuals", "tab-halflaps",
                "tab-activity-time", "tab-model"):
        assert f'id="{tid}"' in html, tid


def test_recording_numbers(skate_dir):
    html = build_html([skate_dir / "raw.mcap", skate_dir / "cal.json"])
    assert figures(html) == {"fig-coverage", "fig-accel", "fig-gyro"}  # motion from /imu, no orientation
    assert "1 gap, 50 samples lost (0.833 %)" in html           # 50 of 6000 cut out in the fixture
    assert "1 gap longer than 1.5 sample periods, about 50 samples missing" in html   # the time stamps agree
    assert "0 .. 5999 (6,000 expected)" in html
    assert "HM-TEST" in html and "six-pose" in html and "rms_mg" in html
    assert "specific force of /imu (gravity included)" in html


def test_halflap_table_matches_laps_parquet(skate_dir):
    import pyarrow.parquet as pq
    html = build_html([skate_dir / "laps.parquet"])
    assert sections(html) == ["summary", "skating", "inputs"]
    assert figures(html) == {"fig-halflap-speed"}             # no /speed, no head signal, no track positions
    tb = pq.read_table(skate_dir / "laps.parquet").to_pydict()
    table = html[html.index('id="tab-halflaps"'):]
    table = table[:table.index("</table>")]
    rows = re.findall(r"<tr>(.*?)</tr>", table)[1:]
    assert len(rows) == len(tb["half_lap"])
    for r, v in zip(rows, tb["speed_mps"]):
        assert f"<td>{v:.3f}</td>" in r
    i = int(np.argmax(tb["speed_mps"]))
    assert f"fastest {max(tb['speed_mps']):.2f} m/s (half lap {tb['half_lap'][i]})" in html


def test_skating_figures_need_their_inputs(skate_dir):
    html = build_html([skate_dir / "laps.parquet", skate_dir / "speed.mcap"])
    assert figures(html) == {"fig-halflap-speed", "fig-kalman-speed"}   # no head signal: no 5.13, 5.14
    assert "No fused or IMU input" in html
    html = build_html([skate_dir / "laps.parquet", skate_dir / "fused.mcap"])
    assert {"fig-fast-slow", "fig-track-map", "fig-orientation"} <= figures(html)
    assert "fig-kalman-speed" not in figures(html)


def test_activities_only(skate_dir):
    html = build_html([skate_dir / "activities.parquet"])
    assert figures(html) == {"fig-activity-timeline", "fig-activity-time"}
    assert "needs the activity model" in html
    html = build_html([skate_dir / "activities.parquet", skate_dir / "model.json"])
    assert figures(html) == {"fig-activity-timeline", "fig-activity-time", "fig-feature-scatter"}
    # time per activity: 10 windows of 2 s each for walk and run in the fixture
    assert "<td class=\"t\">walk</td><td>10</td><td>20.0 s</td>" in html


def test_track_map_positions_from_half_laps_alone(skate_dir):
    # without /speed the positions come from the half-lap times; the map is still drawn
    html = build_html([skate_dir / "laps.parquet", skate_dir / "imu.mcap"])
    assert "fig-track-map" in figures(html) and "fig-fast-slow" in figures(html)


def test_same_inputs_same_bytes(skate_dir, full_html, tmp_path, monkeypatch):
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    a = tmp_path / "a.html"
    report_file([skate_dir], a)
    assert a.read_text() == full_html                  # an earlier run in this process
    assert "Built " not in full_html
    # the PDF too (on a smaller input set: PDF rendering is the slow part)
    small = [skate_dir / "laps.parquet", skate_dir / "activities.parquet", skate_dir / "model.json"]
    report_file(small, tmp_path / "b.html", pdf=tmp_path / "b.pdf")
    report_file(small, tmp_path / "c.html", pdf=tmp_path / "c.pdf")
    assert (tmp_path / "b.html").read_bytes() == (tmp_path / "c.html").read_bytes()
    pdf = (tmp_path / "b.pdf").read_bytes()
    assert pdf == (tmp_path / "c.pdf").read_bytes()
    assert pdf[:5] == b"%PDF-" and b"CreationDate" not in pdf
    # a copy of the inputs elsewhere gives the same report up to the paths shown
    other = tmp_path / "copy" / skate_dir.name
    shutil.copytree(skate_dir, other)
    d = tmp_path / "d.html"
    report_file([other / "laps.parquet", other / "activities.parquet", other / "model.json"], d)
    assert d.read_text().replace(str(other), "X") == (tmp_path / "b.html").read_text().replace(str(skate_dir), "X")


def test_source_date_epoch(skate_dir, monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1765000000")
    html = build_html([skate_dir / "laps.parquet"])
    assert "Built 2025-12-06 05:46:40.000 UTC (SOURCE_DATE_EPOCH)" in html


def test_self_contained(full_html):
    html = full_html
    assert "<script" not in html
    assert not re.search(r'(src|href)="(?!#|data:)', html)      # no external resource of any kind
    assert "default-src 'none'" in html
    # inline SVGs never share an element id
    ids = re.findall(r'\bid="([^"]+)"', html)
    assert len(ids) == len(set(ids))


def test_compare(skate_dir, skate_dir_b, tmp_path):
    out = tmp_path / "cmp.html"
    res = report_file([[skate_dir], [skate_dir_b]], out, compare=True)
    html = out.read_text()
    assert sections(html) == ["summary", "compare", "motion", "skating", "activities", "recording", "inputs"]
    f = figures(html)
    assert {"fig-compare-halflap-speed", "fig-compare-activity-time"} <= f
    assert {fid + "-a" for fid in ALL_FIGURES} <= f and {fid + "-b" for fid in ALL_FIGURES - {"fig-coverage"}} <= f
    assert 'data-session="sk1"' in html and 'data-session="sk2"' in html
    assert len(res.figures) == len(f) and res.sections == sections(html)[:len(res.sections)] and res.pdf is None
    assert res.bytes == len(out.read_bytes()) and res.as_dict()["figures"] == res.figures


def test_compare_reads_each_recording_once(skate_dir, skate_dir_b, tmp_path, monkeypatch):
    """The comparison table and the appendix both show the counter statistics: one pass over
    each session's IMU topic (a day is 8.64 M samples), not one per section."""
    from headmon.report import recording

    calls = []
    real = recording.sample_stats
    monkeypatch.setattr(recording, "sample_stats", lambda f, topic, *a, **k: calls.append(f.path) or real(f, topic, *a, **k))
    report_file([[skate_dir], [skate_dir_b]], tmp_path / "cmp.html", compare=True)
    assert len(calls) == 2 and len(set(calls)) == 2, calls


def test_input_errors(skate_dir, tmp_path):
    junk = tmp_path / "junk.json"
    junk.write_text(json.dumps({"hello": 1}))
    with pytest.raises(InputError, match="not a headmon stage output"):
        build_html([junk])
    with pytest.raises(InputError, match="given twice"):
        build_html([skate_dir / "fused.mcap", skate_dir / "fused.mcap"])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap")
    with pytest.raises(InputError, match="not an MCAP file"):
        build_html([bad])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="holds no stage outputs"):
        build_html([empty])
    with pytest.raises(InputError, match="exactly two sessions"):
        build_html([skate_dir], compare=True)


def test_envelope_matches_bins():
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 10**10, 5000)).astype(np.int64)
    y = rng.standard_normal((5000, 2))
    e = Envelope(int(t[0]), int(t[-1]), nbins=37, k=2)
    for s in range(0, 5000, 777):                      # batches, as when streaming
        e.add(t[s:s + 777], y[s:s + 777])
    tc, lo, hi, mean = e.result()
    b = np.clip(((t - t[0]) * (37 / (t[-1] - t[0] + 1))).astype(np.int64), 0, 36)
    for j, bb in enumerate(np.unique(b)):
        m = b == bb
        assert np.allclose(lo[j], y[m].min(axis=0)) and np.allclose(hi[j], y[m].max(axis=0))
        assert np.allclose(mean[j], y[m].mean(axis=0))


def test_long_recording_is_decimated(tmp_path):
    """A recording longer than render.MAX_POINTS is drawn as an envelope: the SVG does not grow."""
    from headmon.mcapio import StageWriter
    from headmon.report import render
    n = 400_000                                        # 66 min at 100 Hz
    t = 1_765_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 10_000_000
    ph = np.arange(n) * 0.01
    acc = np.stack([np.sin(ph), np.cos(ph), 9.8 + 0 * ph], axis=1)
    with StageWriter(tmp_path / "long.mcap") as w:
        w.write("/imu", "Imu", t, sample_index=np.arange(n), accel=acc, gyro=acc * 0.1, mag=acc)
    html = build_html([tmp_path / "long.mcap"])
    assert f"{n:,} samples drawn as the min/max band" in html
    fig = html[html.index('<figure id="fig-accel"'):]
    fig = fig[:fig.index("</figure>")]
    assert len(fig) < 600_000                          # ~3 * ENVELOPE_BINS points, not 1.2 M
    assert render.ENVELOPE_BINS * 3 < n


def test_fallback_oval_matches_laps_track():
    import headmon.laps.track as track
    from headmon.report.skating import _Oval
    s = np.linspace(0, 300, 2001)
    a, b = track.make_track("short", start_offset_m=7.0), _Oval(start_offset_m=7.0)
    assert np.allclose(a.xy(s), b.xy(s), atol=1e-9)
    assert np.allclose(a.curve_exits_m, b.curve_exits_m)


def test_several_recordings_in_one_report(skate_dir, skate_dir_b):
    """As `make demo` does: files of two recordings in one call are split by their provenance."""
    from headmon.report.inputs import split_sessions
    files = [skate_dir / "fused.mcap", skate_dir / "laps.parquet", skate_dir / "speed.mcap",
             skate_dir_b / "fused.mcap", skate_dir_b / "activities.parquet", skate_dir / "cal.json",
             skate_dir / "model.json"]
    ss = split_sessions(files)
    assert [s.name for s in ss] == ["sk1", "sk2"]
    assert ss[0].kinds == ["fused", "speed", "laps", "cal"]
    assert ss[1].kinds == ["fused", "activities", "cal", "model"]
    html = build_html(files)
    # the summary first, each session's sections together, the appendices at the end
    assert sections(html) == ["summary", "motion-1", "skating-1", "motion-2", "activities-2", "recording-1",
                              "recording-2", "inputs"]
    f = figures(html)
    assert {"fig-kalman-speed-1", "fig-track-map-1", "fig-feature-scatter-2", "fig-orientation-1",
            "fig-orientation-2"} <= f
    assert len(re.findall(r'data-figure="fig-accel"', html)) == 2


def test_unlinked_files_join_by_time(skate_dir, tmp_path):
    """Without provenance links, a table joins the recording it overlaps in time."""
    import pyarrow.parquet as pq
    from headmon.report.inputs import split_sessions
    t = pq.read_table(skate_dir / "laps.parquet").replace_schema_metadata({})
    pq.write_table(t, tmp_path / "laps.parquet")
    ss = split_sessions([skate_dir / "raw.mcap", tmp_path / "laps.parquet"])
    assert len(ss) == 1 and ss[0].kinds == ["raw", "laps"]


def test_compare_shares_scales():
    from headmon.report import render
    from headmon.report.document import share_limits
    figs = []
    for k in (1.0, 3.0):
        fig, ax = render.new_figure()
        ax[0, 0].plot([0, 1], [0, k])
        figs.append(fig)
    share_limits(figs)
    assert figs[0].axes[0].get_ylim() == figs[1].axes[0].get_ylim()
    assert figs[0].axes[0].get_ylim()[1] >= 3.0


def test_noise_figures(tmp_path, skate_dir):
    tau = [0.01 * 2 ** k for k in range(10)]
    sensor = lambda unit: {"unit": unit, "mean": [0.1, 0.2, 9.8], "std": [0.02, 0.02, 0.03],
                           "variance": [4e-4, 4e-4, 9e-4], "kurtosis": [3.1, 2.9, 1240.0],
                           "white_noise_density": [2e-3, 2e-3, 3e-3], "white_noise_density_unit": f"{unit}/sqrt(Hz)",
                           "bias_instability": [1e-3, 1e-3, 2e-3],
                           "allan": {"tau_s": tau, "adev": [[0.01 / (t ** 0.5) for t in tau]] * 3}}
    noise = {"format": "headmon-noise", "version": 1, "duration_s": 500.0, "sample_rate_hz": 100.0,
             "calibrated": False, "sensors": {"accel": sensor("m/s^2"), "gyro": sensor("rad/s")}}
    p = tmp_path / "noise.json"
    p.write_text(json.dumps(noise))
    assert detect_kind(p) == "noise"
    html = build_html([p])
    assert figures(html) == {"fig-allan"}
    assert "<td>1,240</td>" in html and "500 s at 100 Hz, uncalibrated" in html
    # with a recording, the noise file joins it (one session)
    html = build_html([skate_dir / "raw.mcap", p])
    assert {"fig-allan", "fig-coverage"} <= figures(html)
    assert sections(html)[:2] == ["summary", "motion"] and "recording" in sections(html)


def test_font_is_matplotlibs_own():
    import matplotlib
    from headmon.report.render import pin_font
    assert pin_font().startswith(matplotlib.get_data_path())


def test_two_fusion_methods_overlaid(skate_dir, tmp_path):
    """Figures 5.8/5.9 compare fusion methods: a second fused file of the recording is overlaid."""
    from headmon.mcapio import StageFile, StageWriter
    f = StageFile(skate_dir / "fused.mcap")
    o = f.read("/orientation")
    with StageWriter(tmp_path / "fused-kalman.mcap", inputs=[skate_dir / "imu.mcap"]) as w:
        w.write("/orientation", "Orientation", o["log_time"], sample_index=o["sample_index"],
                orientation=o["orientation"], rpy=o["rpy"] * 0.9, gyro_bias=o["gyro_bias"], flags=o["flags"])
        w.add_metadata("fusion", {"method": "kalman"})
    html = build_html([skate_dir / "raw.mcap", skate_dir / "imu.mcap", skate_dir / "fused.mcap",
                       tmp_path / "fused-kalman.mcap"])
    assert sections(html) == ["summary", "motion", "recording", "inputs"]
    assert "vqf vs kalman (line styles)" in html
    assert str(tmp_path / "fused-kalman.mcap") in html


def test_a_long_topic_whose_chunks_hold_nothing_is_one_clear_error(skate_dir, monkeypatch):
    """A corrupt MCAP whose summary counts more than MAX_POINTS messages while its chunks yield none:
    an InputError naming the file and the topic, not an AssertionError."""
    from headmon.mcapio import StageFile
    from headmon.report import motion, render
    f = StageFile(skate_dir / "fused.mcap")
    monkeypatch.setattr(f, "iter_batches", lambda *a, **kw: iter(()))   # the chunks hold none of it
    t0 = f.time_range[0]
    with pytest.raises(InputError, match=r"fused\.mcap: /imu: the summary counts 5,950 messages but"):
        render.stream_series(f, "/imu", "accel", t0, max_points=100)
    with pytest.raises(InputError, match=r"fused\.mcap: /orientation: the summary counts 5,950 messages but"):
        motion.head_accel_series(f, t0, max_points=100)
