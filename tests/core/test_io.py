"""dsops.core.io: strict JSON of report values."""
from __future__ import annotations

import json
import math

import numpy as np

from dsops.core.io import jsonable


def test_jsonable_writes_nan_as_null_and_numpy_scalars_as_numbers():
    x = {"a": float("nan"), "b": (np.float32(0.5), np.int64(3)), "c": [np.float64("nan"), "s", None, 2]}
    out = jsonable(x)
    assert out == {"a": None, "b": [0.5, 3], "c": [None, "s", None, 2]}
    assert type(out["b"][1]) is int and not any(isinstance(v, float) and math.isnan(v) for v in out["c"])
    json.dumps(out, allow_nan=False)   # strict JSON
