"""Non-wear detection for a head-worn IMU: the spans where the device is not on a head.

Every model's activities table (``headmon classify predict``, the built-in ``headmon-default``
included) has these windows relabelled ``non-wear`` after the classifier: the classifier
sees a device on a table as ``still``, exactly like a seated patient (issue 29: all 1,797
windows of an hour on a table were ``still``).

Method
------
The accelerometer criteria of van Hees et al. 2013 as GGIR applies them (van Hees VT, Gorzelniak
L, Dean Leon EC, et al., "Separating movement and gravity components in an acceleration signal
and implications for the assessment of human daily physical activity", PLoS ONE 8:e61691; GGIR
``g.getmeta``/``g.weardecision``: an interval is non-wear when, for at least two of the three
axes, the acceleration's SD is below 13 mg or its range below 50 mg) are necessary here but far
from sufficient: a head resting while the patient sits or sleeps passes them too (its postural
sway tilts the accelerometer by tenths of a degree: a few mg). What only an IMU on a head sees
decides:

1. **no physiological rotation**: a worn head is never still to the gyroscope's noise: postural
   sway, breathing and the pulse turn it by hundredths to tenths of a degree at 0.15-0.7 Hz
   (Hernandez, Li, Rehg & Picard 2014, "BioGlass: physiological parameter estimation using a
   head-mounted wearable device", MobiHealth; breathing and heart beats in a head-worn gyroscope
   of a still wearer, sitting, standing and lying). Per block, the gyroscope's power spectral
   density in that band (``phys_band_hz``, the mean of each axis's periodogram after a linear
   detrend, so any bias and slow drift drop out) over the median density of the same axis in a
   reference band (``noise_band_hz``, 3-8 Hz: above a resting head's motion, below any sensor's
   low-pass), the largest of the three axes, must stay under ``max_band_ratio`` (4). On a table
   the ratio would be 1 for white noise; the simulated device (quantised to 0.59 deg/s, its bias
   drifting under the noise) reads 1.3-2.6 in 120 s blocks (seeds 1-4), a worn resting head
   several times more (the simulated sleeper's breathing of 0.06 deg: 6.6-21; sitting: 200 and
   more). Per axis
   and the largest, since breathing turns the head mostly about one axis.
   The threshold is relative to the device's own noise, so a quieter gyroscope detects finer
   motion, and a device whose low-pass cuts into the reference band errs on the side of wear.
2. **an orientation held**: the gravity direction of every block (the accelerometer's block mean)
   stays within ``max_tilt_deg`` (0.5 deg) of the span's first block; a head shifts posture by
   more within minutes, a table never does. A larger tilt starts a new span.
3. **long enough**: the span lasts ``min_duration_s`` (15 min, i.e. 8 blocks) or more; shorter
   quiet spells stay the classifier's.

Blocks are ``block_s`` (120 s) on the recording's window grid (the spans' edges are found to
within a block); a block needs 90 % of its samples.
Lying on its side while the time of day says awake is a hint, not a rule, and is not used.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from headmon.errors import check_number

GRAVITY_MG = 1000.0 / 9.80665  # mg per m/s^2
NON_WEAR = "non-wear"


@dataclass(frozen=True)
class NonWearParams:
    """Thresholds of :func:`nonwear_blocks` and :func:`nonwear_spans` (see the module docstring)."""

    block_s: float = 120.0
    min_duration_s: float = 900.0
    acc_sd_mg: float = 13.0          # van Hees 2013 / GGIR: SD below this on >= 2 axes ...
    acc_range_mg: float = 50.0       # ... or the range below this on >= 2 axes
    phys_band_hz: tuple = (0.15, 0.7)
    noise_band_hz: tuple = (3.0, 8.0)
    max_band_ratio: float = 4.0
    max_tilt_deg: float = 0.5
    min_coverage: float = 0.9

    def __post_init__(self):
        check_number("non-wear block_s", self.block_s, above=0, unit="s")
        check_number("--non-wear-min", self.min_duration_s, at_least=self.block_s, unit="s",
                     hint=" (at least one block)")
        check_number("non-wear max_band_ratio", self.max_band_ratio, above=0)

    def to_dict(self):
        return dataclasses.asdict(self)


def _block_features(t, acc, gyr, fs, p: NonWearParams):
    """Features of one block's samples: (acc_ok, band ratio, gravity direction (3,))."""
    from scipy import signal

    a_mg = acc * GRAVITY_MG
    sd = a_mg.std(axis=0)
    rng = a_mg.max(axis=0) - a_mg.min(axis=0)
    acc_ok = (np.sum(sd < p.acc_sd_mg) >= 2) or (np.sum(rng < p.acc_range_mg) >= 2)
    fin = np.isfinite(gyr).all(axis=1)
    if fin.sum() < 16:   # no gyroscope (all NaN): criterion 1 not measured (detect_file's gyro=False)
        ratio = float("nan")
    else:
        f, P = signal.periodogram(gyr[fin], fs=fs, window="hann", detrend="linear", axis=0)
        lo = (f >= p.phys_band_hz[0]) & (f <= p.phys_band_hz[1])
        hi = (f >= p.noise_band_hz[0]) & (f <= p.noise_band_hz[1])
        # per axis (breathing turns the head mostly about one axis), the largest
        ratio = (float(np.max(P[lo].mean(axis=0) / np.maximum(np.median(P[hi], axis=0), 1e-30)))
                 if lo.any() and hi.any() else np.inf)
    g = acc.mean(axis=0)
    g = g / max(np.linalg.norm(g), 1e-12)
    return bool(acc_ok), ratio, g


def nonwear_blocks(t_ns, accel, gyro, params: NonWearParams = NonWearParams(), origin_ns=None):
    """Per-block features of a stretch of ``/imu``: dict of ``t_start_ns``, ``t_end_ns``,
    ``acc_ok`` (the GGIR accelerometer criterion), ``band_ratio`` (criterion 1), ``gravity`` (B, 3)
    (criterion 2's direction) and ``quiet`` (criteria 1 and the GGIR one). ``accel`` m/s^2 and
    ``gyro`` rad/s (N, 3) in the sensor's axes; blocks of ``block_s`` from ``origin_ns``."""
    p = params
    t_ns = np.asarray(t_ns, np.int64)
    out: dict[str, list] = {"t_start_ns": [], "t_end_ns": [], "acc_ok": [], "band_ratio": [], "gravity": []}
    if t_ns.size < 16:
        return {k: np.asarray(v) for k, v in out.items()} | {"quiet": np.zeros(0, bool)}
    fs = 1e9 / float(np.median(np.diff(t_ns)))
    B = int(round(p.block_s * 1e9))
    origin = int(t_ns[0]) if origin_ns is None else int(origin_ns)
    k = (t_ns - origin) // B
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    ends = np.r_[starts[1:], t_ns.size]
    need = p.min_coverage * p.block_s * fs
    for a, b in zip(starts, ends):
        if b - a < need:
            continue
        acc_ok, ratio, g = _block_features(t_ns[a:b], np.asarray(accel[a:b], float), np.asarray(gyro[a:b], float),
                                           fs, p)
        t0 = origin + int(k[a]) * B
        out["t_start_ns"].append(t0)
        out["t_end_ns"].append(t0 + B)
        out["acc_ok"].append(acc_ok)
        out["band_ratio"].append(ratio)
        out["gravity"].append(g)
    res = {"t_start_ns": np.asarray(out["t_start_ns"], np.int64), "t_end_ns": np.asarray(out["t_end_ns"], np.int64),
           "acc_ok": np.asarray(out["acc_ok"], bool), "band_ratio": np.asarray(out["band_ratio"], float),
           "gravity": np.asarray(out["gravity"], float).reshape(-1, 3)}
    res["quiet"] = res["acc_ok"] & (res["band_ratio"] < p.max_band_ratio)
    return res


def nonwear_spans(blocks, params: NonWearParams = NonWearParams()):
    """``[(t_start_ns, t_end_ns), ...]``: runs of consecutive quiet blocks whose gravity direction
    stays within ``max_tilt_deg`` of the run's first block, lasting ``min_duration_s`` or more."""
    p = params
    spans = []
    cos_max = np.cos(np.radians(p.max_tilt_deg))
    run = None   # (first block index, its gravity, t_start, t_end)
    ts, te, quiet, g = blocks["t_start_ns"], blocks["t_end_ns"], blocks["quiet"], blocks["gravity"]

    def close(r):
        if r is not None and (r[3] - r[2]) >= p.min_duration_s * 1e9 - 1:
            spans.append((int(r[2]), int(r[3])))

    for i in range(len(ts)):
        if not quiet[i]:
            close(run)
            run = None
            continue
        if run is not None and (ts[i] != run[3] or float(g[i] @ run[1]) < cos_max):
            close(run)   # a missing block (gap) or a change of orientation ends the run
            run = None
        run = (i, g[i], ts[i], te[i]) if run is None else (run[0], run[1], run[2], te[i])
    close(run)
    return spans


def detect_file(f, params: NonWearParams = NonWearParams(), batch_size=360_000, origin_ns=None, gyro=True):
    """Non-wear spans of an open :class:`headmon.mcapio.StageFile` (its ``/imu``, read in batches
    cut on block boundaries) and the blocks' features: ``(spans, blocks)``.

    ``gyro`` False (an accelerometer-only device, :mod:`headmon.fuse.tilt`): criterion 1 cannot
    be measured, so a block is quiet by the GGIR accelerometer SD/range rule alone (van Hees et
    al. 2013, as GGIR decides non-wear without a gyroscope), with criteria 2 and 3 kept. A head
    at rest (sitting still, asleep) passes that rule as well, so such a recording can call a
    long still rest non-wear where the full rule would not; the metadata's ``method`` says so."""
    B = int(round(params.block_s * 1e9))
    parts = []
    carry = None
    origin = origin_ns

    def feats(d):
        return nonwear_blocks(d["log_time"], d["accel"], d["gyro"], params, origin_ns=origin)

    for d in f.iter_batches("/imu", batch_size=batch_size):
        t = np.asarray(d["log_time"], np.int64)
        if t.size == 0:
            continue
        d = {"log_time": t, "accel": np.asarray(d["accel"], float), "gyro": np.asarray(d["gyro"], float)}
        if origin is None:
            origin = int(t[0])
        if carry is not None:
            d = {k: np.concatenate([carry[k], d[k]]) for k in d}
        t = d["log_time"]
        cut = origin + ((int(t[-1]) - origin) // B) * B     # the last, maybe unfinished block waits
        i = int(np.searchsorted(t, cut))
        parts.append(feats({k: v[:i] for k, v in d.items()}))
        carry = {k: v[i:] for k, v in d.items()}
    if carry is not None and carry["log_time"].size:
        parts.append(feats(carry))
    parts = [q for q in parts if len(q["t_start_ns"])]
    if not parts:
        blocks = nonwear_blocks(np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), params)
    else:
        blocks = {k: np.concatenate([q[k] for q in parts]) for k in parts[0]}
    if not gyro:   # no gyroscope: the accelerometer's rule decides (band_ratio is NaN, not measured)
        blocks["band_ratio"] = np.full(len(blocks["t_start_ns"]), np.nan)
        blocks["quiet"] = blocks["acc_ok"].copy()
    return nonwear_spans(blocks, params), blocks


def mark_windows(table, spans):
    """Relabel the windows of an activities table (dict of columns) that lie inside a non-wear span
    (their midpoint): ``label`` becomes ``non-wear``, ``label_model`` keeps the classifier's, and a
    bool column ``non_wear``. Returns the table."""
    a = np.asarray(table["t_start_ns"], np.int64)
    b = np.asarray(table["t_end_ns"], np.int64)
    mid = a + (b - a) // 2
    off = np.zeros(a.size, bool)
    for s, e in spans:
        off |= (mid >= s) & (mid < e)
    lab = np.asarray(table["label"]).astype(object)
    table["label_model"] = lab.astype(str)
    lab = lab.copy()
    lab[off] = NON_WEAR
    table["label"] = lab.astype(str)
    table["non_wear"] = off
    return table


def nonwear_meta(spans, blocks, params: NonWearParams = NonWearParams(), gyro=True) -> dict:
    """The ``non_wear`` record of the activities table's metadata: method, thresholds, spans and
    the share of blocks that met each criterion (``gyro`` False: the accelerometer-only rule)."""
    n = len(blocks["t_start_ns"])
    method = ("GGIR accelerometer SD/range (van Hees et al. 2013) and the gyroscope's 0.15-0.7 Hz "
              "power over its 3-8 Hz noise (no breathing, pulse or sway) and the gravity direction held; "
              "headmon.classify.nonwear") if gyro else (
              "accelerometer only (no gyroscope): GGIR accelerometer SD/range (van Hees et al. 2013) and the "
              "gravity direction held; without the gyroscope's breathing/sway band a head at rest for "
              f"{params.min_duration_s / 60:g} min or more can be called non-wear; headmon.classify.nonwear")
    return {"method": method, "gyroscope": bool(gyro),
            "parameters": params.to_dict(),
            "spans": [{"t_start_ns": int(a), "t_end_ns": int(b), "duration_s": (b - a) / 1e9} for a, b in spans],
            "non_wear_s": float(sum(b - a for a, b in spans) / 1e9),
            "blocks": n, "blocks_acc_ok": int(blocks["acc_ok"].sum()) if n else 0,
            "blocks_quiet": int(blocks["quiet"].sum()) if n else 0}
