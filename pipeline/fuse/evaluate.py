"""Orientation accuracy as the BROAD benchmark scores it (Laidig et al., Data 6(7):72, 2021).

BROAD's evaluation code (github.com/dlaidig/broad, example_code/broad_utils.py,
``calculateRMSE``) forms the error quaternion in the world frame, ``e = q_imu * q_opt^-1``,
and takes per sample the total error ``2 acos(|e_w|)``, the heading error
``2 atan(|e_z / e_w|)`` and the inclination error ``2 acos(sqrt(e_w^2 + e_z^2))``; each RMSE
is ``sqrt(nanmean(err^2))`` over the samples of the ``movement`` mask (NaN where the optical
markers were lost), in degrees. ``headmon.quat.heading_inclination_error`` computes the same
three angles (checked against an independent transcription in the tests).

6-axis estimates have an arbitrary heading; one constant heading offset (the circular mean
over the movement samples of the heading angle of ``e``) is removed before scoring, as
PROVENANCE.md describes (this reproduces its vqf 6-axis figures).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from headmon import quat as Q
from headmon.errors import InputError


def load_broad(path):
    """One BROAD trial (.mat): dict with gyr, acc, mag (N, 3), opt_quat (N, 4), movement (N,) bool, rate_hz."""
    import scipy.io

    path = Path(path)
    try:
        d = scipy.io.loadmat(path)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a BROAD .mat trial ({e})") from None
    return {
        "name": path.stem,
        "gyr": np.ascontiguousarray(d["imu_gyr"], dtype=float),
        "acc": np.ascontiguousarray(d["imu_acc"], dtype=float),
        "mag": np.ascontiguousarray(d["imu_mag"], dtype=float),
        "opt_quat": np.asarray(d["opt_quat"], dtype=float),
        "movement": np.asarray(d["movement"]).squeeze().astype(bool),
        "rate_hz": float(np.squeeze(d["sampling_rate"])),
    }


def heading_offset(q_est, q_true, mask=None):
    """Constant heading offset (rad) of ``q_est`` relative to ``q_true``: circular mean over ``mask``."""
    e = Q.mul(Q.normalize(q_est), Q.conj(Q.normalize(q_true)))
    ang = 2 * np.arctan2(e[..., 3], e[..., 0])
    ok = np.isfinite(ang) if mask is None else (np.asarray(mask, bool) & np.isfinite(ang))
    return float(np.arctan2(np.mean(np.sin(ang[ok])), np.mean(np.cos(ang[ok]))))


def remove_heading_offset(q_est, q_true, mask=None):
    """``q_est`` rotated about world z so that its mean heading matches ``q_true``'s."""
    off = heading_offset(q_est, q_true, mask)
    return Q.mul(Q.from_axis_angle(np.array([0.0, 0.0, 1.0]), -off), q_est)


def broad_rmse(q_est, q_true, movement, six_axis=False):
    """Total, heading and inclination RMSE in degrees over ``movement`` (BROAD's ``calculateRMSE``)."""
    movement = np.asarray(movement, bool)
    if six_axis:
        q_est = remove_heading_offset(q_est, q_true, movement)
    tot, head, incl = Q.heading_inclination_error(q_est, q_true)

    def rmse(x):
        return float(np.rad2deg(np.sqrt(np.nanmean(x[movement] ** 2))))

    return {"total_rmse_deg": rmse(tot), "heading_rmse_deg": rmse(head), "inclination_rmse_deg": rmse(incl)}
