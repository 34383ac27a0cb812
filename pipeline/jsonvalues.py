"""Plain JSON values from the numbers our stages compute.

Every stage writes JSON sidecars and MCAP metadata (calibration files, fuse and laps
summaries, simulator truth, live session summaries). Python's ``json`` module writes NaN
and infinity as bare ``NaN``/``Infinity``, which is not JSON and breaks ``jq`` and
JavaScript readers, and it refuses numpy scalars and arrays. This one function is what
all of them use, so a summary means the same thing whichever stage wrote it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def jsonable(x):
    """``x`` with numpy arrays/scalars made plain and non-finite floats made ``None``.

    Dict keys become strings; tuples become lists. Anything else is returned as it is.
    """
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, np.generic):
        return jsonable(x.item())
    return x


def read_json(path, what: str = "JSON file", hint: str = ""):
    """The JSON value in the file ``path``; an :class:`InputError` that names the file otherwise.

    ``what`` names the file in the messages ("noise file"); ``hint`` is appended to them
    to say how to make a good one ("; write it with `headmon calibrate noise`").
    """
    from headmon.errors import InputError

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, not a {what}{hint}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file, so not a {what}{hint}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not JSON (line {e.lineno}: {e.msg}), so not a {what}{hint}") from None
