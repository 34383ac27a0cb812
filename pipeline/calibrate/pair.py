"""Two sensors on one head: the rotation between their frames, and a mirrored frame named.

A head is rigid, so two sensors on it turn together: their angular rates are the same vector
in two frames, ``omega_B = R omega_A``, with ``R`` the fixed rotation from sensor A's axes to
sensor B's (``v_B = R v_A``). Their accelerometers agree the same way up to the lever arm
between them (tangential and centripetal terms; not modelled here) — and that is what tells a
mirror image: an accelerometer is a polar vector and a gyroscope an
axial one, so a frame that was reflected (one axis pointing the other way, as in a left-handed
"body frame") shows up differently in the two.

- :func:`fit_pair_rotation` (arrays): ``R`` from the angular rates of the samples with enough
  rotation, by the solution of Wahba's problem (Wahba 1965, "A least squares estimate of
  satellite attitude", SIAM Review 7(3):409) through the SVD of the cross-covariance (Kabsch
  1976, Acta Cryst. A32:922; Markley 1988, "Attitude determination using vector observations and
  the singular value decomposition", J. Astronaut. Sci. 36(3):245): ``H = sum a_i b_i^T =
  U S V^T``; ``R = V diag(1, 1, d) U^T`` with ``d = det(V U^T)`` is the best rotation
  (``det R = +1``) and with ``d = -det(V U^T)`` the best reflection (``det R = -1``, the best
  fit after negating one axis: Kabsch's fit without the determinant correction). The rates are centred
  first, so a different gyroscope bias in each sensor does not disturb the fit (the difference,
  ``mean(omega_B) - R mean(omega_A)``, is reported). Then the sign search: which axes of B (or
  of A) to negate, in the accelerometer and in the gyroscope, for both to agree on one proper
  rotation; among the fixes that fit, the one with the smallest remaining rotation (the sensors
  are meant to be in one head frame after ``ingest --mount``).
- :func:`pair_files` (two stage files): both ``/imu`` streams on their common time (the
  lower-rate recording's times; the other interpolated linearly, never across a gap), a
  time-offset estimate (cross-correlation of ``|omega|``), the fit, and the fix in the
  ``--columns`` names the ``device`` metadata records.

Verdicts: ``same frame`` (rotation below ``same_frame_deg``), ``rotated`` (a proper rotation,
accelerometer and gyroscope agree), ``mirrored`` (a fix with a reflection is needed: named),
``inconsistent`` (the accelerometer and gyroscope need different sign fixes that are each a
rotation), ``no fit`` (no candidate explains the rates: not one head, or not one time).
"""
from __future__ import annotations

import dataclasses
import itertools
import warnings
from dataclasses import dataclass, field

import numpy as np

from headmon import quat as Q
from headmon.errors import DegenerateInput, HeadmonWarning, InputError
from headmon.jsonvalues import jsonable
from headmon.params import check, param
from headmon.results import RecordResult

#: A fit is "far better" than another when its residual is below this share of the other's: the
#: reflection beats the rotation (a mirror), or a sign fix beats no fix.
FAR_BETTER = 0.5
#: Accelerometer residuals within this much (m/s^2) of the best count as equally good (sensor noise;
#: the lever arm between the sensors is not modelled).
ACCEL_FLOOR = 0.1
#: Accelerometer fits within this factor of the best (plus ACCEL_FLOOR) count as equally good.
ACCEL_NEAR = 1.5
#: The accelerometers are compared as moving averages over this long (s; with ``fs`` given).
#: On eargait with the ears' 34 ms clock offset left in, the right sign pattern leaves 1.57
#: m/s^2 RMS and the nearest wrong one 2.39 sample by sample, 0.50 and 1.35 averaged over 0.5 s.
ACCEL_SMOOTH_S = 0.5
#: A fit whose rate residual is above this share of the rate RMS explains nothing ("no fit").
NO_FIT_SHARE = 0.5


@dataclass(frozen=True)
class PairParams:
    """Tuning of ``headmon calibrate pair`` (its options come from these fields)."""

    min_rate_dps: float = param(5.0, "Samples used for the fit: those where either sensor turns faster than this "
                                     "(each sensor's median rate removed first).", unit="deg/s", range={"at_least": 0})
    min_spread_dps: float = param(2.0, "Least rate spread about the direction the head turned least; below it "
                                       "the rotation about that direction is undetermined and the pair is refused.",
                                  unit="deg/s", range={"above": 0})
    min_motion_s: float = param(10.0, "Common time with motion below which a warning says the figures are "
                                      "uncertain.", unit="s", range={"at_least": 0})
    same_frame_deg: float = param(5.0, "A fitted rotation below this is called the same frame.", unit="deg",
                                  range={"above": 0, "at_most": 180})
    align_time: bool = param(True, "Shift B's times by the offset the |omega| cross-correlation finds before "
                                   "fitting (a clock offset between the recordings); off: the time stamps as they are.")
    max_lag_s: float = param(2.0, "Time-offset search range (each way) of the |omega| cross-correlation.",
                             unit="s", range={"above": 0})

    def __post_init__(self):
        check(self)


#: The eight sign patterns of three axes, fewest negations first.
SIGNS = sorted((np.array(s, float) for s in itertools.product((1.0, -1.0), repeat=3)),
               key=lambda s: (int(np.sum(s < 0)), tuple(-s)))


def kabsch(a, b, proper=True):
    """The orthogonal ``R`` (3, 3) minimising ``sum |b_i - c_b - R (a_i - c_a)|^2`` over centred
    vectors (Wahba's problem by the SVD of the cross-covariance: Kabsch 1976, Markley 1988):
    the best rotation (``det R = +1``) when ``proper``, else the best reflection
    (``det R = -1``). Returns ``(R, rms)``, ``rms`` the residual vector RMS."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ac, bc = a - a.mean(0), b - b.mean(0)
    U, _, Vt = np.linalg.svd(ac.T @ bc)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d if proper else -d]) @ U.T
    return R, _rms(bc - ac @ R.T)


def _rms(e):
    return float(np.sqrt(np.mean(np.sum(np.asarray(e) ** 2, axis=1)))) if len(e) else float("nan")


def _angle_deg(R):
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def _corr(x, y):
    out = []
    for i in range(3):
        sx, sy = np.std(x[:, i]), np.std(y[:, i])
        out.append(float(np.corrcoef(x[:, i], y[:, i])[0, 1]) if sx > 0 and sy > 0 else float("nan"))
    return out


def rotation_summary(R) -> dict:
    """Quaternion (w, x, y, z; Hamilton, A's axes -> B's), axis and angle (deg) of a rotation matrix."""
    q = Q.from_matrix(R)
    rv = Q.to_rotvec(q)
    ang = float(np.degrees(np.linalg.norm(rv)))
    axis = (rv / np.linalg.norm(rv)).tolist() if ang > 1e-9 else [0.0, 0.0, 1.0]
    return {"matrix": np.asarray(R).tolist(), "quaternion_wxyz": q.tolist(), "axis": axis, "angle_deg": ang}


def axis_words(axis) -> str:
    """``axis`` (3,) as words: the nearest /imu axis when within 10 deg (``-y``), else the vector."""
    axis = np.asarray(axis, float)
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) >= np.cos(np.radians(10)):
        return ("-" if axis[k] < 0 else "") + "xyz"[k]
    return "(" + ", ".join(f"{v:+.2f}" for v in axis) + ")"


_WHAT = ("record 10 s or more of head movement about several axes (nod, shake, tilt the head) with both "
         "sensors worn")


def fit_pair_rotation(omega_a, omega_b, accel_a=None, accel_b=None, *, params: PairParams = PairParams(),
                      fs=None, where="") -> dict:
    """Rotation between two sensors on one head from their angular rates (module docstring).

    ``omega_a``, ``omega_b`` (N, 3) rad/s and, optionally, ``accel_a``, ``accel_b`` (N, 3) m/s^2:
    the same N instants (see :func:`align`; NaN rows are left out), ``fs`` (Hz) their rate.
    Returns a JSON-able dict: ``rotation`` (``omega_B = R omega_A``), ``residual_dps``,
    ``residual_share`` (of the rate RMS), ``bias_difference_dps``, ``correlation_before`` /
    ``correlation_after`` (per axis), ``samples_used``, the ``proper`` and ``reflection`` fits,
    the accelerometer check (``accel``: RMS of ``a_B - R a_A``, gravity included, over
    ``ACCEL_SMOOTH_S`` moving averages when ``fs`` is given, as recorded and with the fix), ``verdict`` and ``fix`` (the axes to negate, for B or for A). The
    correlations are over the samples used (those with rotation).

    Raises :class:`DegenerateInput` when too few samples turn or the head turned about one axis
    only (the rotation about it is then undetermined)."""
    wa, wb, acc, finite = _finite_rows(omega_a, omega_b, accel_a, accel_b, where)
    moving = _turning(wa, wb, finite, params, fs, where)
    n = int(moving.sum())
    A, B = wa[moving], wb[moving]
    weakest = _weakest_spread(A, params, where)
    notes = []
    if fs and n / fs < params.min_motion_s:
        notes.append(f"only {n / fs:.1f} s of common time with motion (>= {params.min_motion_s:g} s recommended): "
                     "the figures are uncertain")

    Rp, res_p = kabsch(A, B, proper=True)
    Ri, res_i = kabsch(A, B, proper=False)
    rate_rms = _rms(B - B.mean(0))
    Aa, Ab = _accel_averages(acc[0], acc[1], finite, fs) if acc is not None else (None, None)
    search = _SignSearch.of({1: (Rp, res_p), -1: (Ri, res_i)}, Aa, Ab)
    verdict, chosen = search.verdict(rate_rms, params.same_frame_deg)
    out = {
        "verdict": verdict,
        **_chosen_figures(chosen, A, B, rate_rms),
        "samples_used": n,
        "seconds_used": n / fs if fs else None,
        "weakest_rate_spread_dps": weakest,
        "proper": {"rotation": rotation_summary(Rp), "residual_dps": float(np.degrees(res_p)),
                   "residual_share": float(res_p / rate_rms)},
        "reflection": {"matrix": Ri.tolist(), "residual_dps": float(np.degrees(res_i)),
                       "residual_share": float(res_i / rate_rms)},
        "fix": search.fixes() if verdict in ("mirrored", "inconsistent") else None,
        "notes": notes,
        "params": dataclasses.asdict(params),
    }
    if Aa is not None and Ab is not None:
        out["accel"] = _accel_figures(chosen, search.plain, Aa, Ab)
    for msg in notes:
        warnings.warn(f"{where}{msg}", HeadmonWarning, stacklevel=2)
    return out


def _finite_rows(omega_a, omega_b, accel_a, accel_b, where: str
                 ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray] | None, np.ndarray]:
    """The rates (and accelerations, None unless both are given) as float arrays, checked, and
    the rows where all of them are finite (at least 20, else :class:`DegenerateInput`)."""
    wa = np.asarray(omega_a, float)
    wb = np.asarray(omega_b, float)
    if wa.shape != wb.shape or wa.ndim != 2 or wa.shape[1] != 3:
        raise InputError(f"{where}angular rates must be two (N, 3) arrays of one length (got {wa.shape}, {wb.shape})")
    finite = np.all(np.isfinite(wa), 1) & np.all(np.isfinite(wb), 1)
    acc = None
    if accel_a is not None and accel_b is not None:
        acc = np.asarray(accel_a, float), np.asarray(accel_b, float)
        finite &= np.all(np.isfinite(acc[0]), 1) & np.all(np.isfinite(acc[1]), 1)
    if finite.sum() < 20:
        raise DegenerateInput(f"{where}only {int(finite.sum())} common samples: too little to fit the rotation "
                              f"between the sensors; {_WHAT}")
    return wa, wb, acc, finite


def _turning(wa: np.ndarray, wb: np.ndarray, finite: np.ndarray, params: PairParams, fs, where: str) -> np.ndarray:
    """The finite rows where either sensor turns faster than ``min_rate_dps`` (its median rate
    removed); :class:`DegenerateInput` when fewer than 20."""
    thr = np.radians(params.min_rate_dps)
    moving = finite & ((np.linalg.norm(wa - np.median(wa[finite], 0), axis=1) > thr)
                       | (np.linalg.norm(wb - np.median(wb[finite], 0), axis=1) > thr))
    n = int(moving.sum())
    secs = f" ({n / fs:.1f} s)" if fs else ""
    if n < 20:
        raise DegenerateInput(f"{where}only {n} common samples{secs} turn faster than {params.min_rate_dps:g} deg/s: "
                              f"too little rotation to fit the rotation between the sensors; {_WHAT}")
    return moving


def _weakest_spread(A: np.ndarray, params: PairParams, where: str) -> float:
    """A's rate spread (deg/s RMS) about the direction it turned least; :class:`DegenerateInput`
    below ``min_spread_dps`` (the rotation about that direction is undetermined)."""
    _, spread, vt = np.linalg.svd(A - A.mean(0), full_matrices=False)
    weakest = float(np.degrees(spread[-1] / np.sqrt(len(A))))
    if weakest < params.min_spread_dps:
        raise DegenerateInput(f"{where}the head turned about one axis only (rate spread {weakest:.2f} deg/s about "
                              f"{axis_words(vt[-1])} of A, below {params.min_spread_dps:g} deg/s): the rotation "
                              f"about it cannot be fitted; {_WHAT}")
    return weakest


def _accel_averages(aa: np.ndarray, ab: np.ndarray, finite: np.ndarray, fs) -> tuple[np.ndarray, np.ndarray]:
    """Both accelerometers over the whole common time, gravity included, as ``ACCEL_SMOOTH_S``
    moving averages when ``fs`` is given: what a clock offset, the lever arm and footfalls add
    is fast, a mirror's error is not."""
    Aa, Ab = aa[finite], ab[finite]
    if fs:
        from scipy.ndimage import uniform_filter1d
        k = max(1, int(round(ACCEL_SMOOTH_S * fs)))
        Aa, Ab = (uniform_filter1d(x, k, axis=0, mode="nearest") for x in (Aa, Ab))
    return Aa, Ab


@dataclass(frozen=True)
class _Candidate:
    """One sign fix: the axes of ``side`` negated in the accelerometer (``accel``, signs) and
    the gyroscope (``gyro``), ``R`` the gyro fit of ``gyro``'s determinant class, and the
    residuals it leaves (``accel_rms`` None without accelerometers)."""

    side: str
    accel: np.ndarray
    gyro: np.ndarray
    R: np.ndarray
    gyro_rms: float
    accel_rms: float | None

    def key(self) -> tuple:
        """The order among fixes that fit: smallest remaining rotation, fewest negations, residuals."""
        negations = int(np.sum(self.gyro < 0) + np.sum(self.accel < 0))
        return (round(_angle_deg(self.R)), negations, self.gyro_rms + (self.accel_rms or 0))


@dataclass(frozen=True)
class _SignSearch:
    """The sign search of :func:`fit_pair_rotation`: every candidate fix and the best residuals
    they are judged against."""

    cands: list[_Candidate]
    best_g: float                         # the best gyro residual (rotation or reflection)
    best_a: dict[str, float] | None       # per side, the best accel residual the gyroscope allows

    @classmethod
    def of(cls, fits: dict, Aa: np.ndarray | None, Ab: np.ndarray | None) -> _SignSearch:
        """Candidates: a sign pattern on B's axes (accel E, gyro F) or on A's, with the gyro fit of
        F's determinant class: F w_B = R w_A (B's side), or w_B = R F w_A (A's side)."""
        cands = []
        for side in ("B", "A"):
            for F in SIGNS:
                Qf, g = fits[int(np.prod(F))]
                R = np.diag(F) @ Qf if side == "B" else Qf @ np.diag(F)
                for E in (SIGNS if Aa is not None else [np.ones(3)]):
                    accel_rms = None
                    if Aa is not None and Ab is not None:
                        accel_rms = _rms(Ab * E - Aa @ R.T) if side == "B" else _rms(Ab - (Aa * E) @ R.T)
                    cands.append(_Candidate(side, E, F, R, g, accel_rms))
        best_g = min(res for _, res in fits.values())
        best_a = None
        if Aa is not None:
            # the best accelerometer residual of each side among the candidates the gyroscope allows
            best_a = {side: min(_accel_rms(c) for c in cands if c.side == side and c.gyro_rms * FAR_BETTER <= best_g)
                      for side in ("B", "A")}
        return cls(cands, best_g, best_a)

    @property
    def plain(self) -> _Candidate:
        """B's side, nothing negated: the pair as recorded."""
        return self.cands[0]

    def fits_well(self, c: _Candidate) -> bool:
        """The gyroscope residual not far worse than the best, and the accelerometer's near its side's best."""
        if c.gyro_rms * FAR_BETTER > self.best_g:
            return False
        return self.best_a is None or _accel_rms(c) <= ACCEL_NEAR * self.best_a[c.side] + ACCEL_FLOOR

    def good(self, side: str) -> list[_Candidate]:
        """The candidates of ``side`` that fit well."""
        return [c for c in self.cands if c.side == side and self.fits_well(c)]

    def verdict(self, rate_rms: float, same_frame_deg: float) -> tuple[str, _Candidate]:
        """The verdict (module docstring) and the candidate whose figures are reported."""
        plain = self.plain
        if self.best_g > NO_FIT_SHARE * rate_rms:
            return "no fit", min(self.cands, key=lambda c: (c.gyro_rms, c.accel_rms or 0))
        if self.fits_well(plain):
            return ("same frame" if _angle_deg(plain.R) < same_frame_deg else "rotated"), plain
        chosen = min(self.good("B"), key=_Candidate.key)
        reflect = np.prod(chosen.gyro) < 0 or np.prod(chosen.accel) < 0
        return ("mirrored" if reflect else "inconsistent"), chosen

    def fixes(self) -> dict:
        """The best fix of each side: the axes to negate, the rotation left and the residuals."""
        fix = {}
        for side in ("B", "A"):
            c = min(self.good(side), key=_Candidate.key)
            fix[side] = {"negate_accel": _axes_of(c.accel) if self.best_a is not None else None,
                         "negate_gyro": _axes_of(c.gyro), "remaining_rotation": rotation_summary(c.R),
                         "gyro_residual_dps": float(np.degrees(c.gyro_rms)), "accel_residual_m_s2": c.accel_rms}
        return fix


def _accel_rms(c: _Candidate) -> float:
    """``c``'s accelerometer residual (only called with accelerometers)."""
    assert c.accel_rms is not None
    return c.accel_rms


def _sides(c: _Candidate, signs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``signs`` applied on ``c``'s side: (for B, for A), ones on the other."""
    return (signs, np.ones(3)) if c.side == "B" else (np.ones(3), signs)


def _chosen_figures(chosen: _Candidate, A: np.ndarray, B: np.ndarray, rate_rms: float) -> dict:
    """The figures of the chosen relation, with its fix applied: rotation, residual, bias
    difference and the per-axis rate correlations before and after."""
    R = chosen.R
    Fb, Fa = _sides(chosen, chosen.gyro)
    Bf, Af = B * Fb, A * Fa
    e = (Bf - Bf.mean(0)) - (Af - Af.mean(0)) @ R.T
    return {
        "rotation": rotation_summary(R),
        "residual_dps": float(np.degrees(_rms(e))),
        "rate_rms_dps": float(np.degrees(rate_rms)),
        "residual_share": float(_rms(e) / rate_rms),
        "bias_difference_dps": np.degrees(Bf.mean(0) - R @ Af.mean(0)).tolist(),
        "correlation_before": _corr(A, B),
        "correlation_after": _corr(Af @ R.T, Bf),
    }


def _accel_figures(chosen: _Candidate, plain: _Candidate, Aa: np.ndarray, Ab: np.ndarray) -> dict:
    """The accelerometer check: its residual with the chosen fix and as recorded, and the
    per-axis correlations before and after."""
    Eb, Ea = _sides(chosen, chosen.accel)
    return {"residual_m_s2": chosen.accel_rms, "residual_as_recorded_m_s2": plain.accel_rms,
            "samples": int(len(Aa)), "correlation_before": _corr(Aa, Ab),
            "correlation_after": _corr((Aa * Ea) @ chosen.R.T, Ab * Eb)}


def _axes_of(signs) -> list[str]:
    return [a for a, s in zip("xyz", signs) if s < 0]


# ----------------------------------------------------------------------------- two recordings

def _at(t_src, x_src, t_dst):
    """``x_src`` (N, 3) linearly interpolated at ``t_dst``; NaN where the two samples around a
    time are further apart than 1.5 of the source's median step (a gap) or outside its span."""
    t_src = np.asarray(t_src, np.int64)
    step = float(np.median(np.diff(t_src))) if len(t_src) > 1 else 0.0
    rel = (t_src - t_src[0]).astype(float)
    q = (np.asarray(t_dst, np.int64) - t_src[0]).astype(float)
    out = np.column_stack([np.interp(q, rel, x_src[:, i]) for i in range(x_src.shape[1])])
    j = np.clip(np.searchsorted(rel, q), 1, max(len(rel) - 1, 1))   # the source samples j-1, j around q
    exact = rel[j] == q
    span = rel[j] - rel[j - 1] if len(rel) > 1 else np.zeros_like(q)
    bad = (q < 0) | (q > rel[-1]) | ((span > 1.5 * step) & ~exact)
    out[bad] = np.nan
    return out


def align(rec_a: dict, rec_b: dict) -> dict:
    """Both recordings' ``gyro`` and ``accel`` at the same instants: the times of the one with
    the lower rate inside their common span, the other interpolated there (equal stamps give
    its samples exactly). ``rec_*``: dicts with ``log_time`` (int64 ns), ``gyro``, ``accel``.
    Returns ``t`` (ns), ``gyro_a``/``gyro_b``/``accel_a``/``accel_b`` (NaN where a gap is),
    ``grid`` ("A" or "B"), ``step_s`` and ``overlap_s``."""
    ta, tb = np.asarray(rec_a["log_time"], np.int64), np.asarray(rec_b["log_time"], np.int64)
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if hi <= lo:
        raise DegenerateInput("the recordings have no common time (A "
                              f"{_span(ta)}, B {_span(tb)}); give two recordings made at the same time, with "
                              "their clocks on one time base (ingest --start-time)")
    step_a, step_b = float(np.median(np.diff(ta))), float(np.median(np.diff(tb)))
    grid = "A" if step_a >= step_b else "B"
    t = ta if grid == "A" else tb
    t = t[(t >= lo) & (t <= hi)]
    out = {"t": t, "grid": grid, "step_s": max(step_a, step_b) / 1e9, "overlap_s": (hi - lo) / 1e9}
    for k in ("gyro", "accel"):
        xa, xb = np.asarray(rec_a[k], float), np.asarray(rec_b[k], float)
        out[f"{k}_a"] = xa[np.isin(ta, t)] if grid == "A" else _at(ta, xa, t)
        out[f"{k}_b"] = xb[np.isin(tb, t)] if grid == "B" else _at(tb, xb, t)
    return out


def _span(t):
    return f"{t[0] / 1e9:.3f}-{t[-1] / 1e9:.3f} s"


def time_offset(t, gyro_a, gyro_b, step_s, max_lag_s=2.0) -> dict:
    """How much later B's rates follow A's (s; negative: earlier), from the peak of the
    cross-correlation of ``|omega|`` on the common grid, refined by a parabola through the peak;
    ``larger_than_a_sample`` when ``|offset|`` exceeds one grid step."""
    ma = np.linalg.norm(gyro_a, axis=1)
    mb = np.linalg.norm(gyro_b, axis=1)
    ok = np.isfinite(ma) & np.isfinite(mb)
    if ok.sum() < 10:
        return {"offset_s": None, "peak_correlation": None, "larger_than_a_sample": None}
    x = np.where(ok, ma - ma[ok].mean(), 0.0)
    y = np.where(ok, mb - mb[ok].mean(), 0.0)
    K = int(min(max_lag_s / step_s, len(x) // 4))
    lags = np.arange(-K, K + 1)
    c = np.array([np.dot(x[max(0, -k):len(x) - max(0, k)], y[max(0, k):len(y) - max(0, -k)]) for k in range(-K, K + 1)])
    norm = np.sqrt(np.dot(x, x) * np.dot(y, y)) or 1.0
    i = int(np.argmax(c))
    frac = 0.0
    if 0 < i < len(c) - 1:
        den = c[i - 1] - 2 * c[i] + c[i + 1]
        frac = 0.5 * (c[i - 1] - c[i + 1]) / den if den != 0 else 0.0
    off = (lags[i] + frac) * step_s
    return {"offset_s": float(off), "peak_correlation": float(c[i] / norm),
            "larger_than_a_sample": bool(abs(off) > step_s), "step_s": float(step_s)}


def columns_fix(device: dict, negate: dict) -> str | None:
    """The whole ``--columns`` option that ingests the recording again with the /imu axes in
    ``negate`` (``{"accel": ["y"], "gyro": ["x", "z"]}``) negated, from the column mapping (and
    its signs) and the mount the ``device`` metadata records, e.g.
    ``time=n_samples@samples,accel=acc_pa;-acc_ml;acc_si@m/s^2,gyro=-gyr_pa;gyr_ml;-gyr_si@deg/s``.
    None when the recording has no column mapping (not a CSV), or its mount is not a signed
    permutation of axes (a negated /imu axis is then no single negated column)."""
    cols = (device or {}).get("columns") or {}
    M = np.asarray(((device or {}).get("mount") or {}).get("matrix_sensor_to_flu") or np.eye(3), float)
    items = []
    if isinstance(cols.get("time"), dict):
        t = cols["time"]
        items.append(f"time={t['column']}" + (f"@{t['unit']}" if t.get("unit") else ""))
    for q in ("accel", "gyro", "mag"):
        names = [cols.get(f"{q}_{a}") for a in "xyz"]
        if not any(names):
            continue
        specs: list[dict] = [c for c in names if isinstance(c, dict) and c.get("column")]
        if len(specs) != 3:
            return None
        E = np.diag([-1.0 if a in (negate.get(q) or []) else 1.0 for a in "xyz"])
        S = M.T @ E @ M                    # on the columns: imu = M cols, so cols' = M^T E M cols
        if not np.allclose(S, np.diag(np.diag(S)), atol=1e-9):
            return None
        parts = [("-" if bool(c.get("negated")) != (s < 0) else "") + c["column"] for c, s in zip(specs, np.diag(S))]
        units = {c.get("unit") for c in specs}
        items.append(f"{q}=" + ";".join(parts) + (f"@{next(iter(units))}" if len(units) == 1 and None not in units
                                                  else ""))
    return ",".join(items) or None


def _fix_words(fix_side: dict) -> str:
    parts = []
    if fix_side.get("negate_accel"):
        parts.append("accelerometer " + ", ".join(fix_side["negate_accel"]))
    if fix_side.get("negate_gyro"):
        parts.append("gyroscope " + ", ".join(fix_side["negate_gyro"]))
    return " and ".join(parts) or "nothing"


def pair_recordings(ra: dict, rb: dict, *, params: PairParams = PairParams(), where=""):
    """:func:`align`, :func:`time_offset` (B's times shifted by it when ``params.align_time``)
    and :func:`fit_pair_rotation` of two recordings (dicts with ``log_time``, ``gyro``,
    ``accel``). Returns ``(aligned, offset, fit)``."""
    al = align(ra, rb)
    lag = time_offset(al["t"], al["gyro_a"], al["gyro_b"], al["step_s"], params.max_lag_s)
    lag["applied"] = False
    if params.align_time and lag["offset_s"] and lag["peak_correlation"] > 0.5 \
            and abs(lag["offset_s"]) > 0.1 * al["step_s"]:
        # B's clock shifted by the offset found, so the fit compares one instant in both
        rb_shifted = dict(rb, log_time=np.asarray(rb["log_time"], np.int64) - int(round(lag["offset_s"] * 1e9)))
        al = align(ra, rb_shifted)
        lag["applied"] = True
    fs = 1.0 / al["step_s"]
    res = fit_pair_rotation(al["gyro_a"], al["gyro_b"], al["accel_a"], al["accel_b"], params=params, fs=fs,
                            where=where)
    if lag["larger_than_a_sample"]:
        done = ("B's times were shifted by it for the fit (--no-align-time: the stamps as they are)" if lag["applied"]
                else "the fit used the time stamps as they are")
        start = (rb.get("device") or {}).get("start_time_ns")
        shift_ns = int(round(lag["offset_s"] * 1e9))
        clock = (f"--start-time {int(start) - shift_ns}" if isinstance(start, (int, float)) else
                 f"--start-time moved by {-lag['offset_s']:+.3f} s")
        msg = (f"B's rates {'lag' if lag['offset_s'] > 0 else 'lead'} A's by {abs(lag['offset_s']):.3f} s (|omega| "
               f"cross-correlation {lag['peak_correlation']:.2f}), more than a sample ({al['step_s']:.3f} s): {done}; "
               f"to put both on one clock, ingest B again with {clock}")
        res["notes"].append(msg)
        warnings.warn(f"{where}{msg}", HeadmonWarning, stacklevel=2)
    return al, lag, res


@dataclass(frozen=True)
class PairResult(RecordResult):
    """What :func:`pair_files` found, typed: the figures of the ``headmon-pair`` JSON document
    (pair.json) as fields; :meth:`as_dict` is that document, every key, as written."""

    a: str                       # recording A
    b: str                       # recording B
    device_a: str | None         # their device ids (their device metadata)
    device_b: str | None
    common: dict                 # overlap_s, samples, grid ("A"/"B"), rate_hz, interpolated (the other)
    time_offset: dict            # :func:`time_offset`, plus ``applied`` (B's times shifted by it for the fit)
    verdict: str                 # same frame, rotated, mirrored, inconsistent, no fit
    rotation: dict               # :func:`rotation_summary` of the chosen relation (omega_B = R omega_A)
    # a figure is None where it was not finite (the document writes NaN and infinity as null;
    # not expected of >= 20 finite turning samples, but the document's type allows it)
    residual_dps: float | None   # rate residual (RMS) of the chosen relation
    rate_rms_dps: float | None
    residual_share: float | None   # residual_dps / rate_rms_dps
    bias_difference_dps: list    # mean(omega_B) - R mean(omega_A)
    correlation_before: list     # per axis, over the samples used
    correlation_after: list
    samples_used: int            # samples with rotation
    seconds_used: float | None
    weakest_rate_spread_dps: float | None
    proper: dict                 # the best rotation: rotation, residual_dps, residual_share
    reflection: dict             # the best reflection: matrix, residual_dps, residual_share
    fix: dict | None             # per side ("B", "A"): the axes to negate, words, --columns; None unless a mirror
    notes: list                  # the warnings given
    params: dict                 # every PairParams field
    accel: dict | None           # the accelerometer check (None: a recording without accelerometers)
    record: dict = field(repr=False, compare=False, default_factory=dict)   # the document, every key


def pair_files(a, b, dst=None, *, params: PairParams = PairParams()) -> PairResult:
    """Compare two recordings of one head (``/imu`` of two stage files) over their common time:
    :func:`align`, :func:`time_offset`, :func:`fit_pair_rotation`, and each sensor's fix as
    ``--columns`` items where its ``device`` metadata records the column mapping. Writes the
    ``headmon-pair`` document to ``dst`` (JSON) when given and returns it as a :class:`PairResult`."""
    from headmon.calibrate.files import read_imu, save_json

    recs = []
    for p in (a, b):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", HeadmonWarning)   # gaps: align() never interpolates across them
            recs.append(read_imu(p))
    ra, rb = recs
    al, lag, res = pair_recordings(ra, rb, params=params, where=f"{a} + {b}: ")
    for name, r in (("A", ra), ("B", rb)):
        f = (res["fix"] or {}).get(name)
        if f:
            f["columns"] = columns_fix(r["device"], {"accel": f["negate_accel"], "gyro": f["negate_gyro"]})
            f["words"] = _fix_words(f)
    out = {"format": "headmon-pair", "version": 1, "a": str(a), "b": str(b),
           "device_a": ra["device"].get("device_id"), "device_b": rb["device"].get("device_id"),
           "common": {"overlap_s": al["overlap_s"], "samples": int(len(al["t"])), "grid": al["grid"],
                      "rate_hz": 1.0 / al["step_s"], "interpolated": "B" if al["grid"] == "A" else "A"},
           "time_offset": lag, **res}
    if dst is not None:
        save_json(out, dst)
    return PairResult.from_record(jsonable(out))   # the document as written: NaN (a still axis) is None
