"""The predictions file a run folder holds: RUN/predictions.jsonl (schemas/predictions.schema.json).

JSON Lines, a header then one line per predicted image, boxes in the manifest's box convention (continuous pixel
x1, y1, x2, y2 of the ORIGINAL image, before any letterbox/resize), ``cls`` an index into ``classes``::

    {"kind": "dsops.predictions", "schema_version": 1, "manifest_version": "<12+ hex>", "classes": ["drone"],
     "model": "adg-yolo-s", "split": "val", "conf_threshold": 0.001}
    {"key": "dronenet:images/0001.jpg", "boxes": [{"cls": 0, "xyxy": [10.5, 20, 64, 80.25], "conf": 0.91}]}
    {"key": "dronenet:images/0002.jpg", "boxes": []}

Write one line per image the run predicted, an empty ``boxes`` list included (an image with no line is "not
predicted", not "nothing found"). In memory the predictions are what ``dsops.evaluate`` scores: sample key ->
``dsops.inference.Detections`` (original pixels). Training/evaluation writes them with :func:`write_predictions`;
`dsops view --predictions RUN` reads them with :func:`read_predictions`.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from dsops.core.errors import DataError
from dsops.core.io import atomic_open
from dsops.inference import Detections

KIND = "dsops.predictions"
SCHEMA_VERSION = 1
FILE_NAME = "predictions.jsonl"


@dataclass
class Predictions:
    path: Path
    classes: list[str]
    by_key: dict[str, Detections]
    header: dict = field(default_factory=dict)


def predictions_path(run: str | os.PathLike) -> Path:
    """A run folder (its predictions.jsonl) or the file itself."""
    run = Path(run)
    return run / FILE_NAME if run.is_dir() else run


def write_predictions(path: str | os.PathLike, by_key: Mapping[str, Detections], *, classes: list[str],
                      manifest_version: str, **header) -> Path:
    """Atomically write ``{sample key: Detections}``; extra header keys (model, split, conf_threshold...) are kept."""
    path = Path(path)
    head = {"kind": KIND, "schema_version": SCHEMA_VERSION, "manifest_version": manifest_version,
            "classes": list(classes), **header}
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(json.dumps(head, ensure_ascii=False) + "\n")
        for key, dets in by_key.items():
            boxes = [{"cls": int(c), "xyxy": [round(float(v), 4) for v in xyxy],
                      "conf": round(float(p), 6)}
                     for xyxy, p, c in zip(dets.xyxy, dets.conf, dets.cls)]
            f.write(json.dumps({"key": key, "boxes": boxes}, ensure_ascii=False) + "\n")
    return path


def read_predictions(run: str | os.PathLike) -> Predictions:
    from dsops.core.schema import load_schema

    path = predictions_path(run)
    if not path.is_file():
        raise DataError("predictions file not found", file=str(path),
                        fix=f"pass a run folder that holds {FILE_NAME} (written by training/evaluation)")
    import jsonschema

    schema = load_schema("predictions")
    header_v = jsonschema.Draft202012Validator({**schema["$defs"]["header"], "$defs": schema["$defs"]})
    line_v = jsonschema.Draft202012Validator({**schema["$defs"]["line"], "$defs": schema["$defs"]})
    by_key: dict[str, Detections] = {}
    header = None
    with open(path, encoding="utf-8") as f:
        for lineno, text in enumerate(f, 1):
            if not text.strip():
                continue
            try:
                obj = json.loads(text)
            except json.JSONDecodeError as e:
                raise DataError(f"not JSON: {e.msg}", file=str(path), line=lineno) from None
            validator = line_v if header is not None else header_v
            err = next(iter(validator.iter_errors(obj)), None)
            if err is not None:
                where = ".".join(str(p) for p in err.absolute_path) or "(line)"
                raise DataError(f"{where}: {err.message}", file=str(path), line=lineno,
                                fix="see schemas/predictions.schema.json")
            if header is None:
                header = obj
                continue
            if obj["key"] in by_key:
                raise DataError(f"sample key {obj['key']!r} appears twice", file=str(path), line=lineno,
                                fix="write one line per image")
            boxes = obj["boxes"]
            bad = next((b["cls"] for b in boxes if b["cls"] >= len(header["classes"])), None)
            if bad is not None:
                raise DataError(f"class index {bad} is outside classes {header['classes']}", file=str(path),
                                line=lineno, fix="write cls as an index into the header's classes")
            by_key[obj["key"]] = Detections(np.array([b["xyxy"] for b in boxes], np.float32).reshape(-1, 4),
                                            np.array([b["conf"] for b in boxes], np.float32),
                                            np.array([b["cls"] for b in boxes], np.int64))
    if header is None:
        raise DataError("predictions file is empty", file=str(path), line=1)
    return Predictions(path, list(header["classes"]), by_key, header)
