"""Gyroscope bias from the recording itself: still spans, their bias, a schedule for the filter.

Most recordings reach ``fuse`` without a calibration session, and an uncalibrated MEMS
gyroscope of the thesis's kind reads several deg/s at rest (the thesis's own board: biases of
5.6, -12.8 and -0.2 deg/s, §4.1.2). VQF clips its bias estimate at 2 deg/s (its ``biasClip``)
and its rest detector tests the rate's magnitude against 2 deg/s, so on such a gyroscope it
never detects rest and never learns the bias: the orientation drifts by the bias, and the
accelerometer correction only bends it back partly (tens of degrees of error on BROAD).

The thesis removes the bias by averaging the gyroscope while the device lies still (§4.1.2,
the offset of eq. 24 at zero rate). This module does the same on the recording's own still
spans, found with a criterion a biased gyroscope passes:

1. The recording is cut into blocks of ``block_s`` (0.5 s). A block is still when the
   standard deviation of every gyroscope axis and of every accelerometer axis is at most
   ``noise_factor`` x that sensor's noise floor (the ``floor_percentile`` percentile of the
   blocks' largest per-axis standard deviation: the sensor's own white noise when the
   recording has still parts), kept inside an absolute range (``gyro_sd_range``,
   ``accel_sd_range``). The rate's mean is not tested: a bias of any size passes.
2. A still span is a run of at least ``min_still_s`` of consecutive still blocks with no gap
   between them and a steady mean: the block means of the gyroscope stay within
   ``gyro_mean_tol`` of their median (a slow turn has a steady standard deviation but a
   moving mean), the accelerometer's direction turns by less than ``tilt_tol_deg`` and, where
   there is a magnetometer, so does the horizontal field's (the heading, ``mag_tol_deg``): a slow turn about
   the vertical at a constant rate has a steady gyroscope and a steady accelerometer, and
   only the field shows it (hard iron moves with the sensor, so an uncalibrated magnetometer
   shows it too). Without a magnetometer, or where the field's magnitude moves by more than
   3 % over the span (a disturbance, which says nothing about rotation), such a turn cannot
   be told from a bias.
3. The span's bias is the mean rate over its blocks; its spread is the standard deviation
   of the block means (what the bias is known to, per axis).

4. Without a field to test the heading (no magnetometer, or a disturbed one), a steady turn
   about the vertical reads as the bias plus the turn's rate along the span's vertical (its
   mean accelerometer, in the sensor frame). :func:`split_turns` sets aside a span whose
   mean rate differs from the consensus of the other spans within ``smooth_s`` of it mainly
   along its own vertical, by more than the sway and noise explain (the AX6 example:
   2 of 10 spans, turning at 9.0 and 9.3 deg/s; its drift 9.40 -> 1.29 deg/s). With fewer
   than two other spans near it a span cannot be judged (``spans_untestable_as_turns``).

:func:`bias_schedule` turns the spans left into what the filter subtracts: from the start of the
recording to the start of the second span, the first span's bias; from the start of each
later span, that span's bias (the filter's own bias estimate follows what changes between
spans: VQF learns the remaining, small, bias at rest and in motion). Each span's bias is
first replaced by the per-axis median of the spans within ``smooth_s`` of it (when there
are at least three): a head "at
rest" still sways (its 0.5 s means move by a deg/s or two), so one span knows the bias to a
few tenths of a deg/s, and a slow turn the tests above let through is outvoted by its
neighbours, while a bias that drifts over an hour is followed. The blocks are
accumulated in one pass over the file (:class:`StillBlocks`: two spreads per block, 172,800
blocks a day at 0.5 s, and the means and times of the blocks that can be still, ``keep_all=False``
as fuse runs it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon.errors import check_number


#: 0.5 s blocks over which a head at rest stays correlated: it sways slowly (periods of
#: seconds), so its block means are not independent and a span's standard error is its
#: spread over the square root of (blocks / SWAY_BLOCKS), not of its blocks (simulated heads
#: standing still: span means off the bias by up to 0.9 deg/s, 2-3x spread/sqrt(blocks))
SWAY_BLOCKS = 4
#: a field whose magnitude moves by more than this share over a span is disturbed: no heading test
FIELD_STEADY_TOL = 0.03


@dataclass(frozen=True)
class BiasParams:
    """How still spans are found (module docstring). Units: s, rad/s, m/s^2, deg."""

    block_s: float = 0.5
    min_still_s: float = 3.0
    noise_factor: float = 3.0
    floor_percentile: float = 5.0
    gyro_sd_range: tuple = (0.02, 0.035)
    accel_sd_range: tuple = (0.05, 0.3)
    gyro_mean_tol: float = 0.05
    tilt_tol_deg: float = 3.0
    max_span_s: float = 60.0
    mag_tol_deg: float = 3.0
    smooth_s: float = 600.0

    def __post_init__(self):
        for name in ("block_s", "min_still_s", "noise_factor", "gyro_mean_tol", "tilt_tol_deg", "max_span_s",
                     "mag_tol_deg", "smooth_s"):
            check_number(f"BiasParams.{name}", getattr(self, name), above=0)
        check_number("BiasParams.floor_percentile", self.floor_percentile, at_least=0, at_most=100)


def block_samples(block_s: float, rate_hz: float) -> int:
    """Samples in a block of ``block_s`` at ``rate_hz`` (at least 3)."""
    return max(3, int(round(block_s * rate_hz)))


class StillBlocks:
    """Per-block figures of a stream fed in batches: ``add(t_ns, gyro, accel)``, then ``blocks()``.

    A block is ``n_block`` consecutive samples; a time step longer than ``max_gap_s`` or a NaN
    sample makes its block unusable (never still). Any split of the stream into batches gives
    the same blocks (the remainder of a batch waits for the next)."""

    def __init__(self, rate_hz: float, params: BiasParams = BiasParams(), max_gap_s: float = 1.0, keep_all=True):
        self.p = params
        # keep_all False: every block's two spreads (the thresholds' percentiles take them all), the other
        # figures of the blocks that can be still only (spreads within the ranges' upper ends): what
        # :meth:`spans` needs, a fraction of the memory on a long recording; :meth:`blocks` is then refused
        self.keep_all = bool(keep_all)
        self._sd: list[tuple[np.ndarray, np.ndarray]] = []      # per batch: (gyro sd max, accel sd max) of every block
        self._n = 0        # blocks so far
        self.rate_hz = float(rate_hz)
        self.n_block = block_samples(params.block_s, rate_hz)
        self.max_gap_ns = max_gap_s * 1e9
        self._rest: tuple[np.ndarray, ...] | None = None  # samples not yet in a block: (t, gyro, accel, mag)
        self._last_t: int | None = None
        self._rows: list[dict[str, np.ndarray]] = []  # per batch: dict of per-block arrays

    def add(self, t_ns, gyro, accel, mag=None):
        t = np.asarray(t_ns, dtype=np.int64)
        g = np.asarray(gyro, dtype=float).reshape(-1, 3)
        a = np.asarray(accel, dtype=float).reshape(-1, 3)
        mg = np.full_like(a, np.nan) if mag is None else np.asarray(mag, dtype=float).reshape(-1, 3)
        if self._rest is not None:
            t, g, a, mg = (np.concatenate([r, x]) for r, x in zip(self._rest, (t, g, a, mg)))
        k = len(t) // self.n_block
        m = k * self.n_block
        self._rest = (t[m:], g[m:], a[m:], mg[m:])
        if k == 0:
            return
        tb, gb, ab = t[:m], g[:m].reshape(k, self.n_block, 3), a[:m].reshape(k, self.n_block, 3)
        mb = mg[:m].reshape(k, self.n_block, 3)
        prev = self._last_t if self._last_t is not None else int(tb[0])
        dt = np.diff(tb, prepend=prev).reshape(k, self.n_block)
        gapped = (dt > self.max_gap_ns).any(axis=1)
        self._last_t = int(tb[-1])
        with np.errstate(invalid="ignore"):
            row = {"t0": tb[::self.n_block].copy(), "t1": tb[self.n_block - 1::self.n_block].copy(),
                   "gyro_mean": gb.mean(axis=1), "gyro_sd": gb.std(axis=1),
                   "accel_mean": ab.mean(axis=1), "accel_sd": ab.std(axis=1), "gap_before": gapped,
                   "mag_mean": mb.mean(axis=1)}  # NaN where a row has no field (no magnetometer)
        bad = ~(np.isfinite(row["gyro_sd"]).all(axis=1) & np.isfinite(row["accel_sd"]).all(axis=1))
        row["gyro_sd"][bad] = np.inf
        row["accel_sd"][bad] = np.inf
        gsd, asd = row["gyro_sd"].max(axis=1), row["accel_sd"].max(axis=1)
        self._sd.append((gsd, asd))
        if not self.keep_all:
            cand = np.flatnonzero((gsd <= max(self.p.gyro_sd_range)) & (asd <= max(self.p.accel_sd_range)))
            row = {"index": self._n + cand, "t0": row["t0"][cand], "t1": row["t1"][cand],
                   "gyro_mean": row["gyro_mean"][cand], "accel_mean": row["accel_mean"][cand],
                   "mag_mean": row["mag_mean"][cand], "gap_before": row["gap_before"][cand],
                   "gyro_sd_max": gsd[cand], "accel_sd_max": asd[cand]}
        self._n += k
        self._rows.append(row)

    def spans(self) -> list:
        """:func:`still_spans` of the blocks (the same spans, from either way of keeping them)."""
        if self.keep_all:
            return still_spans(self.blocks(), self.rate_hz, self.p)
        if not self._n:
            return []
        p = self.p
        gsd = np.concatenate([g for g, _a in self._sd])
        asd = np.concatenate([a for _g, a in self._sd])
        thr_g, thr_a = _threshold(gsd, p.gyro_sd_range, p), _threshold(asd, p.accel_sd_range, p)
        del gsd, asd
        c = {}
        for k in list(self._rows[0]):   # key by key, each batch's part let go as it is copied
            c[k] = np.concatenate([r.pop(k) for r in self._rows])
        self._rows = [c]
        mask = (c["gyro_sd_max"] <= thr_g) & (c["accel_sd_max"] <= thr_a)
        # blocks between two kept ones (never still) end a run as a gap does
        brk = c["gap_before"] | np.r_[True, np.diff(c["index"]) != 1]
        return _spans_of(c, mask, brk, self.rate_hz, p)

    def blocks(self) -> dict:
        """Every whole block's figures, concatenated (the last partial block is left out)."""
        if not self.keep_all:
            raise ValueError("StillBlocks(keep_all=False) keeps the figures of the blocks that can be still only: "
                             "use spans()")
        if not self._rows:
            return {"t0": np.empty(0, np.int64), "t1": np.empty(0, np.int64), "gyro_mean": np.empty((0, 3)),
                    "gyro_sd": np.empty((0, 3)), "accel_mean": np.empty((0, 3)), "accel_sd": np.empty((0, 3)),
                    "gap_before": np.empty(0, bool), "mag_mean": np.empty((0, 3))}
        if len(self._rows) > 1:
            self._rows = [{k: np.concatenate([r[k] for r in self._rows]) for k in self._rows[0]}]
        return self._rows[0]


@dataclass(frozen=True)
class StillSpan:
    """One still span: times (ns), the mean rate over it (the bias, rad/s) and its spread."""

    t0_ns: int
    t1_ns: int
    bias: np.ndarray      # (3,) rad/s
    spread: np.ndarray    # (3,) rad/s, standard deviation of the block means
    #: (3,) unit vector of the span's mean accelerometer (the vertical, up, in the sensor frame);
    #: None: not known (the span cannot be judged a turn, :func:`split_turns`)
    gravity: np.ndarray | None = None
    #: True: the horizontal field's heading held over the span (criterion 2 ran on a steady
    #: field), so it is no steady turn about the vertical
    heading_tested: bool = False

    @property
    def duration_s(self) -> float:
        return (self.t1_ns - self.t0_ns) / 1e9

    def to_dict(self) -> dict:
        return {"t0_ns": int(self.t0_ns), "t1_ns": int(self.t1_ns), "duration_s": round(self.duration_s, 3),
                "bias_dps": [round(float(v), 4) for v in np.degrees(self.bias)],
                "spread_dps": [round(float(v), 4) for v in np.degrees(self.spread)]}


def _threshold(sd_max, rng, p):
    finite = sd_max[np.isfinite(sd_max)]
    floor = np.percentile(finite, p.floor_percentile) if len(finite) else np.inf
    lo, hi = rng
    return max(lo, min(p.noise_factor * floor, hi))


def still_blocks_mask(b: dict, p: BiasParams = BiasParams()) -> np.ndarray:
    """Boolean mask of the still blocks of :meth:`StillBlocks.blocks` (criterion 1)."""
    gsd = b["gyro_sd"].max(axis=1) if len(b["t0"]) else np.empty(0)
    asd = b["accel_sd"].max(axis=1) if len(b["t0"]) else np.empty(0)
    return (gsd <= _threshold(gsd, p.gyro_sd_range, p)) & (asd <= _threshold(asd, p.accel_sd_range, p))


def _runs(mask, brk):
    """(start, end) block index pairs (end exclusive) of the runs of ``mask``; a run also ends
    before a block with ``brk`` (a gap before it)."""
    m = np.asarray(mask, bool)
    begin = m & (np.r_[True, ~m[:-1]] | np.asarray(brk, bool))
    end = m & np.r_[~m[1:] | np.asarray(brk, bool)[1:], True]
    return list(zip(np.flatnonzero(begin).tolist(), (np.flatnonzero(end) + 1).tolist()))


def _turn_deg(means):
    """Angle (deg) of each block's mean accelerometer direction from the first block's."""
    u = means / np.linalg.norm(means, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(u @ u[0], -1.0, 1.0)))


def _heading_turn_deg(mag_means, accel_means) -> np.ndarray:
    """Angle (deg) by which each block's horizontal field (the field less its part along the
    block's mean accelerometer, i.e. the vertical) turned from the first block's: the
    heading change. 0 where a block has no field (no magnetometer). The whole field's
    direction would hide most of a turn under a steep dip (70 deg: a third of it)."""
    return _heading_test(mag_means, accel_means)[0]


def _heading_test(mag_means, accel_means) -> tuple[np.ndarray, bool]:
    """:func:`_heading_turn_deg`, and whether the field could test the heading at all (False:
    no magnetometer, a disturbed field, or a field along the vertical: the angles are 0)."""
    m = np.asarray(mag_means, float)
    if not np.isfinite(m).all() or not len(m):
        return np.zeros(len(m)), False
    norm = np.linalg.norm(m, axis=1)
    if norm.max() - norm.min() > FIELD_STEADY_TOL * np.median(norm):
        # the field itself changes (a disturbance: a turn keeps its magnitude): it tells
        # nothing about rotation here, and must not veto a still span
        return np.zeros(len(m)), False
    u = accel_means / np.linalg.norm(accel_means, axis=1, keepdims=True)
    h = m - np.sum(m * u, axis=1, keepdims=True) * u
    nrm = np.linalg.norm(h, axis=1, keepdims=True)
    if not (nrm > 0).all():
        return np.zeros(len(m)), False
    return np.degrees(np.arccos(np.clip((h / nrm) @ (h[0] / nrm[0]), -1.0, 1.0))), True


def still_spans(b: dict, rate_hz: float, p: BiasParams = BiasParams()) -> list:
    """The still spans (:class:`StillSpan`, criteria 1-3 of the module docstring) of the blocks ``b``.

    A still run longer than ``max_span_s`` is cut into spans of that length, so a bias that
    drifts during hours on a table is followed, and the trimming below stays cheap."""
    if len(b["t0"]) == 0:
        return []
    return _spans_of(b, still_blocks_mask(b, p), b["gap_before"], rate_hz, p)


def _spans_of(b, mask, brk, rate_hz, p):
    """:func:`still_spans` of blocks ``b`` whose still ones are ``mask``, runs ending before ``brk``."""
    block_s = block_samples(p.block_s, rate_hz) / rate_hz  # as StillBlocks cut them (a gap cannot stretch it)
    need = max(1, int(np.ceil(p.min_still_s / block_s)))
    longest = max(need, int(round(p.max_span_s / block_s)))
    spans = []
    for ra, re_ in _runs(mask, brk):
        pieces = range(ra, re_, longest)
        for a in pieces:
            e = min(a + longest, re_)
            if 0 < re_ - e < need:  # a short tail joins the piece before it
                e = re_
            elif a > ra and e - a < need:
                continue
            # trim a piece whose mean moves (a movement's onset or end): drop the end block
            # farther from the median until the block means stay within gyro_mean_tol of it
            # and the accelerometer direction holds
            while e - a >= need:
                gm, am = b["gyro_mean"][a:e], b["accel_mean"][a:e]
                dev = np.abs(gm - np.median(gm, axis=0)).max(axis=1)
                heading, tested = _heading_test(b["mag_mean"][a:e], am)
                if dev.max() <= p.gyro_mean_tol and _turn_deg(am).max() <= p.tilt_tol_deg \
                        and heading.max() <= p.mag_tol_deg:
                    up = am.mean(axis=0)
                    spans.append(StillSpan(int(b["t0"][a]), int(b["t1"][e - 1]), gm.mean(axis=0),
                                           gm.std(axis=0, ddof=1) if len(gm) > 1 else np.zeros(3),
                                           up / np.linalg.norm(up), tested))
                    break
                if dev[0] >= dev[-1]:
                    a += 1
                else:
                    e -= 1
    return spans


@dataclass(frozen=True)
class BiasSchedule:
    """What the filter subtracts: ``bias_at(t_ns)``; the spans it came from."""

    starts_ns: np.ndarray   # (k,) from each start on, biases[i] applies (starts_ns[0] is the recording's start)
    biases: np.ndarray      # (k, 3) rad/s
    spans: list

    def bias_at(self, t_ns) -> np.ndarray:
        """(n, 3) bias at the times ``t_ns``."""
        t = np.asarray(t_ns, dtype=np.int64)
        i = np.clip(np.searchsorted(self.starts_ns, t, side="right") - 1, 0, len(self.starts_ns) - 1)
        return self.biases[i]


def smoothed_biases(spans, smooth_s: float = BiasParams.smooth_s) -> np.ndarray:
    """(k, 3) per span: the per-axis median bias of the spans whose middles lie within
    ``smooth_s`` of its own (module docstring), where there are at least three."""
    if not spans:
        return np.empty((0, 3))
    mid = np.array([(s.t0_ns + s.t1_ns) / 2e9 for s in spans])
    b = np.array([s.bias for s in spans])
    lo = np.searchsorted(mid, mid - smooth_s, side="left")
    hi = np.searchsorted(mid, mid + smooth_s, side="right")
    # a median needs three to outvote one; with fewer neighbours each span keeps its own bias
    return np.array([np.median(b[a:e], axis=0) if e - a >= 3 else b[i] for i, (a, e) in enumerate(zip(lo, hi))])


#: a span's bias off its neighbours' consensus along its own vertical by at most this is the
#: sway of a head "at rest" (simulated heads: up to 1.5 deg/s), never a turn (deg/s)
TURN_MIN_DPS = 2.0
#: ... and by more than this many of the standard errors the sway and noise explain
TURN_SIGNIFICANCE = 4.0
#: the difference's part perpendicular to the span's vertical at most this share of its part along it
TURN_PERP_SHARE = 0.5


def _span_se(s: StillSpan) -> np.ndarray:
    """(3,) standard error of a span's mean rate (rad/s): its spread over the square root of its
    0.5 s blocks counted in ``SWAY_BLOCKS`` (:func:`bias_drift`)."""
    return s.spread / np.sqrt(max(1.0, s.duration_s / BiasParams.block_s / SWAY_BLOCKS))


@dataclass(frozen=True)
class TurnSplit:
    """:func:`split_turns`: the spans that set the bias, and those set aside as steady turns."""

    kept: list[StillSpan]
    turns: list[tuple[StillSpan, float]]   # (span, its rate about the vertical, rad/s: bias less the consensus)
    #: spans that had no heading test (no magnetometer, or a disturbed field) and so were judged
    tested: int
    #: of those, the ones that could not be judged: never two other kept spans within ``smooth_s``
    untestable: int


def _turn_test(bi, se_i, u, nb) -> tuple[float, float]:
    """``(score, rate)`` of span ``bi`` (rad/s, its standard error ``se_i``, its vertical ``u``)
    against the biases ``nb`` of its neighbours: score > 1 when it is a steady turn about the
    vertical (:func:`split_turns`), rate its along-vertical difference from their consensus."""
    c = np.median(nb, axis=0)
    d = bi - c
    along = float(d @ u)
    perp = float(np.linalg.norm(d - along * u))
    # what the sway and noise explain along this vertical: the span's own standard error and the
    # neighbours' scatter about the consensus (1.4826 x median absolute deviation)
    scatter = 1.4826 * float(np.median(np.abs((nb - c) @ u)))
    noise = float(np.hypot(np.linalg.norm(se_i * u), scatter))
    thr = max(np.radians(TURN_MIN_DPS), TURN_SIGNIFICANCE * noise)
    if abs(along) <= thr or perp > TURN_PERP_SHARE * abs(along):
        return 0.0, along
    # the consensus must stand for more spans than the span's own value does (itself counted):
    # two groups of equal size, one of them turns, cannot be told apart
    agree_c = int((np.linalg.norm(nb - c, axis=1) <= thr).sum())
    agree_i = int((np.linalg.norm(nb - bi, axis=1) <= thr).sum())
    if agree_c < 2 or agree_c <= agree_i + 1:
        return 0.0, along
    return abs(along) / thr, along


def split_turns(spans, smooth_s: float = BiasParams.smooth_s) -> TurnSplit:
    """The still spans less the steady turns about the vertical among them.

    Without a field to test the heading (no magnetometer, or one disturbed over the span:
    criterion 2), a steady turn about the vertical passes every test of a still span, and its
    mean rate is the bias plus the turn's rate along the span's vertical (its mean
    accelerometer direction, in the sensor frame). Such a span is set aside when its mean
    rate differs from the consensus (per-axis median) of the other kept spans within
    ``smooth_s`` of it (at least two: a bias that drifts over hours is followed)

    - along its own vertical by more than ``TURN_MIN_DPS`` and more than ``TURN_SIGNIFICANCE``
      standard errors of what the sway and noise explain (its own standard error and its
      neighbours' scatter about the consensus along that vertical),
    - perpendicular to it by at most ``TURN_PERP_SHARE`` of that (a real bias change points
      anywhere: one perpendicular to the vertical is kept and followed; in a vehicle's bend the
      accelerometer's vertical leans by atan(v x rate / g) towards the centripetal
      acceleration, and a share of 0.5 allows 27 deg of it),
    - and more of the neighbours agree with the consensus than with the span.

    The most outstanding span of a neighbourhood is set aside first and the rest judged again
    without it, until none stands out. Spans whose heading was tested are never set aside
    (the field already showed they do not turn), and they count in the consensus."""
    spans = list(spans)
    judged = np.array([not s.heading_tested and s.gravity is not None for s in spans], bool)
    if not judged.any():
        return TurnSplit(spans, [], 0, 0)
    mid = np.array([(s.t0_ns + s.t1_ns) / 2e9 for s in spans])
    b = np.array([s.bias for s in spans])
    se = np.array([_span_se(s) for s in spans])
    up = np.array([s.gravity if s.gravity is not None else np.zeros(3) for s in spans])
    kept = np.ones(len(spans), bool)
    seen = np.zeros(len(spans), bool)   # judged at least once (two other kept spans near it)
    rate: dict[int, float] = {}
    while True:
        score = np.zeros(len(spans))
        for i in np.flatnonzero(judged & kept).tolist():
            nb = kept & (np.abs(mid - mid[i]) <= smooth_s)
            nb[i] = False
            if nb.sum() >= 2:
                seen[i] = True
                score[i], rate[i] = _turn_test(b[i], se[i], up[i], b[nb])
        # each neighbourhood's most outstanding turn goes; the others are judged again without it
        out = [i for i in np.flatnonzero(score > 1)
               if score[i] >= score[np.abs(mid - mid[i]) <= smooth_s].max()]
        if not out:
            break
        kept[out] = False
    return TurnSplit([s for s, k in zip(spans, kept) if k], [(spans[i], rate[i]) for i in np.flatnonzero(~kept).tolist()],
                     int(judged.sum()), int((judged & ~seen).sum()))


def _split(spans, smooth_s: float = BiasParams.smooth_s) -> TurnSplit:
    """``spans`` as :func:`split_turns` has them: a :class:`TurnSplit` as it is, a list split here."""
    return spans if isinstance(spans, TurnSplit) else split_turns(spans, smooth_s)


def bias_schedule(spans, smooth_s: float = BiasParams.smooth_s) -> BiasSchedule | None:
    """The schedule of the module docstring from the still spans (None: no span), the steady
    turns about the vertical among them set aside first (:func:`split_turns`; pass its
    :class:`TurnSplit` instead of the list when it was already made, as the summary needs it too)."""
    spans = _split(spans, smooth_s).kept
    if not spans:
        return None
    starts = np.array([np.iinfo(np.int64).min] + [s.t0_ns for s in spans[1:]], dtype=np.int64)
    return BiasSchedule(starts, smoothed_biases(spans, smooth_s), list(spans))


def bias_drift(spans) -> tuple[float, float]:
    """How far the bias moved over the recording, and that figure's standard error (rad/s).

    The drift is the norm of the difference between the per-axis median bias of the last
    third of the spans and of the first third (one span each when there are fewer than six);
    0 with one span. A head "at rest" sways, so each span's mean carries a few tenths of a
    deg/s of real rotation: the standard error combines each span's own (``spread`` over the
    square root of its 0.5 s blocks counted in fours, ``SWAY_BLOCKS``) with the scatter between
    the spans of a third (1.4826 x
    their median absolute deviation, from three spans on), x 1.25 for a median (its
    efficiency against a mean), so that a drift can be told from the sway."""
    if len(spans) < 2:
        return 0.0, 0.0
    b = np.array([s.bias for s in spans])
    se = np.array([_span_se(s) for s in spans])
    k = max(1, len(spans) // 3)

    def group(sl):
        bb, ss = b[sl], se[sl]
        med = np.median(bb, axis=0)
        var = np.mean(ss ** 2, axis=0)
        if len(bb) >= 3:
            var = var + (1.4826 * np.median(np.abs(bb - med), axis=0)) ** 2
        return med, 1.25 * np.sqrt(var / len(bb))

    (m0, s0), (m1, s1) = group(slice(0, k)), group(slice(len(spans) - k, None))
    return float(np.linalg.norm(m1 - m0)), float(np.linalg.norm(np.hypot(s0, s1)))


def bias_summary(spans, max_listed: int = 200) -> dict:
    """The ``fusion.gyro_bias`` record: method, every span that set the bias (up to
    ``max_listed``, evenly chosen on longer recordings; each with its own mean rate and spread),
    the first bias subtracted (smoothed, as the schedule has it) and the drift
    (:func:`bias_drift`), both of those spans; where some spans had no heading test, the
    steady turns about the vertical set aside (:func:`split_turns`: ``spans_rejected_as_turns``,
    ``turns`` with each one's times and rate) and ``spans_untestable_as_turns``. ``spans``: the
    list, or the :class:`TurnSplit` :func:`bias_schedule` was given."""
    split = _split(spans)
    spans = split.kept
    out = {"method": "still spans (headmon.fuse.bias)", "still_spans": len(spans),
           "still_s": round(sum(s.duration_s for s in spans), 1)}
    if split.tested:
        out.update(spans_rejected_as_turns=len(split.turns), spans_untestable_as_turns=split.untestable,
                   turns=[_turn_dict(s, r) for s, r in split.turns[:max_listed]])
    if not spans:
        out.update(estimated=False)
        return out
    b = np.degrees(smoothed_biases(spans))
    drift, drift_se = bias_drift(spans)
    pick = np.unique(np.linspace(0, len(spans) - 1, min(len(spans), max_listed)).round().astype(int))
    out.update(estimated=True, first_bias_dps=[round(float(v), 4) for v in b[0]],
               bias_norm_dps=round(float(np.linalg.norm(b[0])), 4),
               drift_dps=round(float(np.degrees(drift)), 4), drift_se_dps=round(float(np.degrees(drift_se)), 4),
               spans=[spans[i].to_dict() for i in pick])
    if len(spans) > len(pick):
        out["spans_listed"] = f"{len(pick)} of {len(spans)}, evenly spaced"
    return out


def _turn_dict(s: StillSpan, rate: float) -> dict:
    """A span set aside as a steady turn: its record (:meth:`StillSpan.to_dict`) and its rate about the vertical."""
    return {**s.to_dict(), "turn_rate_dps": round(float(np.degrees(rate)), 3)}


def estimate(t_ns, gyro, accel, rate_hz, mag=None, params: BiasParams = BiasParams(), max_gap_s: float = 1.0):
    """Still spans and schedule of whole arrays: ``(spans, schedule or None)``."""
    sb = StillBlocks(rate_hz, params, max_gap_s)
    sb.add(t_ns, gyro, accel, mag)
    spans = still_spans(sb.blocks(), rate_hz, params)
    return spans, bias_schedule(spans, params.smooth_s)
