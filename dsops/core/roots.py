"""Where a manifest's sources live: stored relative where possible, mapped per machine, checked once.

A manifest stores each source's root in the form that survives a move (schemas/manifest.schema.json):

- ``root_base: manifest`` -- relative to the manifest's own folder, when the data lies under it (a dataset folder
  carrying its manifest, cloned or mounted anywhere);
- ``root_base: project`` -- relative to the project root (the nearest folder above the manifest holding ``.git``
  or ``.dvc``), when manifest and data sit in one repository in different places (``manifests/`` and ``data/``);
- an absolute root (no ``root_base``) only where neither applies; manifests written before this read as before.

A roots file (schemas/roots.schema.json) maps source names to folders on this machine, outside the manifest::

    roots:
      dronenet: /mnt/datasets/drone-net      # every manifest's source named dronenet
    manifests:
      quickstart: {synth: ../work/synth}     # only in manifests named quickstart

It is ``$DSOPS_ROOTS`` (one file, or several joined with ``:``) or else the nearest ``dsops-roots.yaml`` in the
manifest's folder or above; relative folders are relative to the roots file. A mapped source wins over the stored
root. Nothing here changes a manifest's version: roots are not part of the content hash.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from dsops.core.errors import DataError

ENV = "DSOPS_ROOTS"
FILE_NAME = "dsops-roots.yaml"
PROJECT_MARKERS = (".git", ".dvc")


@dataclass(frozen=True)
class Origin:
    """How a source's root was found, for messages: the stored text, its base, or the roots file that mapped it."""

    stored: str
    base: str | None = None          # "manifest" | "project" | None (absolute)
    base_dir: str | None = None      # the folder the stored root is relative to
    mapped_by: str | None = None     # the roots file, when a mapping gave the root

    def describe(self) -> str:
        if self.mapped_by:
            return f"mapped by {self.mapped_by}"
        if self.base:
            return f"stored as {self.stored!r} relative to the {self.base} folder {self.base_dir}"
        return f"stored as the absolute path {self.stored}"


def project_root(start: Path) -> Path | None:
    """The nearest folder at or above ``start`` that holds ``.git`` or ``.dvc``."""
    start = Path(os.path.abspath(start))
    for d in (start, *start.parents):
        if any((d / m).exists() for m in PROJECT_MARKERS):
            return d
    return None


def _under(root: str, path: str) -> bool:
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


def store(root: str, manifest_dir: Path) -> tuple[str, str | None]:
    """(root as written, root_base) for a manifest written into ``manifest_dir``."""
    root = os.path.normpath(os.path.abspath(root))
    here = os.path.normpath(os.path.abspath(manifest_dir))
    if _under(here, root):
        return PurePosixPath(Path(os.path.relpath(root, here))).as_posix(), "manifest"
    proj = project_root(Path(here))
    if proj is not None and _under(str(proj), root):
        return PurePosixPath(Path(os.path.relpath(root, proj))).as_posix(), "project"
    return root, None


def resolve(stored: str, base: str | None, manifest_path: Path) -> tuple[str, Origin]:
    """The absolute root a stored root names, read from the manifest at ``manifest_path``."""
    if base is None:
        return stored, Origin(stored)
    here = Path(os.path.abspath(manifest_path)).parent
    if base == "manifest":
        anchor = here
    elif base == "project":
        anchor = project_root(here)
        if anchor is None:
            raise DataError(f"a source root is stored relative to the project root ({stored!r}), but no folder "
                            f"above {here} holds .git or .dvc", file=str(manifest_path),
                            fix="keep the manifest inside its repository, or map the source in a roots file "
                                f"({FILE_NAME} or ${ENV})")
    else:
        raise DataError(f"unknown root_base {base!r}", file=str(manifest_path), fix="use manifest or project")
    return os.path.normpath(str(anchor / stored)), Origin(stored, base, str(anchor))


# --- roots files --------------------------------------------------------------------------------------------
def roots_files(manifest_path: Path, environ=None) -> list[Path]:
    """The roots files that apply to a manifest: ``$DSOPS_ROOTS``, else the nearest dsops-roots.yaml above it."""
    environ = os.environ if environ is None else environ
    if environ.get(ENV):
        files = [Path(p) for p in environ[ENV].split(os.pathsep) if p]
        for f in files:
            if not f.is_file():
                raise DataError(f"${ENV} names a roots file that does not exist", file=str(f),
                                fix=f"create it (schemas/roots.schema.json) or unset {ENV}")
        return files
    here = Path(os.path.abspath(manifest_path)).parent
    for d in (here, *here.parents):
        if (d / FILE_NAME).is_file():
            return [d / FILE_NAME]
    return []


def load_mapping(files: list[Path], manifest_name: str) -> dict[str, tuple[str, str]]:
    """``{source: (absolute folder, roots file)}`` for one manifest; later files win."""
    from dsops.core.schema import load_config

    out: dict[str, tuple[str, str]] = {}
    for f in files:
        doc = load_config(f, "roots") or {}
        base = Path(os.path.abspath(f)).parent
        entries = {**(doc.get("roots") or {}), **((doc.get("manifests") or {}).get(manifest_name) or {})}
        for source, folder in entries.items():
            p = Path(os.path.expanduser(folder))
            out[source] = (os.path.normpath(str(p if p.is_absolute() else base / p)), str(f))
    return out


def relocate_command(manifest_path, source: str) -> str:
    return f"dsops manifest relocate {manifest_path} --root {source}=NEW_DIR"


def missing_root_error(manifest_path, source: str, root: str, origin: Origin, detail: str) -> DataError:
    return DataError(
        f"source {source!r}: {detail} (its root {root}, {origin.describe()}); the data moved or is not mounted "
        "here", file=str(manifest_path),
        fix=f"`{relocate_command(manifest_path, source)}` (same version; checks sha256s there), or map "
            f"{source}: NEW_DIR in {FILE_NAME} / ${ENV} (schemas/roots.schema.json) to keep this manifest as is")


# --- relocation ---------------------------------------------------------------------------------------------
def probe(samples: list, count: int | None) -> list:
    """An evenly spread, deterministic subset of ``samples`` (all of them when ``count`` is None)."""
    if count is None or count >= len(samples):
        return list(samples)
    if count <= 0:
        return []
    step = len(samples) / count
    return [samples[int(i * step)] for i in range(count)]


def relocate(manifest, moves: dict[str, str], *, check: int | None = 20) -> tuple[object, dict]:
    """The manifest with each source in ``moves`` at its new folder (same version), after checking the sha256 of
    ``check`` images per moved source there (None: all). DataError, naming the first misses, when any differs."""
    from dsops.core.io import sha256_file

    doc: dict = {}
    new = manifest
    for name, folder in moves.items():
        src = manifest.source(name)
        folder = os.path.normpath(os.path.abspath(os.path.expanduser(folder)))
        if not os.path.isdir(folder):
            raise DataError(f"the new root of source {name!r} is not a folder", file=folder,
                            fix="pass the folder that now holds the source's images (the old root's contents)")
        mine = [s for s in manifest.samples if s.source == name]
        bad = []
        checked = probe(mine, check)
        for s in checked:
            p = os.path.join(folder, s.image)
            if not os.path.exists(p):
                bad.append(f"{s.image}: missing")
            elif sha256_file(p) != s.sha256:
                bad.append(f"{s.image}: different bytes")
        if bad:
            raise DataError(f"source {name!r}: {len(bad)} of {len(checked)} images checked under {folder} are not "
                            f"the manifest's ({'; '.join(bad[:3])}{' ...' if len(bad) > 3 else ''}); nothing "
                            "written", file=folder,
                            fix="pass the folder whose layout matches the old root (sample paths are relative to "
                                "it), or re-ingest if the data really changed")
        doc[name] = {"old_root": src.root, "new_root": folder, "images": len(mine), "checked": len(checked)}
        new = new.with_root(name, folder)
    return new, doc
