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


def test_atomic_write_gives_new_files_the_umask_mode_and_keeps_a_replaced_files_mode(tmp_path):
    import os
    import stat

    from dsops.core.io import atomic_write_text

    old = os.umask(0o027)
    try:
        new = tmp_path / "manifest.json"
        atomic_write_text(new, "{}")
        assert stat.S_IMODE(new.stat().st_mode) == 0o640          # what open(..., "w") gives under umask 027
        kept = tmp_path / "card.md"
        kept.write_text("old")
        kept.chmod(0o664)
        atomic_write_text(kept, "new")
        assert stat.S_IMODE(kept.stat().st_mode) == 0o664 and kept.read_text() == "new"
    finally:
        os.umask(old)
