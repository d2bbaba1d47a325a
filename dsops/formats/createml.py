"""LabelImg CreateML JSON: a list of ``{image, verified, annotations: [{label, coordinates: {x, y, width,
height}}]}`` with x/y the box centre in pixels.

LabelImg 1.8.6 (libs/create_ml_io.py) writes one JSON file per image, named after it, with ``json.dumps`` and
default separators (no newline at the end); the corners come from Qt as floats. A file may list several images
(LabelImg merges an existing file's list), so readers take every element.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Iterable, Iterator, Sequence

from dsops.core.io import atomic_write_text
from dsops.core.types import Box
from dsops.formats.base import Entry, Layout, RawBox, Report, flat_layout, iter_files, list_images, safe_child

NAME = "createml"
SUFFIX = ".json"


# --- writing ------------------------------------------------------------------------------------------------
def item(filename: str, boxes: Iterable[Box], classes: Sequence[str], *, verified: bool = False) -> dict:
    anns = []
    for b in boxes:
        width, height = float(b.x2 - b.x1), float(b.y2 - b.y1)
        anns.append({"label": classes[b.cls], "coordinates": {"x": float(b.x1) + width / 2,
                                                              "y": float(b.y1) + height / 2,
                                                              "width": width, "height": height}})
    return {"image": filename, "verified": verified, "annotations": anns}


def to_text(items: list[dict]) -> str:
    return json.dumps(items)


def write_file(json_path: str | os.PathLike, filename: str, boxes: Iterable[Box], classes: Sequence[str], *,
               verified: bool = False) -> None:
    """The one-image file LabelImg writes (``NAME.json`` beside ``NAME.jpg``)."""
    atomic_write_text(json_path, to_text([item(filename, boxes, classes, verified=verified)]))


# --- reading ------------------------------------------------------------------------------------------------
layout = flat_layout


def detect(path: Path) -> bool:
    files = [path] if path.is_file() else list(iter_files(path, SUFFIX)) if path.is_dir() else []
    if not files or not files[0].name.lower().endswith(SUFFIX):
        return False
    with open(files[0], "rb") as f:
        head = f.read(4096).lstrip()
    return head.startswith(b"[") and b'"annotations"' in head or head in (b"[]",)


def _num(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _boxes(anns, rel: str, el: str, image: str | None, report: Report) -> list[RawBox]:
    out = []
    if not isinstance(anns, list):
        report("createml-malformed", rel, f"{el}.annotations is not a list", element=el, image=image)
        return [RawBox(label=None, element=el, drop="createml-malformed")]
    for j, a in enumerate(anns):
        ael = f"{el}.annotations[{j}]"
        rb = RawBox(label=None, element=ael)
        out.append(rb)
        c = a.get("coordinates") if isinstance(a, dict) else None
        label = a.get("label") if isinstance(a, dict) else None
        vals = [_num(c.get(k)) for k in ("x", "y", "width", "height")] if isinstance(c, dict) else [None]
        if not isinstance(label, str) or not label or any(v is None for v in vals):
            rb.drop = "createml-malformed"
            report("createml-malformed", rel, f"{ael} needs a label and numeric coordinates x, y, width, height; "
                   f"got {json.dumps(a)[:200]}", element=ael, image=image)
            continue
        x, y, w, h = vals
        if not all(math.isfinite(v) for v in vals):
            rb.drop = "annotation-not-finite"
            report("annotation-not-finite", rel, f"{ael} has NaN or infinite coordinates", element=ael,
                   image=image)
            continue
        rb.label = label
        rb.x1, rb.y1, rb.x2, rb.y2 = x - w / 2, y - h / 2, x + w / 2, y + h / 2
    return out


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    claimed: set[str] = set()
    for path in iter_files(layout.annotations, SUFFIX):
        rel = layout.rel(path)
        try:
            data = json.loads(path.read_bytes().decode("utf-8-sig"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            line = getattr(e, "lineno", None)
            report("createml-malformed", rel, f"not JSON: {e}", line=line)
            yield Entry(None, rel, [RawBox(label=None, drop="createml-malformed")])
            continue
        if not isinstance(data, list):
            report("createml-malformed", rel, "the top level is not a list of images")
            yield Entry(None, rel, [RawBox(label=None, drop="createml-malformed")])
            continue
        for i, it in enumerate(data):
            el = f"[{i}]"
            name = it.get("image") if isinstance(it, dict) else None
            if not isinstance(name, str):
                report("createml-malformed", rel, f"{el} has no \"image\" name", element=el)
                yield Entry(None, rel, [RawBox(label=None, element=el, drop="createml-malformed")])
                continue
            img = safe_child(layout.images, name, follow_links=layout.follow_links)
            if img is None:
                report("path-escapes-root", rel, f"{el}.image {name!r} points outside the image folder; "
                       "it is not followed", element=el)
            image = layout.rel(img) if img is not None and (img.exists() or img.is_symlink()) else None
            boxes = _boxes(it.get("annotations", []), rel, el, image, report)
            if image is not None:
                claimed.add(image)
            yield Entry(image, rel, boxes)
    for img in list_images(layout.images):
        if layout.rel(img) not in claimed:
            yield Entry(layout.rel(img))


# --- dataset writer -----------------------------------------------------------------------------------------
def write(manifest, out_dir: str | os.PathLike, *, samples=None, images: str = "copy") -> dict:
    """images/ plus one LabelImg-style JSON per annotated image in annotations/."""
    from dsops.formats.export import write_per_image

    def annotate(sample, rel, dst):
        write_file(out_dir / Path("annotations") / Path(rel).with_suffix(SUFFIX), dst.name, sample.boxes,
                   manifest.classes)

    out_dir = Path(out_dir)
    return write_per_image(manifest, out_dir, samples, images, annotate)
