"""The dataset manifest: one JSON Lines file, a header line then one line per image.

The content hash names the dataset version. It covers the class names, each source's name/format/subset and
every sample record, and nothing that depends on where the files sit on disk (source roots) or when the file was
written, so the same data ingested on two machines gets the same version.

Source roots are written relative to the manifest's folder (or to the project root) where the data allows, and
resolved when the file is read, with a roots file able to map them per machine (dsops.core.roots). In memory a
root is always absolute. The first image path asked of a source checks, once, that its root is there.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from dsops.core import roots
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
    # where the manifest was read from and how each root was found (for messages; not written, not hashed)
    path: Path | None = field(default=None, repr=False, compare=False)
    origins: dict = field(default_factory=dict, repr=False, compare=False)
    _checked: set = field(default_factory=set, repr=False, compare=False)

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

    def image_path(self, sample: Sample, *, check: bool = True) -> Path:
        """Where the sample's image is. The first call per source checks its root (see ``check_source``)."""
        src = self.source(sample.source)
        if check and src.name not in self._checked:
            self.check_source(src.name)
        return Path(src.root) / sample.image

    def check_source(self, name: str, probe: int = 32) -> None:
        """One clear DataError when a source's root is gone, or when most of a probe of its images are: the
        data moved or is not mounted, which would otherwise surface as one failure per image."""
        src = self.source(name)
        self._checked.add(name)
        mine = [s for s in self.samples if s.source == name]
        if not mine:
            return
        where = self.path if self.path is not None else f"manifest {self.name!r}"
        origin = self.origins.get(name) or roots.Origin(src.root)
        if not os.path.isdir(src.root):
            raise roots.missing_root_error(where, name, src.root, origin, "the folder does not exist")
        step = max(1, len(mine) // probe)
        picked = mine[::step][:probe]
        gone = sum(1 for s in picked if not os.path.lexists(os.path.join(src.root, s.image)))
        if gone >= 3 and gone * 2 > len(picked):  # a few lost files are per-image findings, not a moved root
            raise roots.missing_root_error(where, name, src.root, origin,
                                           f"{gone} of {len(picked)} images checked are missing")

    def select(self, *, split: str | None = None, subset: str | None = None) -> list[Sample]:
        return [s for s in self.samples
                if (split is None or s.split == split) and (subset is None or s.subset == subset)]

    def with_samples(self, samples: Iterable[Sample], **meta) -> "Manifest":
        return Manifest(self.name, list(self.classes), list(self.sources), list(samples), {**self.meta, **meta},
                        self.path, dict(self.origins))

    def with_root(self, name: str, root: str | os.PathLike, origin: "roots.Origin | None" = None) -> "Manifest":
        """The same manifest (same version) with source ``name`` at ``root``."""
        from dataclasses import replace

        self.source(name)
        root = os.path.normpath(os.path.abspath(root))
        sources = [replace(s, root=root) if s.name == name else s for s in self.sources]
        origins = {**self.origins, name: origin or roots.Origin(root)}
        return Manifest(self.name, list(self.classes), sources, list(self.samples), dict(self.meta), self.path,
                        origins)

    # --- I/O ------------------------------------------------------------------------------------------------
    def header(self, path: str | os.PathLike | None = None) -> dict:
        """The header line; with ``path`` (where it is written) roots are stored relative where possible."""
        sources = []
        for s in self.sources:
            d = s.to_dict()
            if path is not None:
                d["root"], base = roots.store(s.root, Path(os.path.abspath(path)).parent)
                if base:
                    d["root_base"] = base
            sources.append(d)
        return {
            "kind": KIND, "schema_version": SCHEMA_VERSION, "name": self.name, "version": self.content_hash(),
            "classes": list(self.classes), "sources": sources,
            "num_samples": len(self.samples), "meta": self.meta,
        }

    def write(self, path: str | os.PathLike) -> str:
        """Write atomically; returns the content hash."""
        header = self.header(path)
        with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
            f.write(json.dumps(header, ensure_ascii=False) + "\n")
            for s in self.samples:
                f.write(json.dumps(s.to_dict(), ensure_ascii=False) + "\n")
        return header["version"]

    @classmethod
    def read(cls, path: str | os.PathLike, *, verify: bool = True, mapping: bool = True) -> "Manifest":
        """``mapping``: apply the roots file that applies here ($DSOPS_ROOTS or dsops-roots.yaml above it)."""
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
        sources, origins = _sources(header, path, mapping)
        m = cls(header["name"], list(header["classes"]), sources, samples, dict(header.get("meta", {})), path,
                origins)
        if verify and header.get("version") != m.content_hash():
            raise DataError("content hash does not match the records (the file was edited by hand or truncated)",
                            file=str(path), fix="regenerate it with dsops, or pass verify=False to inspect it")
        return m

    def __iter__(self) -> Iterator[Sample]:
        return iter(self.samples)

    def __len__(self) -> int:
        return len(self.samples)


def _sources(header: dict, path: Path, mapping: bool) -> tuple[list[Source], dict]:
    """Sources with absolute roots: stored roots resolved against the manifest's place, then the roots file."""
    mapped = roots.load_mapping(roots.roots_files(path), header["name"]) if mapping else {}
    out, origins = [], {}
    for i, d in enumerate(header["sources"]):
        d = dict(d)
        base = d.pop("root_base", None)
        try:
            root, origin = roots.resolve(d["root"], base, path)
            if d["name"] in mapped:
                root, by = mapped[d["name"]]
                origin = roots.Origin(d["root"], base, origin.base_dir, by)
            out.append(Source.from_dict({**d, "root": root}))
        except (KeyError, TypeError) as e:
            raise DataError(f"sources[{i}] is not a source record: {e}", file=str(path), line=1) from None
        origins[d["name"]] = origin
    return out, origins


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    with open(path, encoding="utf-8") as f:
        for i, line in enumerate(f, 1):
            if line.strip():
                yield i, line
