"""Annotation formats, one module each (``NAME``, ``detect(path)``, ``read(layout, report)``, ``write(manifest,
out_dir, ...)``), and the registry ingest and ``dsops convert`` look them up in. ``prelabel_sidecar`` is the record
`dsops prelabel` keeps beside LabelImg files, not an annotation format (it is not in the registry)."""
from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType

from dsops.core.errors import UsageError

# Detection order matters: a data.yaml or list file is more specific than a folder of .txt files.
NAMES = ("ultralytics", "darknet", "coco", "createml", "voc", "yolo")
WRITERS = ("ultralytics", "voc", "yolo", "createml", "coco")


def get(name: str) -> ModuleType:
    if name not in NAMES:
        import difflib

        near = difflib.get_close_matches(name, NAMES, n=1)
        raise UsageError(f"unknown format {name!r}",
                         fix=(f"did you mean {near[0]!r}? " if near else "") + f"known: {', '.join(NAMES)}")
    return importlib.import_module(f"dsops.formats.{name}")


def detect(path: Path) -> str:
    """The one format whose ``detect`` accepts ``path``; UsageError when none does."""
    path = Path(path)
    for name in NAMES:
        if get(name).detect(path):
            return name
    raise UsageError(f"cannot tell the annotation format of {path}",
                     fix=f"pass --format (one of {', '.join(NAMES)}), or point at the annotation folder/file")
