"""Steady turns about the vertical among the still spans of a recording without a usable field
(headmon.fuse.bias.split_turns), through `headmon fuse` as users run it.

Stated accuracy: a 6-axis session whose still spans include two steady turns about the vertical
(12 and 20 deg/s, one with a car's centripetal 2 m/s^2) between two rests fuses with the bias
subtracted within 0.5 deg/s of the truth (before the turns were set aside: 6 deg/s off, the
per-axis median of two rests and two turns), and the heading holds during the rests within
0.5 deg/s; the example AX6 session (examples/ax6_day.cwa) sets 2 of its 10 spans aside and its
drift falls from 9.4 to under 2 deg/s (pipeline/fuse/ACCURACY.md).
"""
import numpy as np
import pytest

from headmon import quat as Q
from headmon.fuse import bias as B
from headmon.fuse.core import FuseParams, fuse
from headmon.mcapio import StageFile

from .test_gyro_bias import write_imu

FS = 100.0
T0 = 1_700_000_000_000_000_000
BIAS_DPS = np.array([6.0, -9.0, 3.0])
FIELD = np.array([0.0, 20.0, -45.0])   # ENU, uT
#: (kind, seconds, turn rate about the vertical deg/s, centripetal m/s^2 in the sensor frame's horizontal)
PLAN = [("rest", 12, 0.0, 0.0), ("move", 20, 0, 0), ("turn", 10, 12.0, 2.0), ("move", 20, 0, 0),
        ("turn", 10, 20.0, 0.0), ("move", 20, 0, 0), ("rest", 12, 0.0, 0.0), ("move", 10, 0, 0)]


def _session(seed=0):
    """Sensor readings of :data:`PLAN` (sensor frame FLU, starting at ENU): a head that rests,
    moves (nods and tilts), and turns steadily about the vertical; the truth's orientation and
    the kind of each sample."""
    rng = np.random.default_rng(seed)
    kinds, rates, cents = [], [], []
    for kind, sec, rate, cent in PLAN:
        n = int(sec * FS)
        kinds += [kind] * n
        rates += [rate] * n
        cents += [cent] * n
    n = len(kinds)
    t = np.arange(n) / FS
    kind = np.array(kinds)
    q = np.empty((n, 4))
    w = np.zeros((n, 3))
    qk = Q.from_axis_angle([1.0, 0.0, 0.0], np.radians(8.0))
    for k in range(n):
        q[k] = qk
        up = Q.rotate_inverse(qk, np.array([0.0, 0.0, 1.0]))
        w[k] = np.radians(rates[k]) * up
        if kind[k] == "move":
            w[k, 0] += np.radians(50) * np.sin(2 * np.pi * 0.7 * t[k])
            w[k, 1] += np.radians(35) * np.sin(2 * np.pi * 1.1 * t[k] + 0.5 * k / n)
        qk = Q.normalize(Q.mul(qk, np.r_[1.0, 0.5 * w[k] / FS]))
    acc = Q.rotate_inverse(q, np.tile([0.0, 0.0, Q.GRAVITY], (n, 1)))
    # a car's bend: a steady centripetal acceleration, horizontal, fixed in the turning sensor frame
    side = np.cross(Q.rotate_inverse(q, np.tile([0.0, 0.0, 1.0], (n, 1))), [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    acc = acc + np.asarray(cents)[:, None] * side + rng.normal(0, 0.02, (n, 3))
    gyr = w + np.radians(BIAS_DPS) + rng.normal(0, 0.004, (n, 3))
    mag = Q.rotate_inverse(q, np.tile(FIELD, (n, 1))) + rng.normal(0, 0.3, (n, 3))
    return T0 + np.round(t * 1e9).astype(np.int64), gyr, acc, mag, q, kind


@pytest.fixture(scope="module")
def session():
    return _session()


def _fuse(run_main, src, dst, *opts):
    r = run_main("fuse", src, "-o", dst, *opts)
    assert r.code == 0, r.output
    return r, StageFile(dst)


def _rest_heading_rates(f, t, q_true, kind):
    """|heading error's rate| (deg/s) over each rest (its middle 8 s): a bias left along the vertical."""
    o = f.read("/orientation")
    assert np.array_equal(np.asarray(o["log_time"]), t)
    h, _, _ = Q.heading_inclination_error(np.asarray(o["orientation"], float), q_true)
    h = np.degrees(np.unwrap(h))
    out = []
    for a in np.flatnonzero(np.diff(np.r_[0, (kind == "rest").astype(int)]) == 1):
        lo, hi = a + int(2 * FS), a + int(10 * FS)
        out.append(abs(h[hi] - h[lo]) / ((hi - lo) / FS))
    return out


def test_steady_turns_without_a_magnetometer_are_set_aside(session, run_main, tmp_path):
    t, gyr, acc, _mag, q, kind = session
    src = write_imu(tmp_path / "six.mcap", t, gyr, acc, None, FS)
    r, f = _fuse(run_main, src, tmp_path / "six.fused.mcap")
    gb = f.metadata["fusion"]["gyro_bias"]
    # four spans pass every test of a still span; the two turns are set aside, at their times and rates
    assert gb["still_spans"] == 2 and gb["spans_rejected_as_turns"] == 2, gb
    turn_t = t[kind == "turn"]
    for s, want in zip(gb["turns"], (12.0, 20.0)):
        assert turn_t[0] <= s["t0_ns"] < s["t1_ns"] <= turn_t[-1]
        assert s["turn_rate_dps"] == pytest.approx(want, abs=1.0), s
    # the bias subtracted is the truth's (before: the median of two rests and two turns, 6 deg/s off)
    err = np.linalg.norm(np.array(gb["first_bias_dps"]) - BIAS_DPS)
    assert err < 0.5, gb["first_bias_dps"]
    assert gb["drift_dps"] < 0.5
    # and the heading holds at rest (a bias left along the vertical turns it at that rate)
    assert max(_rest_heading_rates(f, t, q, kind)) < 0.5
    # the bias line says so too (not only the quality line)
    line = [ln for ln in r.output.splitlines() if "gyroscope bias" in ln]
    assert len(line) == 1 and ("on 2 still span(s) (" in line[0] and "s), 2 more set aside as steady turns about "
                               "the vertical, and subtracted") in line[0], r.output
    # fuse() on the arrays keeps the same spans as the file's record (the turns are not among them)
    fa = fuse(t, gyr, acc, None, params=FuseParams(use_mag=False))
    assert [(s.t0_ns, s.t1_ns) for s in fa.still_spans] == [(s["t0_ns"], s["t1_ns"]) for s in gb["spans"]]
    line = [ln for ln in r.output.splitlines() if "fusion quality:" in ln]
    assert len(line) == 1 and ("2 still span(s) set aside as steady turns about the vertical (no magnetometer to "
                               "tell them from rest)") in line[0], r.output
    assert "moved by" not in r.output.replace("it moved by", "")
    q_rec = f.metadata["fusion"]["quality"]["gyro_bias"]
    assert q_rec["spans_rejected_as_turns"] == 2 and q_rec["spans_untestable_as_turns"] == 0
    r = run_main("info", tmp_path / "six.fused.mcap")
    assert "2 still span(s) set aside as steady turns" in r.out, r.out


def test_with_the_magnetometer_the_field_shows_the_turns(session, run_main, tmp_path):
    """The same session with its field: the heading test already keeps the turns out of the
    still spans, nothing is set aside, the record has no turn figures, and the bias is right."""
    t, gyr, acc, mag, _q, _kind = session
    src = write_imu(tmp_path / "nine.mcap", t, gyr, acc, mag, FS)
    r, f = _fuse(run_main, src, tmp_path / "nine.fused.mcap")
    gb = f.metadata["fusion"]["gyro_bias"]
    assert gb["still_spans"] == 2 and "spans_rejected_as_turns" not in gb and "turns" not in gb, gb
    assert np.linalg.norm(np.array(gb["first_bias_dps"]) - BIAS_DPS) < 0.5
    assert "set aside" not in r.output and "cannot be told" not in r.output


def test_too_few_spans_to_judge_are_said_so(session, run_main, tmp_path):
    """Only the first rest and the first turn: each has one other span, nothing can be set
    aside, and the line says that a turn there cannot be told from the bias (the drift warning
    keeps its note about turns)."""
    t, gyr, acc, _mag, _q, kind = session
    end = np.flatnonzero(kind == "turn")[0] + int(25 * FS)
    src = write_imu(tmp_path / "two.mcap", t[:end], gyr[:end], acc[:end], None, FS)
    r, f = _fuse(run_main, src, tmp_path / "two.fused.mcap")
    gb = f.metadata["fusion"]["gyro_bias"]
    assert gb["still_spans"] == 2 and gb["spans_rejected_as_turns"] == 0 and gb["spans_untestable_as_turns"] == 2
    assert "2 still span(s) with fewer than two others within 10 min" in r.output, r.output
    moved = [ln for ln in r.output.splitlines() if "gyroscope bias moved by" in ln]
    assert moved and "without a magnetometer a steady turn about the vertical" in moved[0]


def _spans(biases_dps, ups, step_s=120.0, heading_tested=False):
    return [B.StillSpan(int(k * step_s * 1e9), int((k * step_s + 5) * 1e9), np.radians(b), np.full(3, np.radians(0.3)),
                        np.asarray(u, float) / np.linalg.norm(u), heading_tested)
            for k, (b, u) in enumerate(zip(biases_dps, ups))]


def test_a_real_drift_is_followed_and_not_set_aside():
    """A bias that ramps by 6 deg/s over 4 h, along the vertical or across it (temperature),
    spans every 2 min with a head's sway: no span is set aside (its neighbours within 10 min
    drift with it), and the schedule follows the ramp."""
    rng = np.random.default_rng(4)
    n = 120
    ramp = np.linspace(0.0, 6.0, n)
    for axis in (2, 0):
        b = np.tile([4.0, -2.0, 1.0], (n, 1)) + rng.normal(0, 0.4, (n, 3))
        b[:, axis] += ramp
        ups = np.tile([0.05, 0.1, 1.0], (n, 1)) + rng.normal(0, 0.05, (n, 3))
        spans = _spans(b, ups)
        split = B.split_turns(spans)
        assert split.turns == [] and split.tested == n and split.untestable == 0, axis
        sched = B.bias_schedule(spans)
        assert sched is not None
        mid = np.array([(s.t0_ns + s.t1_ns) // 2 for s in spans])
        got = np.degrees(sched.bias_at(mid))[:, axis]
        # the truth's ramp, within what a median of about 11 spans swaying by 0.4 deg/s knows (max of 120)
        truth = np.array([4.0, -2.0, 1.0])[axis] + ramp
        assert np.abs(got - truth).max() < 0.7, np.abs(got - truth).max()
        assert np.abs(got[-10:].mean() - got[:10].mean() - 6.0 * 110 / 119) < 0.6


def test_a_turn_is_set_aside_only_mainly_along_its_vertical():
    """One span of seven off its neighbours by 8 deg/s: along its vertical, a turn (set aside);
    across it, a bias that moved (kept); two spans off alike among four, undecidable (kept);
    a span whose field held its heading, never set aside."""
    base = [[4.0, -2.0, 1.0]] * 7
    ups = [[0.0, 0.3, 1.0]] * 7
    u = np.array(ups[3]) / np.linalg.norm(ups[3])
    along = [list(np.add(b, 8.0 * u)) if k == 3 else b for k, b in enumerate(base)]
    split = B.split_turns(_spans(along, ups))
    assert [s.t0_ns for s, _ in split.turns] == [int(3 * 120e9)] and np.degrees(split.turns[0][1]) == pytest.approx(8.0)
    across = [list(np.add(b, [8.0, 0.0, 0.0])) if k == 3 else b for k, b in enumerate(base)]
    assert B.split_turns(_spans(across, ups)).turns == []
    assert B.split_turns(_spans(along, ups, heading_tested=True)).turns == []
    tie = [base[0], list(np.add(base[0], 8.0 * u)), list(np.add(base[0], 8.0 * u)), base[0]]
    assert B.split_turns(_spans(tie, ups[:4])).turns == []
    # the summary of the turn case: the turn is left out of the bias, the drift and the listed spans
    s = B.bias_summary(_spans(along, ups))
    assert s["still_spans"] == 6 and s["spans_rejected_as_turns"] == 1 and len(s["spans"]) == 6
    assert np.allclose(s["first_bias_dps"], base[0], atol=1e-6) and s["turns"][0]["turn_rate_dps"] == pytest.approx(8.0)


def test_the_readme_ax6_example_sets_its_turns_aside(repo, run_main, tmp_path):
    """examples/ax6_day.cwa (no magnetometer; its simulated subject turns at 9.4 deg/s in two
    of its still spans): the README's figures."""
    r = run_main("ingest", repo / "examples" / "ax6_day.cwa", "-o", tmp_path / "raw.mcap")
    assert r.code == 0, r.err
    r, f = _fuse(run_main, tmp_path / "raw.mcap", tmp_path / "fused.mcap")
    gb = f.metadata["fusion"]["gyro_bias"]
    assert gb["spans_rejected_as_turns"] == 2 and gb["still_spans"] == 8, gb
    assert all(s["turn_rate_dps"] == pytest.approx(-9.4, abs=0.6) for s in gb["turns"])
    assert gb["drift_dps"] < 2.0 and "gyroscope bias moved by" not in r.output, r.output
    # the figures README and ACCURACY.md quote ("1.29 ± 1.73 deg/s" over the 8 spans left): a change shows here
    assert (gb["drift_dps"], gb["drift_se_dps"]) == (pytest.approx(1.29, abs=0.005), pytest.approx(1.73, abs=0.005)), gb
