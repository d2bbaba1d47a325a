"""The validation report: every finding, every quarantined image and dropped box with its reason, and counts
that balance (images seen = accepted + quarantined; boxes seen = kept + dropped). schemas/validation-report."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from dsops.core.findings import Finding, Severity

KIND = "dsops.validation-report"
SCHEMA_VERSION = 1


@dataclass
class Quarantined:
    source: str
    image: str
    reasons: list[str]          # finding codes
    annotation: str | None = None

    def to_dict(self) -> dict:
        d = {"source": self.source, "image": self.image, "reasons": sorted(set(self.reasons))}
        if self.annotation:
            d["annotation"] = self.annotation
        return d


@dataclass
class DroppedBox:
    source: str
    file: str                   # the annotation file
    reason: str                 # finding code
    image: str | None = None
    line: int | None = None
    element: str | None = None
    label: str | None = None

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


@dataclass
class Report:
    name: str
    config: dict = field(default_factory=dict)
    findings: list[tuple[str, Finding]] = field(default_factory=list)   # (source name, finding)
    quarantined: list[Quarantined] = field(default_factory=list)
    dropped: list[DroppedBox] = field(default_factory=list)
    images_seen: int = 0
    images_accepted: int = 0
    background: int = 0
    boxes_seen: int = 0
    boxes_kept: int = 0
    boxes_clipped: int = 0
    annotation_files: int = 0
    orphan_annotations: int = 0
    duplicate_images: int = 0
    manifest_version: str | None = None
    elapsed_s: float | None = None
    by_source: dict[str, dict] = field(default_factory=dict)  # per-source tallies (see set_by_source)
    review: dict = field(default_factory=dict)  # pre-labelled files re-ingested (dsops.ingest.origins.apply)

    def set_by_source(self, sources, samples) -> None:
        """Per-source counts (one source per subset in the paper's setup), from the accepted samples and the
        quarantined images and dropped boxes already recorded."""
        for src in sources:
            acc = [s for s in samples if s.source == src.name]
            q = sum(1 for x in self.quarantined if x.source == src.name)
            self.by_source[src.name] = {
                "format": src.format, "subset": src.subset, "root": src.root,
                "images": {"seen": len(acc) + q, "accepted": len(acc), "quarantined": q},
                "boxes": {"kept": sum(len(s.boxes) for s in acc),
                          "dropped": sum(1 for d in self.dropped if d.source == src.name)}}

    @property
    def images_quarantined(self) -> int:
        return len(self.quarantined)

    @property
    def boxes_dropped(self) -> int:
        return len(self.dropped)

    @property
    def balanced(self) -> bool:
        return (self.images_seen == self.images_accepted + self.images_quarantined
                and self.boxes_seen == self.boxes_kept + self.boxes_dropped)

    def count(self, code: str) -> int:
        return sum(1 for _, f in self.findings if f.code == code)

    def by_code(self) -> dict[str, dict]:
        counts = Counter((f.code, f.severity.value) for _, f in self.findings)
        return {code: {"severity": sev, "count": n} for (code, sev), n in sorted(counts.items())}

    @property
    def errors(self) -> int:
        return sum(1 for _, f in self.findings if f.severity == Severity.ERROR)

    @property
    def warnings(self) -> int:
        return sum(1 for _, f in self.findings if f.severity == Severity.WARNING)

    def counts(self) -> dict:
        return {
            "images": {"seen": self.images_seen, "accepted": self.images_accepted,
                       "quarantined": self.images_quarantined, "background": self.background,
                       "duplicates": self.duplicate_images},
            "boxes": {"seen": self.boxes_seen, "kept": self.boxes_kept, "dropped": self.boxes_dropped,
                      "clipped": self.boxes_clipped,
                      "dropped_by_reason": dict(sorted(Counter(d.reason for d in self.dropped).items()))},
            "annotations": {"seen": self.annotation_files, "without_image": self.orphan_annotations},
            "findings": {"error": self.errors, "warning": self.warnings,
                         "info": len(self.findings) - self.errors - self.warnings},
        }

    def to_dict(self) -> dict:
        d = {"kind": KIND, "schema_version": SCHEMA_VERSION, "name": self.name, "balanced": self.balanced,
             "counts": self.counts(), "by_code": self.by_code(), "config": self.config,
             "quarantined": [q.to_dict() for q in self.quarantined],
             "dropped_boxes": [b.to_dict() for b in self.dropped],
             "findings": [{"source": src, **f.to_dict()} for src, f in self.findings]}
        if self.by_source:
            d["by_source"] = self.by_source
        if self.manifest_version:
            d["manifest_version"] = self.manifest_version
        if self.elapsed_s is not None:
            d["elapsed_s"] = round(self.elapsed_s, 3)
        if self.review:
            d["review"] = self.review
        return d

    def write(self, path) -> None:
        from dsops.core.io import atomic_write_json

        atomic_write_json(path, self.to_dict())

    def summary(self) -> str:
        c = self.counts()
        lines = [f"{self.name}: {c['images']['seen']} images seen = {c['images']['accepted']} accepted "
                 f"({c['images']['background']} background) + {c['images']['quarantined']} quarantined; "
                 f"{c['boxes']['seen']} boxes seen = {c['boxes']['kept']} kept ({c['boxes']['clipped']} clipped) "
                 f"+ {c['boxes']['dropped']} dropped"
                 + ("" if self.balanced else "  [REPORT DOES NOT BALANCE: a dsops bug, please report it]")]
        if self.review:
            from dsops.ingest.origins import summary_line

            lines.append("  " + summary_line(self.review["counts"]))
        for code, v in self.by_code().items():
            lines.append(f"  {v['severity']:<7} {code:<26} {v['count']}")
        shown = [f for _, f in self.findings if f.severity != Severity.INFO][:10]
        for f in shown:
            lines.append(f"  {f}")
        rest = self.errors + self.warnings - len(shown)
        if rest > 0:
            lines.append(f"  ... {rest} more errors/warnings in the report")
        return "\n".join(lines)
