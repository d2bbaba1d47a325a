"""The dataset manifest: one JSON Lines file, a header line then one line per image.

The content hash names the dataset version. It covers the class names, each source's name/format/subset and
every sample record, and nothing that depends on where the files sit on disk (source roots) or when the file was
written, so the same data ingested on two machines gets the same version.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from dsops.core.errors import DataError
from dsops.core.io import atomic_open, sha256_json
from dsops.core.types import Sample, Source

KIND = "dsops.manifest"
SCHEMA_VERSION = 1


@dataclass
class Manifest:
    name: str
    classes: list[str]
    sources: list[Source]
    samples: list[Sample]
    meta: dict = field(default_factory=dict)  # free-form provenance (stage, parent version, report summary)

    # --- identity -------------------------------------------------------------------------------------------
    def content_hash(self) -> str:
        body = {
            "schema_version": SCHEMA_VERSION,
            "classes": list(self.classes),
            "sources": [{"name": s.name, "format": s.format, "subset": s.subset} for s in self.sources],
            "samples": [s.to_dict() for s in self.samples],
        }
        return sha256_json(body)

    @property
    def version(self) -> str:
        """Short form of the content hash, for logs and file names."""
        return self.content_hash()[:12]

    # --- lookup ---------------------------------------------------------------------------------------------
    def source(self, name: str) -> Source:
        for s in self.sources:
            if s.name == name:
                return s
        raise DataError(f"manifest {self.name!r} has no source named {name!r}",
                        fix=f"known sources: {', '.join(s.name for s in self.sources)}")

    def image_path(self, sample: Sample) -> Path:
        return Path(self.source(sample.source).root) / sample.image

    def select(self, *, split: str | None = None, subset: str | None = None) -> list[Sample]:
        return [s for s in self.samples
                if (split is None or s.split == split) and (subset is None or s.subset == subset)]

    def with_samples(self, samples: Iterable[Sample], **meta) -> "Manifest":
        return Manifest(self.name, list(self.classes), list(self.sources), list(samples), {**self.meta, **meta})

    # --- I/O ------------------------------------------------------------------------------------------------
    def header(self) -> dict:
        return {
            "kind": KIND, "schema_version": SCHEMA_VERSION, "name": self.name, "version": self.content_hash(),
            "classes": list(self.classes), "sources": [s.to_dict() for s in self.sources],
            "num_samples": len(self.samples), "meta": self.meta,
        }

    def write(self, path: str | os.PathLike) -> str:
        """Write atomically; returns the content hash."""
        header = self.header()
        with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(json.dumps(header, ensure_ascii=False) + "\n")
            for s in self.samples:
                f.write(json.dumps(s.to_dict(), ensure_ascii=False) + "\n")
        return header["version"]

    @classmethod
    def read(cls, path: str | os.PathLike, *, verify: bool = True) -> "Manifest":
        path = Path(path)
        if not path.is_file():
            raise DataError("manifest not found", file=str(path), fix="run `dsops ingest` first, or check the path")
        lines = _lines(path)
        try:
            header = json.loads(next(lines)[1])
        except StopIteration:
            raise DataError("manifest is empty", file=str(path), line=1) from None
        except json.JSONDecodeError as e:
            raise DataError(f"header is not JSON: {e.msg}", file=str(path), line=1) from None
        if header.get("kind") != KIND:
            raise DataError(f"not a dsops manifest (kind={header.get('kind')!r})", file=str(path), line=1,
                            fix="pass a file written by `dsops ingest`")
        if header.get("schema_version") != SCHEMA_VERSION:
            raise DataError(f"manifest schema version {header.get('schema_version')} is not {SCHEMA_VERSION}",
                            file=str(path), line=1, fix="re-run ingest with this version of dsops")
        samples = []
        for lineno, text in lines:
            try:
                samples.append(Sample.from_dict(json.loads(text)))
            except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
                raise DataError(f"bad sample record: {e}", file=str(path), line=lineno) from None
        m = cls(header["name"], list(header["classes"]), [Source.from_dict(s) for s in header["sources"]],
                samples, dict(header.get("meta", {})))
        if verify and header.get("version") != m.content_hash():
            raise DataError("content hash does not match the records (the file was edited by hand or truncated)",
                            file=str(path), fix="regenerate it with dsops, or pass verify=False to inspect it")
        return m

    def __iter__(self) -> Iterator[Sample]:
        return iter(self.samples)

    def __len__(self) -> int:
        return len(self.samples)


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            if line.strip():
                yield i, line
