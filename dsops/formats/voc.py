"""LabelImg Pascal VOC XML: one ``<annotation>`` file per image.

LabelImg 1.8.6 (libs/pascal_voc_io.py) builds the tree with ElementTree, re-serializes it with lxml's pretty
printer and swaps every two spaces for a tab; coordinates are integers (``int()`` of the drawn corner, xmin/ymin
clamped to >= 1) and ``truncated`` is derived from them. ``write_file`` reproduces those bytes without lxml,
except that LabelImg's blanket "two spaces -> tab" replacement is applied to the indentation only (LabelImg also
turns a double space inside a file or class name into a tab, which would corrupt the name).
The ``path`` element is the annotator's absolute path and is never followed: the image is found by ``filename``
inside the image folder (or by the XML's own stem).
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from dsops.core.io import atomic_write_bytes
from dsops.core.types import Box
from dsops.formats import safexml
from dsops.formats.base import (Entry, Layout, RawBox, Report, dangling, dangling_message, find_image_by_stem,
                                flat_layout, iter_files, list_images, safe_child)

NAME = "voc"
SUFFIX = ".xml"


# --- writing ------------------------------------------------------------------------------------------------
def _esc(text: str) -> str:
    if any(ord(c) < 32 and c not in "\t\n\r" for c in text):
        raise ValueError(f"control character in XML text {text!r}: LabelImg cannot write it either")
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _el(depth: int, tag: str, text) -> str:
    text = "" if text is None else str(text)
    pad = "\t" * depth
    return f"{pad}<{tag}>{_esc(text)}</{tag}>\n" if text else f"{pad}<{tag}/>\n"


def labelimg_bndbox(box: Box, rounding: str = "int") -> tuple[int, int, int, int]:
    """LabelFile.convert_points_to_bnd_box: xmin/ymin clamped to >= 1, then every corner truncated by int().
    ``rounding="nearest"`` rounds instead of truncating (for float boxes from other formats: half a pixel of
    error at most, where int() loses up to one)."""
    r = int if rounding == "int" else (lambda v: int(math.floor(v + 0.5)))
    return r(max(box.x1, 1)), r(max(box.y1, 1)), r(box.x2), r(box.y2)


def labelimg_truncated(xyxy: tuple[int, int, int, int], width: int, height: int) -> bool:
    """PascalVocWriter.append_objects: a box touching the bottom/right edge or at coordinate 1 is 'truncated'."""
    xmin, ymin, xmax, ymax = xyxy
    return ymax == int(height) or ymin == 1 or xmax == int(width) or xmin == 1


def to_bytes(*, filename: str, width: int, height: int, boxes: Iterable[Box], classes: Sequence[str], depth: int = 3,
             folder: str = "", path: str | None = None, verified: bool = False, database: str = "Unknown",
             truncated: str = "labelimg", rounding: str = "int") -> bytes:
    """The XML LabelImg 1.8.6 writes for these boxes. ``truncated``: "labelimg" applies LabelImg's edge rule
    (byte-exact LabelImg output), "box" writes each Box's own flag, "either" marks a box truncated when its flag
    or the edge rule says so (the dataset writer: LabelImg's files come back unchanged, other tools' flags are
    kept). ``rounding``: see ``labelimg_bndbox``."""
    out = ['<annotation verified="yes">\n' if verified else "<annotation>\n",
           _el(1, "folder", folder), _el(1, "filename", filename)]
    if path is not None:
        out.append(_el(1, "path", path))
    out += ["\t<source>\n", _el(2, "database", database), "\t</source>\n",
            "\t<size>\n", _el(2, "width", int(width)), _el(2, "height", int(height)), _el(2, "depth", int(depth)),
            "\t</size>\n", _el(1, "segmented", 0)]
    for b in boxes:
        xyxy = labelimg_bndbox(b, rounding)
        rule = labelimg_truncated(xyxy, width, height)
        trunc = {"labelimg": rule, "box": b.truncated, "either": rule or b.truncated}[truncated]
        out += ["\t<object>\n", _el(2, "name", classes[b.cls]), _el(2, "pose", "Unspecified"),
                _el(2, "truncated", int(trunc)), _el(2, "difficult", int(b.difficult)), "\t\t<bndbox>\n"]
        out += [_el(3, tag, v) for tag, v in zip(("xmin", "ymin", "xmax", "ymax"), xyxy)]
        out += ["\t\t</bndbox>\n", "\t</object>\n"]
    out.append("</annotation>\n")
    return "".join(out).encode("utf-8")


def write_file(xml_path: str | os.PathLike, **kwargs) -> None:
    """Write one LabelImg VOC file atomically; keyword arguments as ``to_bytes``."""
    atomic_write_bytes(xml_path, to_bytes(**kwargs))


# --- reading ------------------------------------------------------------------------------------------------
layout = flat_layout


def detect(path: Path) -> bool:
    if path.is_file():
        return path.suffix.lower() == SUFFIX and _looks_voc(path)
    if not path.is_dir():
        return False
    first = next(iter_files(path, SUFFIX), None)
    return first is not None and _looks_voc(first)


def _looks_voc(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return b"<annotation" in f.read(4096)
    except OSError:  # a dangling link: the reader files it
        return False


def _number(text: str | None) -> float | None:
    try:
        v = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return v


def _flag(node: safexml.Node, tag: str, rel: str, image: str | None, report: Report) -> bool:
    n = node.find(tag)
    if n is None or n.text is None:
        return False
    if n.text in ("0", "1"):
        return n.text == "1"
    report("voc-bad-flag", rel, f"<{tag}> is {n.text!r}, expected 0 or 1; read as 0", line=n.line,
           element=tag, image=image)
    return False


def read_file(xml_path: Path, rel: str, report: Report, image: str | None = None):
    """Parse one file -> (filename, (w, h) or None, [RawBox]) or None when the file cannot be used at all."""
    try:
        data = xml_path.read_bytes()
        root = safexml.parse(data)
    except OSError as e:
        if dangling(xml_path):
            report("link-dangling", rel, dangling_message(xml_path, rel), image=image)
        else:
            report("annotation-unreadable", rel, f"cannot read the file: {e.strerror or e}", image=image)
        return None
    except safexml.XMLForbidden as e:
        report("xml-dtd-forbidden", rel, f"the file declares {e.what}; it is refused and never expanded",
               line=e.line, image=image)
        return None
    except safexml.XMLMalformed as e:
        report("xml-malformed", rel, f"not well-formed XML: {e.message}", line=e.line, image=image)
        return None
    if root.tag != "annotation":
        report("xml-malformed", rel, f"root element is <{root.tag}>, expected <annotation>", line=root.line,
               image=image)
        return None
    filename = root.findtext("filename")
    size = None
    size_node = root.find("size")
    if size_node is not None:
        w, h = _number(size_node.findtext("width")), _number(size_node.findtext("height"))
        if w is not None and h is not None and w.is_integer() and h.is_integer():
            size = (int(w), int(h))
        else:
            report("voc-bad-size", rel, f"<size> is not two integers (width={size_node.findtext('width')!r}, "
                   f"height={size_node.findtext('height')!r}); ignored", line=size_node.line, element="size",
                   image=image)
    boxes = []
    for i, obj in enumerate(root.findall("object")):
        el = f"object[{i}]"
        name = obj.findtext("name")
        bnd = obj.find("bndbox")
        rb = RawBox(label=name, line=obj.line, element=el)
        if name is None or bnd is None:
            rb.drop = "annotation-malformed"
            report("annotation-malformed", rel, f"{el} has no {'<name>' if name is None else '<bndbox>'}",
                   line=obj.line, element=el, image=image)
            boxes.append(rb)
            continue
        vals = [_number(bnd.findtext(t)) for t in ("xmin", "ymin", "xmax", "ymax")]
        if any(v is None for v in vals):
            rb.drop = "annotation-malformed"
            texts = {t: bnd.findtext(t) for t in ("xmin", "ymin", "xmax", "ymax")}
            report("annotation-malformed", rel, f"{el}/bndbox has a missing or non-numeric coordinate: {texts}",
                   line=bnd.line, element=f"{el}/bndbox", image=image)
        elif not all(math.isfinite(v) for v in vals):
            rb.drop = "annotation-not-finite"
            report("annotation-not-finite", rel, f"{el}/bndbox has NaN or infinite coordinates: {vals}",
                   line=bnd.line, element=f"{el}/bndbox", image=image)
        else:
            rb.x1, rb.y1, rb.x2, rb.y2 = vals  # LabelImg integers are continuous coordinates as they stand
        rb.difficult = _flag(obj, "difficult", rel, image, report)
        rb.truncated = _flag(obj, "truncated", rel, image, report)
        boxes.append(rb)
    return filename, size, boxes


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    claimed: set[str] = set()
    for xml_path in iter_files(layout.annotations, SUFFIX):
        rel = layout.rel(xml_path)
        # LabelImg names the XML after the image; that finds the image even when <filename> is stale or broken
        by_stem = find_image_by_stem(layout.images, xml_path.stem) or find_image_by_stem(xml_path.parent,
                                                                                         xml_path.stem)
        parsed = read_file(xml_path, rel, report, image=layout.rel(by_stem) if by_stem else None)
        if parsed is None:
            if by_stem is not None:
                claimed.add(layout.rel(by_stem))
            yield Entry(layout.rel(by_stem) if by_stem else None, rel)
            continue
        filename, size, boxes = parsed
        img = _by_filename(filename, layout, xml_path, rel, report)
        if img is None and by_stem is not None:
            if filename:
                report("layout-info", rel, f"<filename> {filename!r} is not found; the image {by_stem.name!r} is "
                       "matched by the XML's own name")
            img = by_stem
        if img is None:
            yield Entry(None, rel, boxes, size)
            continue
        image = layout.rel(img)
        claimed.add(image)
        yield Entry(image, rel, boxes, size)
    for img in list_images(layout.images):
        if layout.rel(img) not in claimed:
            yield Entry(layout.rel(img))


def _by_filename(filename: str | None, layout: Layout, xml_path: Path, rel: str, report: Report) -> Path | None:
    """The image named by <filename>, in the image folder or beside the XML; never outside them."""
    if not filename:
        return None
    found = None
    for folder in dict.fromkeys((layout.images, xml_path.parent)):
        img = safe_child(folder, filename, follow_links=layout.follow_links)
        if img is None:
            report("path-escapes-root", rel, f"<filename> {filename!r} points outside {layout.rel(folder) or '.'}; "
                   "it is not followed")
            return None
        if img.exists() or img.is_symlink():  # a dangling link is found too: the image check files it
            found = img
            break
    return found


# --- dataset writer -----------------------------------------------------------------------------------------
def write(manifest, out_dir: str | os.PathLike, *, samples=None, images: str = "copy") -> dict:
    """images/ and Annotations/ as LabelImg writes them (one XML per image, ``path`` = the written image);
    float corners are rounded to the nearest integer (LabelImg's own int() would shift them by up to a pixel)."""
    from dsops.formats.export import image_depth, write_per_image

    out = Path(out_dir)

    def annotate(s, rel, dst):
        write_file(out / "Annotations" / Path(rel).with_suffix(SUFFIX), filename=dst.name, width=s.width,
                   height=s.height, depth=image_depth(dst), boxes=s.boxes, classes=manifest.classes,
                   folder=dst.parent.name, path=os.path.abspath(dst), truncated="either", rounding="nearest")

    return write_per_image(manifest, out, samples, images, annotate)
