"""The one JSON helper every stage's sidecars and metadata go through."""

import json

import numpy as np
import pytest

from headmon.errors import InputError
from headmon.jsonvalues import jsonable, read_json


def test_numpy_and_non_finite_values_become_strict_json():
    value = {1: np.float32(2.5), "arr": np.array([[1.0, np.nan], [np.inf, -2.0]]), "flag": np.bool_(True),
             "tuple": (np.int16(3), float("-inf")), "nested": [{"x": np.uint64(2**40)}]}
    out = jsonable(value)
    text = json.dumps(out, allow_nan=False)  # raises on NaN/inf or numpy types
    assert json.loads(text) == {"1": 2.5, "arr": [[1.0, None], [None, -2.0]], "flag": True,
                                "tuple": [3, None], "nested": [{"x": 2**40}]}
    assert type(out["nested"][0]["x"]) is int and type(out["flag"]) is bool


def test_read_json_names_the_file_and_what_it_should_be(tmp_path):
    good = tmp_path / "noise.json"
    good.write_text('{"gyro_noise_var": [1e-6, 1e-6, 1e-6]}')
    assert read_json(good, "noise file")["gyro_noise_var"][0] == 1e-6

    with pytest.raises(InputError, match=r"missing\.json: no such noise file"):
        read_json(tmp_path / "missing.json", "noise file")
    bad = tmp_path / "bad.json"
    bad.write_text('{"a": 1,\n "b": }')
    with pytest.raises(InputError, match=r"bad\.json: not JSON \(line 2: .*\), so not a noise file; run it"):
        read_json(bad, "noise file", hint="; run it")
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="not a text file"):
        read_json(binary, "noise file")
    with pytest.raises(InputError, match="is a directory"):
        read_json(tmp_path, "noise file")
