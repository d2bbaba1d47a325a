"""LabelImg YOLO: one ``NAME.txt`` per image (``class cx cy w h``, normalized) and a ``classes.txt``.

LabelImg 1.8.6 (libs/yolo_io.py) writes every line as ``"%d %.6f %.6f %.6f %.6f\\n"`` and rewrites classes.txt
(one name per line, each ending in "\\n") from its whole label list on every save, so the ids of older files can
stop matching the names: an id past the end of the list is an error, never a guess. Files from other tools come
with CRLF line ends or no final newline; both read the same.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_text
from dsops.core.types import Box
from dsops.formats.base import (Entry, Layout, RawBox, Report, dangling, dangling_message, flat_layout, iter_files,
                                list_images)
from dsops.formats.voc import labelimg_bndbox

NAME = "yolo"
SUFFIX = ".txt"
CLASSES_FILE = "classes.txt"


# --- writing ------------------------------------------------------------------------------------------------
def line(box: Box, width: int, height: int) -> str:
    """One label line, computed the way YOLOWriter.bnd_box_to_yolo_line does."""
    xc = float(box.x1 + box.x2) / 2 / width
    yc = float(box.y1 + box.y2) / 2 / height
    w = float(box.x2 - box.x1) / width
    h = float(box.y2 - box.y1) / height
    return "%d %.6f %.6f %.6f %.6f\n" % (box.cls, xc, yc, w, h)


def to_text(boxes: Iterable[Box], width: int, height: int, *, labelimg_ints: bool = False) -> str:
    """``labelimg_ints``: first round each box as LabelImg stores a drawn box (int corners, min clamped to 1)."""
    out = []
    for b in boxes:
        if labelimg_ints:
            x1, y1, x2, y2 = labelimg_bndbox(b)
            b = Box(b.cls, x1, y1, x2, y2)
        out.append(line(b, width, height))
    return "".join(out)


def write_file(txt_path: str | os.PathLike, boxes: Iterable[Box], width: int, height: int, *,
               labelimg_ints: bool = False) -> None:
    atomic_write_text(txt_path, to_text(boxes, width, height, labelimg_ints=labelimg_ints))


def write_classes(path: str | os.PathLike, classes: Sequence[str]) -> None:
    atomic_write_text(path, "".join(c + "\n" for c in classes))


# --- reading ------------------------------------------------------------------------------------------------
layout = flat_layout


def read_classes(path: Path, report: Report | None = None, rel: str | None = None) -> list[str]:
    """Names in id order. CRLF/LF and a missing final newline are accepted; a trailing empty line is not a class."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DataError("classes file not found", file=str(path),
                        fix="pass the file that lists the class names (LabelImg writes classes.txt)") from None
    except UnicodeDecodeError as e:
        raise DataError(f"classes file is not UTF-8 text ({e.reason})", file=str(path)) from None
    names = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    while names and not names[-1].strip():
        names.pop()
    names = [n.strip() for n in names]
    if not names:
        raise DataError("classes file is empty", file=str(path), fix="list one class name per line, id 0 first")
    if report is not None:
        seen: dict[str, int] = {}
        for i, n in enumerate(names):
            if not n:
                report("classes-file-invalid", rel or str(path), f"line {i + 1} is empty, so id {i} has no name; "
                       "boxes with that id are rejected", line=i + 1)
            elif n in seen:
                report("classes-file-invalid", rel or str(path), f"name {n!r} is listed twice (ids {seen[n]} and "
                       f"{i}); both ids are read as {n!r}", line=i + 1)
            else:
                seen[n] = i
    return names


def parse_lines(text: str, classes: Sequence[str], rel: str, report: Report, image: str | None) -> list[RawBox]:
    boxes = []
    for i, raw in enumerate(text.splitlines(), 1):
        s = raw.strip()
        if not s:
            continue
        fields = s.split()
        rb = RawBox(label=None, normalized=True, line=i)
        boxes.append(rb)
        if len(fields) != 5:
            rb.drop = "annotation-malformed"
            report("annotation-malformed", rel, f"{len(fields)} fields, expected 5 (class cx cy w h): {s!r}",
                   line=i, image=image)
            continue
        try:
            cid = int(fields[0])
            cx, cy, w, h = (float(v) for v in fields[1:])
        except ValueError:
            rb.drop = "annotation-malformed"
            report("annotation-malformed", rel, f"not numbers (class must be an integer): {s!r}", line=i,
                   image=image)
            continue
        if not all(math.isfinite(v) for v in (cx, cy, w, h)):
            rb.drop = "annotation-not-finite"
            report("annotation-not-finite", rel, f"NaN or infinite value: {s!r}", line=i, image=image)
            continue
        rb.x1, rb.y1, rb.x2, rb.y2 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
        if not 0 <= cid < len(classes):
            rb.drop = "class-id-out-of-range"
            report("class-id-out-of-range", rel, f"class id {cid} but the classes file has {len(classes)} names "
                   f"(ids 0..{len(classes) - 1})", line=i, image=image)
            continue
        if not classes[cid]:
            rb.drop = "class-unknown"
            report("class-unknown", rel, f"class id {cid} has an empty name in the classes file", line=i,
                   image=image)
            continue
        rb.label = classes[cid]
    return boxes


def read_label_file(path: Path, classes: Sequence[str], rel: str, report: Report, image: str | None):
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as e:
        # the image's boxes are unknown: an error against it (quarantined), never a silent background image
        if dangling(path):
            report("link-dangling", rel, dangling_message(path, rel), image=image)
            return [RawBox(label=None, drop="link-dangling")]
        report("annotation-unreadable", rel, f"cannot read the file: {e.strerror or e}", image=image)
        return [RawBox(label=None, drop="annotation-unreadable")]
    except UnicodeDecodeError as e:
        report("annotation-malformed", rel, f"not UTF-8 text ({e.reason})", image=image)
        return [RawBox(label=None, drop="annotation-malformed")]
    return parse_lines(text, classes, rel, report, image)


def find_classes_file(layout: Layout) -> Path:
    if layout.classes_file is not None:
        return layout.classes_file
    for folder in (layout.annotations, layout.images, layout.root):
        if (folder / CLASSES_FILE).is_file():
            return folder / CLASSES_FILE
    raise DataError(f"no {CLASSES_FILE} in {layout.annotations}", file=str(layout.annotations),
                    fix="pass the class-names file (--classes FILE), e.g. LabelImg's classes.txt or darknet's *.names")


def classes(layout: Layout) -> list[str]:
    return read_classes(find_classes_file(layout))


def detect(path: Path) -> bool:
    if not path.is_dir():
        return False
    if (path / CLASSES_FILE).is_file():
        return True
    first = next((p for p in iter_files(path, SUFFIX) if p.is_file()), None)
    if first is None:
        return False
    head = first.read_text(errors="replace").splitlines()[:1]
    return bool(head) and len(head[0].split()) == 5 and head[0].split()[0].isdigit()


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    cfile = find_classes_file(layout)
    names = read_classes(cfile, report, layout.rel(cfile))
    labels = {p.stem: p for p in iter_files(layout.annotations, SUFFIX, exclude=(CLASSES_FILE, cfile.name))}
    used: set[str] = set()
    for img in list_images(layout.images):
        image = layout.rel(img)
        txt = labels.get(img.stem)
        if txt is None:
            yield Entry(image)
            continue
        used.add(img.stem)
        rel = layout.rel(txt)
        yield Entry(image, rel, read_label_file(txt, names, rel, report, image))
    for stem, txt in labels.items():
        if stem not in used:
            rel = layout.rel(txt)
            yield Entry(None, rel, read_label_file(txt, names, rel, report, None))


# --- dataset writer -----------------------------------------------------------------------------------------
def write(manifest, out_dir: str | os.PathLike, *, samples=None, images: str = "copy") -> dict:
    """LabelImg's own layout: images/, a label .txt per annotated image in labels/, and labels/classes.txt."""
    from dsops.formats.export import write_per_image

    out = Path(out_dir)

    def annotate(s, rel, dst):
        write_file(out / "labels" / Path(rel).with_suffix(SUFFIX), s.boxes, s.width, s.height)

    result = write_per_image(manifest, out, samples, images, annotate)
    write_classes(out / "labels" / CLASSES_FILE, manifest.classes)
    return result
