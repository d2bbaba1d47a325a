"""The ingest config file (schemas/ingest.schema.json): sources, class map and options in one YAML."""
from __future__ import annotations

import os
from pathlib import Path

from dsops.ingest.classmap import ClassMap
from dsops.ingest.ingest import IngestConfig, SourceSpec

OPTION_KEYS = ("decode", "hair_fraction", "hair_px", "workers", "follow_links")


def from_dict(d: dict, *, base: Path | None = None) -> IngestConfig:
    """Relative paths in ``d`` are taken relative to ``base`` (the config file's folder)."""
    def path(p):
        return None if p is None else str(Path(p) if Path(p).is_absolute() or base is None else base / p)

    specs = [SourceSpec(path(s["path"]), s.get("format", "auto"), s.get("subset"), path(s.get("images")),
                        path(s.get("classes")), path(s.get("labels")), s.get("name"), s.get("split"))
             for s in d["sources"]]
    cm = d.get("class_map")
    class_map = ClassMap.load(path(cm)) if isinstance(cm, str) else ClassMap.from_dict(cm) if cm else None
    opts = {k: d[k] for k in OPTION_KEYS if k in d}
    return IngestConfig(d.get("name") or "dataset", specs, class_map, **opts)


def load(path: str | os.PathLike) -> IngestConfig:
    from dsops.core.schema import load_config

    path = Path(path)
    return from_dict(load_config(path, "ingest"), base=path.parent)
