"""What every format reader hands to ingest: entries (one image, its annotation file, raw boxes) and findings.

Readers parse annotation files only; ingest checks the images, converts raw boxes to core Boxes, applies the class
map and decides what is quarantined. A reader never raises on a single bad file: it files a finding (the policy in
``dsops.core.codes`` gives it a severity and a fix) and goes on.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

# Images dsops decodes (cv2) and the RK3588 deploy side reads; anything else is filed as unsupported.
IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp")
# Files that are images but not ones we accept; they are counted and quarantined, never ignored.
OTHER_IMAGE_EXTS = (".gif", ".tif", ".tiff", ".webp", ".heic", ".heif", ".jp2", ".ppm", ".pgm", ".avif")


@dataclass
class RawBox:
    """A box as the annotation file states it, before any check.

    ``normalized``: x1..y2 are fractions of the image side (YOLO); else pixels. ``drop`` is a finding code when the
    reader already knows the box is unusable (a malformed line): it is counted as seen and dropped.
    """

    label: str | None
    x1: float = 0.0
    y1: float = 0.0
    x2: float = 0.0
    y2: float = 0.0
    normalized: bool = False
    difficult: bool = False
    truncated: bool = False
    line: int | None = None
    element: str | None = None
    drop: str | None = None


@dataclass
class Entry:
    """One image of a source. ``image``/``annotation`` are POSIX paths relative to the source root."""

    image: str | None                       # None: an annotation whose image was not found
    annotation: str | None = None           # None: background image (no annotation file)
    boxes: list[RawBox] = field(default_factory=list)
    declared_size: tuple[int, int] | None = None   # (width, height) the annotation claims (VOC <size>)
    split: str | None = None                # from layouts that carry one (Ultralytics data.yaml)


@dataclass
class Layout:
    """Where one source's files are. All paths absolute; ``root`` is what sample paths are relative to."""

    root: Path
    annotations: Path                 # folder of annotation files, or one file (data.yaml, a list file, a JSON)
    images: Path                      # folder the images are looked up in
    classes_file: Path | None = None
    labels: Path | None = None        # darknet: folder of the YOLO txt files
    # Follow symbolic links the user made in the tree (symlink farms, DVC's cache.type symlink). Names written
    # inside annotation files are checked lexically either way (no absolute path, no ``..``); False also refuses
    # any file whose link resolves outside the root (the strict rule, ``--no-follow-links``).
    follow_links: bool = True

    def rel(self, path: Path | str) -> str:
        s, prefix = str(path), str(self.root).rstrip(os.sep) + os.sep
        if os.sep == "/" and s.startswith(prefix) and "/../" not in s:
            return s[len(prefix):]  # the common case, without os.path.relpath's cost (it dominated header-only runs)
        return Path(os.path.relpath(path, self.root)).as_posix()


Report = Callable[..., None]
"""``report(code, file, message, *, line=None, element=None, image=None, fix=None)``: file a finding (ingest hands
readers a dsops.core.codes.Reporter)."""


def is_image_name(name: str) -> bool:
    return name.lower().endswith(IMAGE_EXTS)


def is_other_image_name(name: str) -> bool:
    return name.lower().endswith(OTHER_IMAGE_EXTS)


def list_images(folder: Path, *, recursive: bool = False) -> list[Path]:
    """Image files (accepted and unsupported kinds) in ``folder``, sorted by name; hidden files skipped."""
    if not folder.is_dir():
        return []
    it = folder.rglob("*") if recursive else folder.iterdir()
    out = [p for p in it if not p.name.startswith(".") and (is_image_name(p.name) or is_other_image_name(p.name))
           and (p.is_file() or p.is_symlink())]
    return sorted(out, key=str)


def _under(root: str, path: str) -> bool:
    return path == root or path.startswith(root.rstrip(os.sep) + os.sep)


def inside(root: Path, path: Path, *, follow_links: bool = False) -> bool:
    """True when ``path`` lies inside ``root``. ``follow_links=False`` (strict): both with symlinks resolved, so a
    link pointing out of the root is outside. ``follow_links=True``: as the path is spelled (normalized, ``..``
    applied, links not resolved), so a link the user placed in the tree counts as where it sits."""
    if follow_links:
        return _under(os.path.normpath(os.path.abspath(root)), os.path.normpath(os.path.abspath(path)))
    return _under(os.path.realpath(root), os.path.realpath(path))


def dangling(path: Path) -> str | None:
    """The target of ``path`` when it is a symbolic link to nothing (else None)."""
    if os.path.islink(path) and not os.path.exists(path):
        try:
            return os.readlink(path)
        except OSError:
            return "?"
    return None


def dangling_message(path: Path, rel: str) -> str:
    return (f"{rel} is a symbolic link to {dangling(path)}, which does not exist "
            f"(resolved: {os.path.realpath(path)})")


def safe_child(folder: Path, name: str, *, follow_links: bool = True) -> Path | None:
    """``folder / name`` when ``name`` is a plain relative path that stays inside ``folder``; else None.

    Annotation files are untrusted: a name that is absolute or climbs with ``..`` is refused before any
    file-system access. A symlink the user made at that place is followed, unless ``follow_links`` is False,
    in which case a link resolving out of the folder is refused too.
    """
    if not name or "\x00" in name:
        return None
    p = Path(name.replace("\\", "/"))
    if p.is_absolute() or name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":") or ".." in p.parts:
        return None
    cand = folder / p
    if not follow_links and (cand.exists() or cand.is_symlink()) and not inside(folder, cand):
        return None
    return cand


def find_image_by_stem(folder: Path, stem: str) -> Path | None:
    for ext in IMAGE_EXTS + tuple(e.upper() for e in IMAGE_EXTS):
        cand = folder / (stem + ext)
        if cand.exists() or cand.is_symlink():
            return cand
    return None


def iter_files(folder: Path, suffix: str, *, exclude: tuple[str, ...] = ()) -> Iterator[Path]:
    if folder.is_file():
        yield folder
        return
    for p in sorted(folder.iterdir(), key=str):
        # a dangling link is yielded too: the reader files it (link-dangling) instead of losing the file silently
        if (p.is_file() or p.is_symlink()) and p.name.lower().endswith(suffix) and p.name not in exclude and not p.name.startswith("."):
            yield p


def flat_layout(path: Path, images: Path | None, classes: Path | None, labels: Path | None = None) -> Layout:
    """LabelImg's layouts: a folder (or file) of annotations and an image folder (default: the same folder).
    The root is the deepest folder holding both, so sample paths read like ``images/a.jpg``."""
    path = Path(os.path.abspath(path))
    ann_dir = path if path.is_dir() else path.parent
    img_dir = Path(os.path.abspath(images)) if images else ann_dir
    root = Path(os.path.commonpath([ann_dir, img_dir]))
    return Layout(root=root, annotations=path, images=img_dir,
                  classes_file=Path(os.path.abspath(classes)) if classes else None,
                  labels=Path(os.path.abspath(labels)) if labels else None)
