"""Content hashes of stage inputs/outputs and of stage code, the facts the lock file compares.

A file hashes to its sha256; a dsops manifest to its content version (so rewriting it with new provenance but the
same samples changes nothing downstream); a folder to the hash of its files' relative paths, sizes and hashes.
File hashes are cached by (size, mtime, inode), like DVC's state database, so an unchanged image folder costs one
stat per file.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import json
import os
from pathlib import Path

from dsops.core.io import atomic_write_json, sha256_file, sha256_json
from dsops.pipeline.imports import module_file

CACHE_VERSION = 1


class HashCache:
    """sha256 of files keyed by absolute path and (size, mtime_ns, inode); persisted as one JSON file."""

    def __init__(self, path: Path | None = None):
        self.path = path
        self.entries: dict[str, list] = {}
        if path is not None and path.is_file():
            try:
                doc = json.loads(path.read_text(encoding="utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError):
                doc = {}  # a damaged cache only costs re-hashing
            if doc.get("version") == CACHE_VERSION:
                self.entries = doc.get("files", {})

    def file_hash(self, path: Path, *, kind: str = "file") -> str:
        st = path.stat()
        stamp = [st.st_size, st.st_mtime_ns, st.st_ino, kind]
        key = str(path.resolve())
        hit = self.entries.get(key)
        if hit is not None and hit[:4] == stamp:
            return hit[4]
        digest = _manifest_version(path) if kind == "manifest" else sha256_file(path)
        self.entries[key] = stamp + [digest]
        return digest

    def save(self) -> None:
        if self.path is None:
            return
        alive = {k: v for k, v in self.entries.items() if os.path.exists(k)}
        atomic_write_json(self.path, {"version": CACHE_VERSION, "files": alive}, indent=None)


def is_manifest(path: Path) -> bool:
    if path.suffix != ".jsonl" or not path.is_file():
        return False
    with open(path, encoding="utf-8", errors="replace") as f:
        first = f.readline()
    try:
        return json.loads(first).get("kind") == "dsops.manifest"
    except (json.JSONDecodeError, AttributeError):
        return False


def _manifest_version(path: Path) -> str:
    from dsops.core.manifest import Manifest

    # Recomputed from the records, not read from the header, so a hand edit is noticed.
    return Manifest.read(path, verify=False).content_hash()


def path_hash(path: Path, cache: HashCache) -> dict:
    """{"type": "file"|"manifest"|"dir", "hash": ..., ["files": n, "bytes": n]} of an existing path."""
    if path.is_dir():
        rows = []
        total = 0
        for root, dirs, files in os.walk(path):
            dirs.sort()
            for name in sorted(files):
                f = Path(root) / name
                size = f.stat().st_size
                total += size
                rows.append([f.relative_to(path).as_posix(), size, cache.file_hash(f)])
        return {"type": "dir", "hash": sha256_json(rows), "files": len(rows), "bytes": total}
    if is_manifest(path):
        return {"type": "manifest", "hash": cache.file_hash(path, kind="manifest")}
    return {"type": "file", "hash": cache.file_hash(path)}


def code_versions(modules: tuple[str, ...]) -> dict[str, str]:
    """Per entry of a stage's code (dsops.pipeline.imports.import_closure): a dsops module hashes its own source
    file (a package its ``__init__.py``: the closure lists each submodule it uses); anything else is an installed
    distribution and contributes its version (hashing site-packages would be slow and say no more)."""
    return {name: _source_hash(name) if name == "dsops" or name.startswith("dsops.") else _dist_version(name)
            for name in modules}


def _source_hash(name: str) -> str:
    path = module_file(name)
    if path is None:
        raise ModuleNotFoundError(name)
    return hashlib.sha256(path.read_bytes()).hexdigest()


# Import names whose distribution is named otherwise. importlib.metadata.packages_distributions() finds the rest,
# but it reads every installed package's file list, so it is asked only for a name neither here nor a distribution.
DISTRIBUTIONS = {"cv2": ("opencv-python-headless", "opencv-python", "opencv-contrib-python"), "PIL": ("Pillow",),
                 "yaml": ("PyYAML",), "sklearn": ("scikit-learn",), "onnxruntime": ("onnxruntime", "onnxruntime-gpu")}


def _dist_version(name: str) -> str:
    top = name.split(".")[0]
    for candidates in (lambda: DISTRIBUTIONS.get(top, (top,)), lambda: _all_distributions().get(top, ())):
        for dist in candidates():
            try:
                return f"{dist} {importlib.metadata.version(dist)}"
            except importlib.metadata.PackageNotFoundError:
                continue
    return f"{top} not installed"


@functools.lru_cache(maxsize=None)
def _all_distributions() -> dict[str, list[str]]:
    """Import name -> distributions, read only for a name that is not its distribution's and not in DISTRIBUTIONS
    (a few tenths of a second, once per process)."""
    return importlib.metadata.packages_distributions()
