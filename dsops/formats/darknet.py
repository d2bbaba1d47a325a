"""Darknet list files (train.txt / test.txt: one image path per line) with YOLO label files.

The paths are usually absolute paths of the machine the list was made on (DroneNet's read
``/home/.../darknet/train/NAME.jpg``). They are never opened as they stand unless they lie inside the given root;
otherwise the image is found by its file name under the root, and a ``layout-info`` finding says how many were
resolved that way. A name that matches no file, or several, is an error for that line.
"""
from __future__ import annotations

import os
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Iterator

from dsops.core.codes import Reporter
from dsops.core.errors import DataError
from dsops.core.findings import Finding
from dsops.formats import yolo
from dsops.formats.base import Entry, Layout, Report, inside, is_image_name, list_images, safe_child

NAME = "darknet"


def detect(path: Path) -> bool:
    if not (path.is_file() and path.suffix.lower() == ".txt"):
        return False
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.strip():
                return is_image_name(line.strip())
    return False


def layout(path: Path, images=None, classes=None, labels=None) -> Layout:
    """``images``: the folder the list's names are resolved under (default: the list's folder); the root holds
    it and the label folder, so sample and annotation paths are both relative to one place."""
    path = Path(os.path.abspath(path))
    search = Path(os.path.abspath(images)) if images else path.parent
    labels_dir = Path(os.path.abspath(labels)) if labels else None
    root = Path(os.path.commonpath([search, labels_dir])) if labels_dir else search
    return Layout(root=root, annotations=path, images=search,
                  classes_file=Path(os.path.abspath(classes)) if classes else None, labels=labels_dir)


def _basename(entry: str) -> str:
    return (PureWindowsPath(entry) if "\\" in entry else PurePosixPath(entry)).name


def resolve_list(path: Path, root: Path, report: Report, *, rel_to: Path | None = None, follow_links: bool = True
                 ) -> list[tuple[int, str, Path | None]]:
    """(line, text, resolved image under ``root`` or None) for every entry; findings go to ``report`` with the
    list's path relative to ``rel_to`` (default ``root``)."""
    path, root = Path(path), Path(root)
    rel_list = Path(os.path.relpath(path, rel_to or root)).as_posix()
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"cannot read the list file: {e}", file=str(path)) from None
    index: dict[str, list[Path]] | None = None
    out: list[tuple[int, str, Path | None]] = []
    by_name = 0
    for i, raw in enumerate(lines, 1):
        s = raw.strip()
        if not s:
            continue
        direct = None
        p = Path(s)
        if p.is_absolute():
            if (p.exists() or p.is_symlink()) and inside(root, p, follow_links=follow_links):
                direct = p
        else:
            direct = safe_child(root, s[2:] if s.startswith("./") else s, follow_links=follow_links)
            if direct is not None and not (direct.exists() or direct.is_symlink()):
                direct = None
        if direct is not None:
            out.append((i, s, direct))
            continue
        if index is None:
            index = {}
            for img in list_images(root, recursive=True):
                index.setdefault(img.name, []).append(img)
        hits = index.get(_basename(s), [])
        if len(hits) == 1:
            out.append((i, s, hits[0]))
            by_name += 1
        else:
            shown = ", ".join(Path(os.path.relpath(h, root)).as_posix() for h in hits[:3])
            why = f"{len(hits)} files of that name ({shown})" if hits else "no file of that name"
            report("list-entry-unresolved", rel_list, f"{s!r}: {why} under {root}", line=i)
            out.append((i, s, None))
    if by_name:
        report("layout-info", rel_list, f"{by_name} of {len(out)} entries are paths from another machine, resolved "
               f"by file name under {root}")
    return out


def read_list(path: str | os.PathLike, root: str | os.PathLike) -> tuple[list[Path], list[Finding]]:
    """The images a darknet list file names, resolved under ``root`` (in list order), and the findings."""
    report = Reporter()
    resolved = resolve_list(Path(path), Path(root), report)
    return [p for _, _, p in resolved if p is not None], report.findings


def _label_for(img: Path, layout: Layout) -> Path:
    if layout.labels is not None:
        return layout.labels / (img.stem + ".txt")
    # darknet's own rule: the label sits where the image is, under labels/ instead of images/ (or JPEGImages/)
    s = str(img)
    for a in (f"{os.sep}images{os.sep}", f"{os.sep}JPEGImages{os.sep}"):
        if a in s:
            s = f"{os.sep}labels{os.sep}".join(s.rsplit(a, 1))
            break
    return Path(s.rsplit(".", 1)[0] + ".txt")


def classes(layout: Layout) -> list[str]:
    if layout.classes_file is None:
        raise DataError("a darknet list needs its class-names file", file=str(layout.annotations),
                        fix="pass --classes FILE (the *.names file)")
    return yolo.read_classes(layout.classes_file)


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    names = classes(layout)
    yolo.read_classes(layout.classes_file, report, layout.rel(layout.classes_file))
    seen: set[str] = set()
    for line, text, img in resolve_list(layout.annotations, layout.images, report, rel_to=layout.root,
                                        follow_links=layout.follow_links):
        if img is None:
            continue
        image = layout.rel(img)
        if image in seen:
            report("layout-info", layout.rel(layout.annotations), f"{text!r} repeats {image}; listed once",
                   line=line)
            continue
        seen.add(image)
        lab = _label_for(img, layout)
        if not (lab.is_file() or lab.is_symlink()):  # a dangling label link is read, and filed, below
            yield Entry(image)
            continue
        rel = layout.rel(lab)
        yield Entry(image, rel, yolo.read_label_file(lab, names, rel, report, image))
