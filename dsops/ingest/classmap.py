"""The class map applied on ingest: drop, then rename, then merge source class names; optionally fix the final
class list and its order.

    # classmap.yaml (schemas/class-map.schema.json)
    rename: {Drone: drone}                      # old name -> new name
    merge: {drone: [drone1, drone2, drone3]}    # target <- several names
    drop: [bird]                                 # boxes of these names are removed (counted, reason class-dropped)
    classes: [drone]                             # final ids in this order; any other name is class-unknown
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

from dsops.core.errors import UsageError

DROP = object()  # sentinel: the box is dropped by the map


@dataclass
class ClassMap:
    rename: dict[str, str] = field(default_factory=dict)
    merge: dict[str, list[str]] = field(default_factory=dict)
    drop: list[str] = field(default_factory=list)
    classes: list[str] | None = None

    def __post_init__(self):
        self._merged = {src: dst for dst, srcs in self.merge.items() for src in srcs}
        clash = set(self.drop) & (set(self.rename) | set(self._merged))
        if clash:
            raise UsageError(f"class map both drops and maps {sorted(clash)}", fix="list each name in one place")
        both = set(self.rename) & set(self._merged)
        if both:
            raise UsageError(f"class map renames and merges {sorted(both)}", fix="list each name in one place")
        if self.classes is not None and len(set(self.classes)) != len(self.classes):
            raise UsageError("class map `classes` lists a name twice", fix="give each class once")

    def apply(self, name: str):
        """The mapped name, or DROP."""
        if name in self.drop:
            return DROP
        name = self.rename.get(name, name)
        return self._merged.get(name, name)

    def to_dict(self) -> dict:
        d: dict = {"rename": dict(self.rename), "merge": {k: list(v) for k, v in self.merge.items()},
                   "drop": list(self.drop)}
        if self.classes is not None:
            d["classes"] = list(self.classes)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ClassMap":
        return cls(dict(d.get("rename") or {}), {k: list(v) for k, v in (d.get("merge") or {}).items()},
                   list(d.get("drop") or []), list(d["classes"]) if d.get("classes") is not None else None)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ClassMap":
        from dsops.core.schema import load_config

        return cls.from_dict(load_config(path, "class-map") or {})
