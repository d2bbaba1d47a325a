"""Validation findings: one stable code per kind of problem, with severity, location, message and fix."""
from __future__ import annotations

import enum
from dataclasses import asdict, dataclass


class Severity(str, enum.Enum):
    INFO = "info"        # counted, nothing changed (e.g. a background image)
    WARNING = "warning"  # kept, possibly repaired (e.g. a box clipped to the image)
    ERROR = "error"      # the affected image is quarantined, or the box dropped


@dataclass(frozen=True)
class Finding:
    code: str                 # stable, e.g. "box-outside-image"; documented in dsops/core/codes.py
    severity: Severity
    file: str                 # path relative to the source root where possible
    message: str
    fix: str = ""
    line: int | None = None   # 1-based line for text formats
    element: str | None = None  # e.g. "object[2]/bndbox" for XML, "[3].annotations[0]" for JSON
    image: str | None = None  # image the finding affects, relative to the source root

    def to_dict(self) -> dict:
        d = asdict(self)
        d["severity"] = self.severity.value
        return {k: v for k, v in d.items() if v is not None and v != ""}

    @classmethod
    def from_dict(cls, d: dict) -> "Finding":
        return cls(**{**d, "severity": Severity(d["severity"])})

    def __str__(self) -> str:
        where = self.file + (f":{self.line}" if self.line else "") + (f" [{self.element}]" if self.element else "")
        return f"{self.severity.value}: {where}: {self.code}: {self.message}" + (f" (fix: {self.fix})" if self.fix else "")
