"""The lock file WORKDIR/NAME.lock: per stage, what it ran with (params, code, inputs) and what it wrote."""
from __future__ import annotations

import json
from pathlib import Path

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json
from dsops.core.schema import validate

KIND = "dsops.lock"
SCHEMA_VERSION = 1


def empty_lock(name: str, pipeline_file: Path) -> dict:
    return {"kind": KIND, "schema_version": SCHEMA_VERSION, "name": name, "pipeline": str(pipeline_file), "stages": {}}


def read_lock(path: Path, name: str, pipeline_file: Path) -> dict:
    """The lock at ``path``, or an empty one if there is none yet."""
    if not path.is_file():
        return empty_lock(name, pipeline_file)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DataError(f"lock file is not JSON: {e}", file=str(path),
                        fix="delete it; the next `dsops run` reruns every stage and writes a new one") from None
    if isinstance(doc, dict) and doc.get("kind") == KIND and doc.get("schema_version") != SCHEMA_VERSION:
        raise DataError(f"lock schema version {doc.get('schema_version')} is not {SCHEMA_VERSION}", file=str(path),
                        fix="delete it (every stage reruns), or use the dsops version that wrote it")
    validate(doc, "lock", file=path)
    return doc


def write_lock(path: Path, lock: dict, stage_names: list[str]) -> None:
    """Write atomically, keeping only stages the pipeline still has, in run order (and ``interrupted`` only
    while a stage's attempt is unfinished)."""
    doc = {k: v for k, v in lock.items() if k != "interrupted"}
    doc["stages"] = {n: lock["stages"][n] for n in stage_names if n in lock["stages"]}
    interrupted = {n: lock["interrupted"][n] for n in stage_names if n in lock.get("interrupted", {})}
    if interrupted:
        doc["interrupted"] = interrupted
    atomic_write_json(path, doc)
