"""A self-check of every fused file: ``fusion.quality``, and a warning where a figure is off.

An orientation filter's output looks equally believable whether it is right or 50 deg off.
These figures come from the fused file itself, without ground truth, and say which:

- ``rest_share``: share of samples the filter detected at rest (flag bit 0). No threshold (a
  walk has none); a recording whose still spans (``gyro_bias``) cover far more than the
  filter's rest means the filter did not believe them.
- ``gravity_residual_deg``: during quasi-static blocks (0.5 s whose gravity-free acceleration
  has a spread below 0.3 m/s^2 and whose specific force is within 1.5 m/s^2 of g: the
  accelerometer then reads gravity alone), the angle between the block's mean specific
  force rotated to ENU, ``R(q) a``, and the vertical: the estimated gravity direction against
  the measured one (``median``, ``p95``, ``blocks``). A right filter keeps it at a degree or
  two (the accelerometer's own errors, e.g. an uncalibrated cross-axis of a few %), and its p95
  at 5-15 deg: for a few seconds after a sprint or a drive VQF is that far off while it
  recovers (the same on an ideal device). Above ``GRAVITY_MEDIAN_MAX_DEG`` (median) or
  ``GRAVITY_P95_MAX_DEG`` (p95): warned.
- ``gyro_bias``: the bias measured on the still spans (:mod:`headmon.fuse.bias`): the first
  estimate and how far it moved between spans (``drift_dps``, with its standard error
  ``drift_se_dps``: :func:`headmon.fuse.bias.bias_drift`). No still span: warned (the
  filter's own estimate is all there is). A drift above ``BIAS_DRIFT_MAX_DPS`` and above
  ``DRIFT_SIGNIFICANCE`` standard errors: warned. Where some spans had no heading test (no
  magnetometer, or a disturbed field), ``spans_rejected_as_turns`` counts those set aside as
  steady turns about the vertical (:func:`headmon.fuse.bias.split_turns`: they set no bias and
  no drift) and ``spans_untestable_as_turns`` those too far from two others to be judged; the
  one line of :func:`quality_line` says both.
  With a gyroscope calibration applied, a remaining bias above ``CAL_BIAS_MAX_DPS``: warned
  (the calibration is stale or the temperature differs).
- ``mag_trusted_share`` (9-axis only): share of samples whose magnetic field the filter
  trusted. Below ``MAG_TRUSTED_MIN`` on a recording of at least ``MAG_WARN_MIN_S``: warned
  (heading follows the gyroscope there).

Each warning is one line: the figure, its value, the threshold and what to do.
"""
from __future__ import annotations

import numpy as np

from headmon import quat as Q
from headmon.fuse.bias import BiasParams

GRAVITY_MEDIAN_MAX_DEG = 3.0
GRAVITY_P95_MAX_DEG = 20.0
BIAS_DRIFT_MAX_DPS = 1.0
#: ... and more than this many standard errors (a swaying head's spans scatter by tenths of a deg/s)
DRIFT_SIGNIFICANCE = 3.0
CAL_BIAS_MAX_DPS = 1.0
MAG_TRUSTED_MIN = 0.5
#: shorter recordings are not warned about the field: VQF confirms a field only after seconds
#: of turning (its magNewTime, 20 s), so a short or still recording never gets one
MAG_WARN_MIN_S = 60.0
#: quasi-static block: spread of the gravity-free acceleration and | |f| - g | below these (m/s^2)
STEADY_SD_MAX = 0.3
NORM_TOL = 1.5
BLOCK_S = 0.5


class GravityResidual:
    """The gravity-direction residual of a stream of fused rows fed in batches:
    ``add(accel_world)`` (gravity-free ENU, m/s^2), then ``angles_deg()``."""

    def __init__(self, rate_hz: float):
        self.n_block = max(3, int(round(BLOCK_S * rate_hz)))
        self._rest = np.empty((0, 3))
        self._angles: list[np.ndarray] = []   # per batch: the steady blocks' angles, deg

    def add(self, accel_world):
        f = np.asarray(accel_world, dtype=float).reshape(-1, 3) + np.array([0.0, 0.0, Q.GRAVITY])  # R(q) a
        if len(self._rest):
            f = np.concatenate([self._rest, f])
        k = len(f) // self.n_block
        self._rest = f[k * self.n_block:]
        if k == 0:
            return
        fb = f[:k * self.n_block].reshape(k, self.n_block, 3)
        with np.errstate(invalid="ignore"):
            mean, sd = fb.mean(axis=1), fb.std(axis=1).max(axis=1)
            norm = np.linalg.norm(mean, axis=1)
            steady = (sd <= STEADY_SD_MAX) & (np.abs(norm - Q.GRAVITY) <= NORM_TOL)
            ang = np.degrees(np.arctan2(np.hypot(mean[:, 0], mean[:, 1]), mean[:, 2]))
        self._angles.append(ang[steady & np.isfinite(ang)])

    def angles_deg(self) -> np.ndarray:
        return np.concatenate(self._angles) if self._angles else np.empty(0)


def _r(x, nd=4):
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def quality(n_samples: int, flag_counts: dict, use_mag: bool, gravity_angles_deg, bias: dict,
            gyro_calibrated: bool | None, duration_s: float = float("inf"), mag_calibrated: bool | None = None,
            gyro: bool = True) -> dict:
    """The ``fusion.quality`` record (module docstring), with its ``warnings`` (lines).
    ``gyro`` False: the recording has no gyroscope (:mod:`headmon.fuse.tilt`): no bias, no drift,
    nothing about them is warned, and ``gyroscope: false`` says why."""
    n = max(int(n_samples), 1)
    ang = np.asarray(gravity_angles_deg, float)
    grav = {"median": _r(np.median(ang)) if len(ang) else None, "p95": _r(np.percentile(ang, 95)) if len(ang) else None,
            "blocks": int(len(ang)), "block_s": BLOCK_S}
    q = {"rest_share": _r(flag_counts.get("rest", 0) / n),
         "gravity_residual_deg": grav,
         "gyro_bias": {k: bias[k] for k in ("estimated", "still_spans", "still_s", "first_bias_dps", "bias_norm_dps",
                                           "drift_dps", "drift_se_dps", "spans_rejected_as_turns",
                                           "spans_untestable_as_turns") if k in bias},
         "mag_trusted_share": _r(1.0 - flag_counts.get("mag_rejected", 0) / n) if use_mag else None,
         "thresholds": {"gravity_residual_median_deg": GRAVITY_MEDIAN_MAX_DEG,
                        "gravity_residual_p95_deg": GRAVITY_P95_MAX_DEG, "bias_drift_dps": BIAS_DRIFT_MAX_DPS,
                        "calibrated_bias_dps": CAL_BIAS_MAX_DPS, "mag_trusted_share": MAG_TRUSTED_MIN}}
    if not gyro:
        q["gyroscope"] = False
        q["yaw_observed"] = False
    q["warnings"] = quality_warnings(q, bias, gyro_calibrated, duration_s, mag_calibrated)
    return q


def quality_warnings(q: dict, bias: dict, gyro_calibrated: bool | None, duration_s: float = float("inf"),
                     mag_calibrated: bool | None = None) -> list:
    """One line per figure past its threshold: the figure, its value, the threshold, what to do.
    ``mag_calibrated`` False: a calibration was applied without a magnetometer part, which
    ``fuse`` has warned about already (expect magnetometer rejection), so the field's share is
    not warned a second time."""
    out = []
    g = q["gravity_residual_deg"]
    if g["median"] is not None and (g["median"] > GRAVITY_MEDIAN_MAX_DEG or g["p95"] > GRAVITY_P95_MAX_DEG):
        out.append(f"gravity residual median {g['median']:.1f} deg, p95 {g['p95']:.1f} deg over {g['blocks']} "
                   f"quasi-static blocks (limits {GRAVITY_MEDIAN_MAX_DEG:g} / {GRAVITY_P95_MAX_DEG:g} deg): the "
                   "estimated gravity direction disagrees with the accelerometer, so roll and pitch may be off by as "
                   "much; check the units and axes (`headmon info`), calibrate the accelerometer and gyroscope "
                   "(`headmon calibrate fit`), or try --gyro-bias auto / --method vqf")
    if bias.get("estimated") is False:
        if gyro_calibrated:
            out.append("no still span (>= 3 s with the gyroscope and accelerometer at their noise) to check the "
                       "gyroscope calibration's bias against: the calibration's bias is used as it is")
        else:
            out.append("gyroscope bias could not be estimated: the recording has no still span (>= 3 s with the "
                       "gyroscope and accelerometer at their noise), and the filter's own estimate is clipped at "
                       "2 deg/s, so an uncalibrated gyroscope drifts; calibrate it (`headmon calibrate fit --method "
                       "turntable|ferraris|multi-pose`, then `calibrate apply`) or record 10 s still at the start")
    elif bias.get("estimated"):
        drift, se = bias.get("drift_dps", 0), bias.get("drift_se_dps", 0)
        if drift > BIAS_DRIFT_MAX_DPS and drift > DRIFT_SIGNIFICANCE * se:
            line = (f"gyroscope bias moved by {drift:.2f} ± {se:.2f} deg/s between the {bias['still_spans']} still "
                    f"spans (limit {BIAS_DRIFT_MAX_DPS:g} deg/s): orientation between far-apart spans may drift "
                    "(warming up, temperature); record still spans more often, or calibrate at the recording's "
                    "temperature")
            if q["mag_trusted_share"] is None:
                # headmon.fuse.bias criterion 2: only the field tells a steady turn about the vertical from a bias
                line += ("; without a magnetometer a steady turn about the vertical (a vehicle in a bend, a turning "
                         "chair) passes as a still span and reads as bias, so part of this movement may be such turns: "
                         "a gyroscope calibration (`headmon calibrate fit`) avoids relying on the spans")
            out.append(line)
        if gyro_calibrated and bias.get("bias_norm_dps", 0) > CAL_BIAS_MAX_DPS:
            out.append(f"the calibrated gyroscope still reads {bias['bias_norm_dps']:.2f} deg/s at rest (limit "
                       f"{CAL_BIAS_MAX_DPS:g} deg/s): the calibration's bias is stale or was fitted at another "
                       "temperature; the bias measured on the still spans is subtracted, refit the gyroscope "
                       "calibration to use it for other recordings")
    m = q["mag_trusted_share"]
    if m is not None and m < MAG_TRUSTED_MIN and duration_s >= MAG_WARN_MIN_S and mag_calibrated is not False:
        out.append(f"magnetic field trusted for {100 * m:.0f} % of the samples (limit {100 * MAG_TRUSTED_MIN:.0f} %: "
                   "disturbed, or not yet confirmed: VQF confirms a field while the head turns); heading there "
                   "follows the gyroscope and corrects slowly; calibrate the magnetometer (`headmon calibrate fit "
                   "--method mag`) or use --no-mag where the field is disturbed")
    return out


def _turns_said(b: dict, no_mag: bool) -> str:
    """The part of :func:`quality_line` about the steady turns about the vertical set aside
    (:func:`headmon.fuse.bias.split_turns`); "" when every span's heading was tested."""
    n, alone = b.get("spans_rejected_as_turns"), b.get("spans_untestable_as_turns", 0)
    if n is None:
        return ""
    why = "no magnetometer" if no_mag else "the field disturbed there"
    out = ""
    if n:
        out = f", {n} still span(s) set aside as steady turns about the vertical ({why} to tell them from rest)"
    if alone:
        out += (f", {alone} still span(s) with fewer than two others within {BiasParams.smooth_s / 60:g} min: a "
                f"steady turn about the vertical there cannot be told from the bias ({why})")
    return out


def quality_line(q: dict | None) -> str:
    """One line for people (``info``, the report's summary): the figures, or that they are absent."""
    if not isinstance(q, dict):
        return "fusion quality: not recorded (fused by an older headmon; fuse again to get it)"
    parts = []
    g = q.get("gravity_residual_deg") or {}
    if g.get("median") is not None:
        parts.append(f"gravity residual {g['median']:.1f} deg (p95 {g['p95']:.1f})")
    else:
        parts.append("gravity residual: no quasi-static block")
    b = q.get("gyro_bias") or {}
    if q.get("gyroscope") is False:
        parts.append("no gyroscope (tilt from the accelerometer alone: no yaw, no gyro bias or drift; the gravity "
                     "residual checks only the low-pass lag)")
    elif b.get("estimated"):
        parts.append(f"gyro bias {b['bias_norm_dps']:.2f} deg/s from {b['still_spans']} still span(s), "
                     f"drift {b['drift_dps']:.2f}" + (f" ± {b['drift_se_dps']:.2f}" if "drift_se_dps" in b else "")
                     + " deg/s" + _turns_said(b, q.get("mag_trusted_share") is None))
    elif b.get("estimated") is False:
        parts.append("gyro bias not estimated (no still span)")
    if q.get("rest_share") is not None:
        parts.append(f"rest {100 * q['rest_share']:.0f} %")
    if q.get("mag_trusted_share") is not None:
        parts.append(f"field trusted {100 * q['mag_trusted_share']:.0f} %")
    w = q.get("warnings") or []
    return "fusion quality: " + ", ".join(parts) + (f"; {len(w)} warning(s)" if w else "; ok")
