"""Formatting helpers: numbers, durations, times and nested JSON, always the same text."""
from __future__ import annotations

import datetime as _dt
import math

import numpy as np


def num(v, digits=4) -> str:
    """A number with ``digits`` significant digits (ints stay ints); '' for None, 'nan' for NaN."""
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    if abs(x) >= 10 ** digits or abs(x) < 10 ** -(digits - 1):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}" if abs(x) >= 1 else f"{x:.{digits - 1}f}".rstrip("0").rstrip(".")


def fixed(v, decimals=2) -> str:
    if v is None:
        return ""
    x = float(v)
    return "nan" if math.isnan(x) else f"{x:.{decimals}f}"


def duration(seconds) -> str:
    """'1 h 02 min 03.5 s' style."""
    s = float(seconds)
    if s < 60:
        return f"{s:.2f} s"
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    if h >= 1:
        return f"{int(h)} h {int(m):02d} min {sec:04.1f} s"
    return f"{int(m)} min {sec:04.1f} s"


def utc(t_ns) -> str:
    """ISO-8601 UTC of a data time stamp (ns since the epoch)."""
    t = _dt.datetime.fromtimestamp(int(t_ns) // 1_000_000_000, _dt.timezone.utc)
    ms = (int(t_ns) % 1_000_000_000) // 1_000_000
    return t.strftime("%Y-%m-%d %H:%M:%S") + f".{ms:03d} UTC"


def value_text(v, max_items=6) -> str:
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {value_text(x, max_items)}" for k, x in list(v.items())[:max_items]) + \
            (", …" if len(v) > max_items else "") + "}"
    if isinstance(v, (list, tuple, np.ndarray)):
        arr = list(np.asarray(v, dtype=object).reshape(-1)) if not isinstance(v, (list, tuple)) else list(v)
        if arr and all(isinstance(x, (int, float, np.number)) and not isinstance(x, bool) for x in arr):
            if len(arr) <= max_items:
                return "[" + ", ".join(num(x) for x in arr) + "]"
            a = np.asarray(arr, float)
            return f"{len(arr)} values, mean {num(np.nanmean(a))}, max |x| {num(np.nanmax(np.abs(a)))}"
        if any(isinstance(x, (list, tuple)) for x in arr):
            return "[" + ", ".join(value_text(x, max_items) for x in arr[:max_items]) + (", …]" if len(arr) > max_items
                                                                                         else "]")
        return "[" + ", ".join(str(x) for x in arr[:max_items]) + (", …]" if len(arr) > max_items else "]")
    return num(v) if isinstance(v, (int, float, np.number, bool)) else str(v)


def flatten(d, prefix="", depth=3):
    """Rows (key path, value text) of a nested dict, nested dicts expanded ``depth`` levels."""
    rows = []
    for k, v in (d or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and depth > 0 and v:
            rows += flatten(v, key + ".", depth - 1)
        else:
            rows.append([key, value_text(v)])
    return rows
