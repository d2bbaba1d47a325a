"""COCO detection JSON, for evaluators (pycocotools, faster-coco-eval) and as an input.

``to_dict`` keeps the manifest's order: image ids are 1..N in sample order, annotation ids 1..M in box order,
``category_id = cls + 1`` (COCO reserves 0 in many tools), ``bbox = [x1, y1, w, h]`` in the same continuous
pixel coordinates as the manifest, ``area = w * h``. Each image carries ``dsops_key`` (Sample.key) so results map
back to samples.
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Iterator

from dsops.core.io import atomic_write_json
from dsops.formats.base import Entry, Layout, RawBox, Report, list_images, safe_child

NAME = "coco"
CATEGORY_OFFSET = 1


def category_id(cls: int) -> int:
    return cls + CATEGORY_OFFSET


def to_dict(manifest, samples=None, *, file_names: dict[str, str] | None = None) -> dict:
    samples = list(samples if samples is not None else manifest.samples)
    images, anns = [], []
    for img_id, s in enumerate(samples, 1):
        images.append({"id": img_id, "file_name": (file_names or {}).get(s.key, s.image), "width": s.width,
                       "height": s.height, "dsops_key": s.key})
        for b in s.boxes:
            w, h = b.x2 - b.x1, b.y2 - b.y1
            anns.append({"id": len(anns) + 1, "image_id": img_id, "category_id": category_id(b.cls),
                         "bbox": [b.x1, b.y1, w, h], "area": w * h, "iscrowd": 0,
                         **({"difficult": 1} if b.difficult else {})})
    cats = [{"id": category_id(i), "name": n, "supercategory": "object"} for i, n in enumerate(manifest.classes)]
    return {"info": {"description": f"dsops manifest {manifest.name}", "version": manifest.version},
            "images": images, "annotations": anns, "categories": cats}


def write_json(path: str | os.PathLike, manifest, samples=None) -> None:
    atomic_write_json(path, to_dict(manifest, samples), indent=None)


def write(manifest, out_dir: str | os.PathLike, *, samples=None, images: str = "copy") -> dict:
    """images/ plus annotations.json whose file_name values are relative to images/."""
    from dsops.formats.export import output_names, place_image

    out = Path(out_dir)
    samples = list(samples if samples is not None else manifest.samples)
    names = output_names(samples)
    for s in samples:
        place_image(manifest.image_path(s), out / "images" / names[s.key], images)
    d = to_dict(manifest, samples, file_names=names)
    atomic_write_json(out / "annotations.json", d, indent=None)
    return {"images": len(samples), "boxes": len(d["annotations"]), "out": str(out)}


# --- reading ------------------------------------------------------------------------------------------------
def detect(path: Path) -> bool:
    if not (path.is_file() and path.suffix.lower() == ".json"):
        return False
    with open(path, "rb") as f:
        head = f.read(4096).lstrip()
    return head.startswith(b"{") and (b'"images"' in head or b'"annotations"' in head or b'"info"' in head)


def layout(path: Path, images=None, classes=None, labels=None) -> Layout:
    path = Path(os.path.abspath(path))
    img_dir = Path(os.path.abspath(images)) if images else (path.parent / "images" if (path.parent / "images").is_dir()
                                                             else path.parent)
    root = Path(os.path.commonpath([path.parent, img_dir]))
    return Layout(root=root, annotations=path, images=img_dir)


def _load(layout: Layout) -> dict:
    from dsops.core.errors import DataError

    try:
        d = json.loads(layout.annotations.read_bytes())
    except (OSError, ValueError) as e:
        raise DataError(f"not a COCO JSON file: {e}", file=str(layout.annotations)) from None
    if not isinstance(d, dict) or not isinstance(d.get("images"), list) or not isinstance(d.get("categories"), list):
        raise DataError("COCO JSON needs `images` and `categories` lists", file=str(layout.annotations))
    return d


def classes(layout: Layout) -> list[str]:
    cats = sorted(_load(layout)["categories"], key=lambda c: c.get("id", 0))
    return [str(c["name"]) for c in cats]


def read(layout: Layout, report: Report) -> Iterator[Entry]:
    d = _load(layout)
    rel = layout.rel(layout.annotations)
    cat_name = {c.get("id"): str(c.get("name")) for c in d["categories"]}
    by_image: dict = {}
    for j, a in enumerate(d.get("annotations") or []):
        by_image.setdefault(a.get("image_id") if isinstance(a, dict) else None, []).append((j, a))
    claimed: set[str] = set()
    for i, im in enumerate(d["images"]):
        el = f"images[{i}]"
        name = im.get("file_name") if isinstance(im, dict) else None
        img = safe_child(layout.images, name, follow_links=layout.follow_links) if isinstance(name, str) else None
        if isinstance(name, str) and img is None:
            report("path-escapes-root", rel, f"{el}.file_name {name!r} leaves the image folder; not followed",
                   element=el)
        image = layout.rel(img) if img is not None and (img.exists() or img.is_symlink()) else None
        boxes = []
        for j, a in by_image.get(im.get("id") if isinstance(im, dict) else None, []):
            ael = f"annotations[{j}]"
            bb = a.get("bbox")
            rb = RawBox(label=cat_name.get(a.get("category_id")), element=ael)
            boxes.append(rb)
            if not (isinstance(bb, list) and len(bb) == 4 and all(isinstance(v, (int, float)) for v in bb)):
                rb.drop = "annotation-malformed"
                report("annotation-malformed", rel, f"{ael}.bbox is not [x, y, w, h]: {bb!r}", element=ael,
                       image=image)
            elif not all(math.isfinite(v) for v in bb):
                rb.drop = "annotation-not-finite"
                report("annotation-not-finite", rel, f"{ael}.bbox has NaN or infinite values", element=ael,
                       image=image)
            elif rb.label is None:
                rb.drop = "class-unknown"
                report("class-unknown", rel, f"{ael}.category_id {a.get('category_id')!r} is not in categories",
                       element=ael, image=image)
            else:
                rb.x1, rb.y1, rb.x2, rb.y2 = bb[0], bb[1], bb[0] + bb[2], bb[1] + bb[3]
        size = (im.get("width"), im.get("height")) if isinstance(im, dict) else None
        size = size if size and all(isinstance(v, int) for v in size) else None
        if image is not None:
            claimed.add(image)
        yield Entry(image, rel, boxes, size)
    for img in list_images(layout.images):
        if layout.rel(img) not in claimed:
            yield Entry(layout.rel(img))
