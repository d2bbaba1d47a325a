"""Read a JSON file dsops emitted and check it against its schema; errors name the file, line and fix."""
from __future__ import annotations

import json
import os
from pathlib import Path

from dsops.core.errors import DataError
from dsops.core.schema import validate


def read_json(path: str | os.PathLike, schema: str, *, missing_fix: str):
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError("file not found", file=str(path), fix=missing_fix) from None
    except json.JSONDecodeError as e:
        raise DataError(f"not JSON: {e.msg}", file=str(path), line=e.lineno) from None
    validate(doc, schema, file=path)
    return doc
