"""Labelled recordings from the simulator (``headmon.simulate``'s ``activities`` scenario).

Two paths to the features' inputs:

- ``source="truth"``: the simulator's true gravity-free ENU acceleration, body angular rate
  and orientation (exact; for unit tests and for separating classifier errors from
  orientation errors);
- ``source="pipeline"``: what a user's files go through: the device's int16 counts ->
  nominal SI (:func:`headmon.device.counts_to_si`) -> :func:`headmon.fuse.fuse` (FIR,
  orientation, gravity removal) -> features. No calibration step: the simulated device's
  scale, misalignment and bias errors stay in, as in an uncalibrated recording.
"""
from __future__ import annotations

import numpy as np


def turn_spans_ns(sess, pad_s=1.0):
    """``(start_ns, end_ns)`` of every turn within the session's walking and running bouts
    (``truth_meta["bouts"][i]["turns"]``), widened by ``pad_s`` either side (the steps slow
    down before a turn and the head turns ahead of the body)."""
    t0 = int(sess.start_time_ns)
    spans = []
    for b in sess.truth_meta.get("bouts", []):
        for tn in b.get("turns", ()):
            spans.append((t0 + int(round((tn["t_start_s"] - pad_s) * 1e9)),
                          t0 + int(round((tn["t_start_s"] + tn["duration_s"] + pad_s) * 1e9))))
    return spans


def simulated_session(seed=1, subjects=8, activities=None, source="truth", fuse_params=None, **sim_kw):
    """One simulated ``activities`` session as a labelled recording dict (see
    :func:`headmon.classify.train.build_dataset`); labels and subjects per sample."""
    from headmon.simulate import simulate

    kw = dict(sim_kw)
    if activities is not None:
        kw["activities"] = list(activities)
    sess = simulate("activities", seed=seed, subjects=subjects, **kw)
    tr = sess.truth
    t = np.asarray(sess.t_ns, dtype=np.int64)
    rec = {"t_ns": t, "label": np.asarray(tr["label"]).astype(str), "subject": np.asarray(tr["subject"]).astype(str),
           "session": f"sim-activities-seed{seed}", "turns_ns": turn_spans_ns(sess)}
    if source == "truth":
        rec.update(accel_world=tr["accel_world"], gyro=tr["gyro"], quat=tr["quat"])
        return rec
    if source != "pipeline":
        raise ValueError(f"source must be 'truth' or 'pipeline', not {source!r}")
    from headmon.device import counts_to_si
    from headmon.fuse import FuseParams, fuse

    accel, gyro, mag = counts_to_si(sess.raw, sess.descriptor)
    fz = fuse(t, gyro, accel, mag, sample_index=sess.sample_index, params=fuse_params or FuseParams())
    tf = np.asarray(fz.log_time, dtype=np.int64)
    i = np.clip(np.searchsorted(t, tf), 0, t.size - 1)
    ok = np.all(np.isfinite(fz.accel_world), axis=1)
    rec.update(t_ns=tf[ok], accel_world=fz.accel_world[ok], gyro=np.asarray(fz.imu_filtered["gyro"])[ok],
               quat=fz.orientation[ok], label=rec["label"][i][ok], subject=rec["subject"][i][ok])
    return rec
