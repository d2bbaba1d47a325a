"""The pre-labelling sidecar: what `dsops prelabel` wrote, per annotation file and box (schemas/prelabel.schema.json).

It sits beside the annotation files as ``.dsops-prelabel.json`` (hidden, so LabelImg and the format readers never
take it for an annotation: LabelImg's CreateML files end in .json too). Keys of ``files`` are annotation file paths
relative to the sidecar's folder. Per file: the image's sha256 (a re-ingest of a changed image does not trust the
record), the sha256 of the bytes written (a file whose bytes changed was saved by a person: reviewed) and per box
the label and integer corners as written, the model's own float corners, its score and the model's id (a key of
``models``). Running `dsops prelabel` again on the same folder adds to the record; older entries stay.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json

SIDECAR_NAME = ".dsops-prelabel.json"
KIND = "dsops.prelabel"
SCHEMA_VERSION = 1


def empty() -> dict:
    return {"kind": KIND, "schema_version": SCHEMA_VERSION, "models": {}, "files": {}}


def load(path: str | os.PathLike) -> dict:
    from dsops.core.schema import validate

    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as e:
        raise DataError(f"the pre-labelling sidecar is not valid JSON: {e.msg}", file=str(path), line=e.lineno,
                        fix="restore it from version control, or delete it (every box then reads as human)") from None
    validate(doc, "prelabel", file=path)
    return doc


def load_or_empty(path: str | os.PathLike) -> dict:
    return load(path) if Path(path).is_file() else empty()


def write(path: str | os.PathLike, doc: dict) -> None:
    from dsops.core.schema import validate

    validate(doc, "prelabel", file=path)
    atomic_write_json(path, doc)


def find(folders) -> Path | None:
    """The first sidecar in ``folders`` (annotation folder first, then the image folder)."""
    for folder in dict.fromkeys(Path(f) for f in folders if f is not None):
        cand = (folder if folder.is_dir() else folder.parent) / SIDECAR_NAME
        if cand.is_file():
            return cand
    return None
