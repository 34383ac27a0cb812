"""A stage file's sample rate, worked out in one place: from its metadata when a stage wrote
it down, else from the time stamps (``stats``, ``calibrate``, ``fuse`` and ``study`` ask here)."""
from __future__ import annotations

import numpy as np

from headmon.errors import DegenerateInput

# where a rate is written down: the record, then its keys, in order of trust
RATE_KEYS = (("fusion", ("rate_hz",)), ("device", ("sample_rate_hz", "rate_hz", "sampling_rate_hz")))


def rate_from_metadata(meta, records=("fusion", "device")) -> float | None:
    """The first positive rate in ``meta``'s ``records`` (``fusion`` written by fuse, then
    ``device`` by ingest), or None when none is written down."""
    for rec, keys in RATE_KEYS:
        d = meta.get(rec) if rec in records and isinstance(meta, dict) else None
        if isinstance(d, dict):
            for k in keys:
                v = d.get(k)
                if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
                    return float(v)
    return None


def estimate_rate_hz(t_ns, sample_index=None) -> float:
    """Sample rate from time stamps: 1 / median interval between consecutive samples.

    Where the device sample index is known, intervals are divided by the index steps so
    that drops do not bias the estimate.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if len(t) < 2:
        raise DegenerateInput("cannot tell the sample rate from fewer than two samples: pass rate_hz (--rate-hz)")
    dt = np.diff(t).astype(float)
    if sample_index is not None:
        di = np.diff(np.asarray(sample_index, dtype=np.int64)).astype(float)
        ok = (di > 0) & (dt > 0)
        if ok.any():
            return float(1e9 / np.median(dt[ok] / di[ok]))
    ok = dt > 0
    if not ok.any():
        raise DegenerateInput("time stamps do not increase: pass rate_hz (--rate-hz)")
    return float(1e9 / np.median(dt[ok]))


def sample_rate_hz(meta, t_ns=None, sample_index=None, records=("fusion", "device")) -> float | None:
    """:func:`rate_from_metadata`, else :func:`estimate_rate_hz` of ``t_ns`` when given."""
    r = rate_from_metadata(meta, records)
    if r is None and t_ns is not None:
        r = estimate_rate_hz(t_ns, sample_index)
    return r
