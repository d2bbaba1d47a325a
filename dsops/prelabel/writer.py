"""`dsops prelabel`: a detector's boxes written as the LabelImg files a person would have saved.

For every image without an annotation the writer runs the model (any backend of dsops.inference: a run
folder or .pt, an .onnx, an .rknn on the board), rounds each box to the integer corners LabelImg itself stores
(nearest pixel, inside the image, xmin / ymin >= 1, the rule LabelImg applies on save), and writes the file with
the byte-exact LabelImg writers of dsops.formats; LabelImg opens it with the boxes drawn and, saved unchanged,
writes the same bytes back. An image the model finds nothing in gets the empty file LabelImg writes for an image
saved without boxes. An image that already has an annotation file (of any LabelImg format, in the output folder
or beside the image) is skipped and reported: nothing is ever overwritten. The sidecar records what was written.
"""
from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

from dsops.core.errors import UsageError
from dsops.core.io import sha256_bytes, sha256_file
from dsops.core.progress import progress_bar
from dsops.core.types import Box
from dsops.formats import createml, voc, yolo
from dsops.formats.base import is_image_name, list_images
from dsops.formats import prelabel_sidecar as sidecar

FORMATS = {"voc": voc, "yolo": yolo, "createml": createml}   # LabelImg's three save formats
LABELIMG_SUFFIXES = tuple(m.SUFFIX for m in FORMATS.values())


def list_inputs(images: str | os.PathLike) -> list[Path]:
    p = Path(images)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise UsageError("images not found", file=str(p), fix="pass a folder of images or one image")
    files = [f for f in list_images(p) if is_image_name(f.name)]
    if not files:
        raise UsageError("no images in the folder", file=str(p), fix="expected .jpg, .jpeg, .png or .bmp files")
    return files


def labelimg_corners(xyxy, width: int, height: int) -> tuple[int, int, int, int] | None:
    """The integer box LabelImg would store for these float corners; None when nothing of it is left."""
    x1, y1, x2, y2 = (float(v) for v in xyxy)
    x1, x2 = (min(max(int(round(v)), 0), int(width)) for v in (x1, x2))
    y1, y2 = (min(max(int(round(v)), 0), int(height)) for v in (y1, y2))
    x1, y1 = max(x1, 1), max(y1, 1)    # LabelFile.convert_points_to_bnd_box
    if x2 <= x1 or y2 <= y1:
        return None
    return x1, y1, x2, y2


def existing_annotation(image: Path, out_dir: Path, fmt: str) -> Path | None:
    """An annotation this image already has: the file this format would write, or any LabelImg file of its name in
    the output folder or beside the image."""
    stem = image.stem
    first = out_dir / (stem + FORMATS[fmt].SUFFIX)
    for cand in [first] + [d / (stem + s) for d in dict.fromkeys((out_dir, image.parent)) for s in LABELIMG_SUFFIXES]:
        if cand.name == yolo.CLASSES_FILE:
            continue
        if cand.exists() or cand.is_symlink():
            return cand
    return None


def _rel_or_abs(path: Path, base: Path) -> str:
    a, b = os.path.abspath(path), os.path.abspath(base)
    rel = os.path.relpath(a, b)
    return Path(rel).as_posix() if not rel.startswith("..") else Path(a).as_posix()


def _yolo_classes(out_dir: Path, wanted: list[str]) -> tuple[list[str], bool]:
    """classes.txt's names (kept in their order: older files use those ids) with the missing ones appended."""
    path = out_dir / yolo.CLASSES_FILE
    have = yolo.read_classes(path) if path.is_file() else []
    names = have + [n for n in wanted if n not in have]
    return names, names != have


def prelabel(images: str | os.PathLike, model: str | os.PathLike, fmt: str, out_dir: str | os.PathLike, *,
             conf: float = 0.25, iou: float = 0.7, max_det: int = 100, imgsz: int | None = None,
             class_map=None, sidecar_path: str | os.PathLike | None = None, backend=None,
             progress: bool = False, voc_path_dir: str | os.PathLike | None = None) -> dict:
    """Write one LabelImg ``fmt`` file per unannotated image of ``images`` into ``out_dir``; returns a summary
    (written / skipped files, box counts, the sidecar path). ``class_map``: a dsops.ingest.ClassMap applied to the
    model's class names (a dropped class writes no box). ``backend``: an already loaded detector (tests, loops).
    ``voc_path_dir``: the folder VOC's ``<path>`` names for the image (default: where it is; a pipeline stage
    writes in a staging folder and names the final one)."""
    from dsops.core.image import ImageError, decode, read_bytes
    from dsops.inference import load_backend, model_file
    from dsops.ingest.classmap import DROP

    if fmt not in FORMATS:
        raise UsageError(f"unknown format {fmt!r}", fix=f"use one of {', '.join(FORMATS)} (LabelImg's save formats)")
    files = list_inputs(images)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    side_path = Path(sidecar_path) if sidecar_path else out / sidecar.SIDECAR_NAME
    side_dir = side_path.parent
    doc = sidecar.load_or_empty(side_path)
    model_path = model_file(model)
    if backend is None:
        backend = load_backend(model_path, imgsz)
    names = list(backend.names)
    if not names:
        raise UsageError("the model carries no class names", file=str(model_path),
                         fix="export it with dsops (its metadata holds the names), or pass a .pt checkpoint")
    mapped = {}
    for n in names:
        m = class_map.apply(n) if class_map is not None else n
        mapped[n] = None if m is DROP else m
    written_names = list(dict.fromkeys(m for m in mapped.values() if m is not None))
    model_sha = sha256_file(model_path)
    model_id = model_sha[:12]
    doc["models"][model_id] = {"path": str(model_path), "sha256": model_sha, "backend": backend.kind,
                               "names": names, "imgsz": list(backend.imgsz), "conf": conf, "iou": iou,
                               "class_map": class_map.to_dict() if class_map is not None else None}
    classes, classes_changed = written_names, False
    if fmt == "yolo":  # names missing from classes.txt are appended (older files keep their ids)
        classes, classes_changed = _yolo_classes(out, written_names)
    written, skipped, n_boxes, n_empty = [], [], 0, 0
    it = progress_bar(files, desc="prelabel", unit="img", enabled=progress, leave=True)
    try:  # whatever is written is recorded, also when a later image fails
        for img_path in it:
            have = existing_annotation(img_path, out, fmt)
            if have is not None:
                skipped.append({"image": str(img_path), "annotation": str(have), "reason": "annotation exists"})
                continue
            try:
                data = read_bytes(img_path)
            except ImageError as e:
                skipped.append({"image": str(img_path), "annotation": None, "reason": f"{e.code}: {e.args[0] if e.args else e}"})
                continue
            rgb = decode(data).pixels
            if rgb is None:
                skipped.append({"image": str(img_path), "annotation": None, "reason": "image does not decode"})
                continue
            H, W = rgb.shape[:2]
            dets = backend.detect(rgb, conf=conf, iou=iou, max_det=max_det)
            boxes, records = [], []
            for xyxy, score, c in zip(dets.xyxy.tolist(), dets.conf.tolist(), dets.cls.tolist()):
                model_label = names[int(c)]
                label = mapped[model_label]
                corners = labelimg_corners(xyxy, W, H)
                # two detections can round (or clip to the frame) to the same corners: write that box once, as
                # ingest would drop the copy (box-duplicate) and the file would say less than the sidecar
                if label is None or corners is None or any(r["label"] == label and r["xyxy"] == list(corners)
                                                           for r in records):
                    continue
                boxes.append(Box(classes.index(label), *corners))
                rec = {"label": label, "xyxy": list(corners), "model_xyxy": [round(float(v), 3) for v in xyxy],
                       "score": round(float(score), 5), "model": model_id}
                if label != model_label:
                    rec["model_label"] = model_label
                records.append(rec)
            ann = out / (img_path.stem + FORMATS[fmt].SUFFIX)
            payload = _file_bytes(fmt, img_path, W, H, boxes, classes, voc_path_dir)
            _write(ann, payload)
            doc["files"][_rel_or_abs(ann, side_dir)] = {
                "image": _rel_or_abs(img_path, side_dir), "image_sha256": sha256_bytes(data), "width": int(W),
                "height": int(H), "format": fmt, "annotation_sha256": sha256_bytes(payload), "model": model_id,
                "created": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(), "boxes": records}
            written.append(str(ann))
            n_boxes += len(boxes)
            n_empty += not boxes
    finally:
        if written and classes_changed:
            yolo.write_classes(out / yolo.CLASSES_FILE, classes)
        if written:
            sidecar.write(side_path, doc)
    return {"format": fmt, "out": str(out), "sidecar": str(side_path) if written else None, "model": model_id,
            "classes": classes, "images": len(files), "written": written, "skipped": skipped, "boxes": n_boxes,
            "empty": n_empty, "conf": conf}


def _file_bytes(fmt: str, image: Path, W: int, H: int, boxes: list[Box], classes: list[str],
                voc_path_dir=None) -> bytes:
    if fmt == "voc":
        from dsops.formats.export import image_depth

        shown = Path(os.path.abspath(voc_path_dir)) / image.name if voc_path_dir else Path(os.path.abspath(image))
        return voc.to_bytes(filename=image.name, width=W, height=H, depth=image_depth(image), boxes=boxes,
                            classes=classes, folder=shown.parent.name, path=str(shown))
    if fmt == "yolo":
        return yolo.to_text(boxes, W, H, labelimg_ints=True).encode("utf-8")
    return createml.to_text([createml.item(image.name, boxes, classes)]).encode("utf-8")


def _write(path: Path, payload: bytes) -> None:
    """Create ``path`` with ``payload``; never replaces a file that appeared meanwhile (O_EXCL)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(payload)
