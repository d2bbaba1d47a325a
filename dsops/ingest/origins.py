"""Re-ingest of pre-labelled files: each box's origin, told from the sidecar (dsops.formats.prelabel_sidecar).

Per annotation file the sidecar knows, against what the file holds now:

- a box identical to one written (same label, same corners to 0.05 px, not made difficult): ``source: model``;
  ``reviewed`` when the file's bytes changed (a person saved it) or LabelImg's Verify marked it (which saves
  it too): the person saw that box and kept it;
- a box overlapping a written one left unmatched (IoU >= 0.3, greedy by IoU) but moved, resized, relabelled or
  made difficult: ``model-edited`` (it keeps the model's score);
- any other box: ``human``; a written box with no counterpart: deleted (counted, per file and in total).

The sample is tagged ``prelabel:reviewed`` or ``prelabel:unreviewed`` (the file is byte for byte what dsops wrote:
nobody saved it; an image the model found nothing in and nobody opened is unreviewed too, so training can leave it
out). LabelImg writes the same bytes when a file is saved without a change; in VOC and CreateML its Verify button
(Space) marks the file, in YOLO (which has no verified flag) only a change can show that a person looked.
Boxes in files the sidecar does not know are ``human``. A file whose image changed since pre-labelling is not
matched (its boxes are ``human``) and counted as ``image_changed``.
"""
from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np

from dsops.core.geometry import box_iou
from dsops.core.io import sha256_file
from dsops.core.types import Box, Sample
from dsops.formats import prelabel_sidecar as sidecar

TAG_REVIEWED = "prelabel:reviewed"
TAG_UNREVIEWED = "prelabel:unreviewed"
EDIT_IOU = 0.3
SAME_PX = 0.05


def match_boxes(current: list[tuple[str, tuple, bool]], written: list[dict]):
    """current: (label, xyxy, difficult) per box now in the file; written: the sidecar's boxes.
    -> (per current box: (kind, written index or None)), indices of written boxes deleted)."""
    result: list = [None] * len(current)
    free_w = set(range(len(written)))
    for i, (label, xyxy, difficult) in enumerate(current):
        for j in sorted(free_w):
            w = written[j]
            if not difficult and w["label"] == label and all(abs(a - b) <= SAME_PX for a, b in zip(xyxy, w["xyxy"])):
                result[i] = ("model", j)
                free_w.discard(j)
                break
    left_c = [i for i in range(len(current)) if result[i] is None]
    left_w = sorted(free_w)
    ious = box_iou([current[i][1] for i in left_c], [written[j]["xyxy"] for j in left_w])
    pairs = sorted(((ious[a, b], a, b) for a in range(len(left_c)) for b in range(len(left_w))
                    if ious[a, b] >= EDIT_IOU), reverse=True)
    used_c, used_w = set(), set()
    for _, a, b in pairs:
        if a in used_c or b in used_w:
            continue
        used_c.add(a)
        used_w.add(b)
        result[left_c[a]] = ("model-edited", left_w[b])
        free_w.discard(left_w[b])
    for i in range(len(current)):
        if result[i] is None:
            result[i] = ("human", None)
    return result, sorted(free_w)


def _verified(path: Path) -> bool:
    """LabelImg's Verify flag (VOC ``<annotation verified="yes">``, CreateML ``"verified": true``)."""
    try:
        head = path.read_bytes()[:4096]
    except OSError:
        return False
    return b'<annotation verified="yes">' in head or b'"verified": true' in head


def apply(samples: list[Sample], sources: dict, classes: list[str], class_map=None) -> tuple[list[Sample], dict]:
    """``sources``: source name -> its Layout. Samples of sources that have a sidecar get box origins and a review
    tag; returns the new samples and the tallies (manifest ``meta.review``; None-free, empty when no sidecar)."""
    from dsops.ingest.classmap import DROP

    found = {}
    for name, layout in sources.items():
        folders = [layout.annotations if layout.annotations.is_dir() else layout.annotations.parent, layout.images]
        path = sidecar.find(folders)
        if path is not None:
            found[name] = (path, sidecar.load(path))
    if not found:
        return samples, {}
    tally: Counter = Counter()
    seen_files: dict[str, set] = {name: set() for name in found}
    deleted: list[dict] = []
    out = []

    def mapped(label):
        if class_map is None:
            return label
        m = class_map.apply(label)
        return None if m is DROP else m

    for s in samples:
        if s.source not in found:
            out.append(s)
            continue
        side_path, doc = found[s.source]
        layout = sources[s.source]
        entry, key = None, None
        if s.annotation:
            key = Path(os.path.relpath(layout.root / s.annotation, side_path.parent)).as_posix()
            entry = doc["files"].get(key)
        if entry is None:
            tally["boxes_human_other"] += len(s.boxes)
            out.append(s.replace(boxes=[_with(b, "human") for b in s.boxes]))
            continue
        seen_files[s.source].add(key)
        if entry["image_sha256"] != s.sha256:
            tally["image_changed"] += 1
            tally["boxes_human"] += len(s.boxes)
            out.append(s.replace(boxes=[_with(b, "human") for b in s.boxes]))
            continue
        ann_path = layout.root / s.annotation
        reviewed = sha256_file(ann_path) != entry["annotation_sha256"] or _verified(ann_path)
        tally["files_reviewed" if reviewed else "files_unreviewed"] += 1
        written = [dict(w, label=mapped(w["label"])) for w in entry["boxes"]]
        written = [w for w in written if w["label"] is not None]
        current = [(classes[b.cls], b.xyxy, b.difficult) for b in s.boxes]
        kinds, gone = match_boxes(current, written)
        boxes = []
        for b, (kind, j) in zip(s.boxes, kinds):
            score = written[j]["score"] if j is not None else None
            if kind == "model":
                tally["boxes_accepted" if reviewed else "boxes_model"] += 1
                boxes.append(_with(b, "model", score, reviewed))
            else:
                tally["boxes_" + kind.replace("-", "_")] += 1
                boxes.append(_with(b, kind, score, kind == "model-edited"))
        tally["boxes_deleted"] += len(gone)
        for j in gone:
            deleted.append({"source": s.source, "annotation": s.annotation, "label": written[j]["label"],
                            "xyxy": written[j]["xyxy"], "score": written[j]["score"]})
        tag = TAG_REVIEWED if reviewed else TAG_UNREVIEWED
        tags = [t for t in s.tags if t not in (TAG_REVIEWED, TAG_UNREVIEWED)] + [tag]
        out.append(s.replace(boxes=boxes, tags=tags))
    for name, (side_path, doc) in found.items():
        missing = sorted(set(doc["files"]) - seen_files[name])
        tally["files_missing"] += len(missing)
        for key in missing:
            n = len(doc["files"][key]["boxes"])
            tally["boxes_in_missing_files"] += n
    counts = {k: tally.get(k, 0) for k in ("files_reviewed", "files_unreviewed", "files_missing", "image_changed",
                                           "boxes_model", "boxes_accepted", "boxes_model_edited", "boxes_human",
                                           "boxes_deleted", "boxes_in_missing_files", "boxes_human_other")}
    return out, {"sidecars": {name: str(p) for name, (p, _) in found.items()}, "counts": counts,
                 "deleted": deleted}


def _with(b: Box, source: str, score: float | None = None, reviewed: bool = False) -> Box:
    from dataclasses import replace

    return replace(b, source=source, score=score, reviewed=reviewed)


def summary_line(c: dict) -> str:
    line = (f"pre-labelled files: {c['files_reviewed']} reviewed, {c['files_unreviewed']} unreviewed"
            f"{', %d missing' % c['files_missing'] if c['files_missing'] else ''}; model boxes: "
            f"{c['boxes_model']} unreviewed, {c['boxes_accepted']} accepted, {c['boxes_model_edited']} edited, "
            f"{c['boxes_deleted']} deleted; {c['boxes_human']} drawn by a person")
    if c["image_changed"]:
        line += f"; {c['image_changed']} images changed since pre-labelling (not matched)"
    return line


def unreviewed(sample: Sample) -> bool:
    """A pre-labelled image nobody has reviewed: its boxes are the model's guesses (train-config
    ``exclude_unreviewed``)."""
    return TAG_UNREVIEWED in sample.tags or any(b.source == "model" and not b.reviewed for b in sample.boxes)


ORIGIN_COLUMNS = ("human", "model, accepted", "model, unreviewed", "model-edited", "no origin recorded")


def origin_counts(samples) -> dict | None:
    """Per split: box counts by origin and pre-labelled images reviewed / unreviewed (for the data card); None
    when no sample went through pre-labelling."""
    rows: dict = {}
    any_origin = False
    for s in samples:
        r = rows.setdefault(s.split, {"boxes": dict.fromkeys(ORIGIN_COLUMNS, 0), "reviewed": 0, "unreviewed": 0})
        r["reviewed"] += TAG_REVIEWED in s.tags
        r["unreviewed"] += TAG_UNREVIEWED in s.tags
        any_origin |= TAG_REVIEWED in s.tags or TAG_UNREVIEWED in s.tags
        for b in s.boxes:
            any_origin |= b.source is not None
            key = {"human": "human", "model-edited": "model-edited", None: "no origin recorded"}.get(b.source)
            if key is None:
                key = "model, accepted" if b.reviewed else "model, unreviewed"
            r["boxes"][key] += 1
    return rows if any_origin else None


def certainty(sample: Sample) -> float | None:
    """How sure the model was of a pre-labelled image: its lowest model-box score (0 for a pre-labelled image the
    model found nothing in: a missed drone is the costliest error); None when the image was not pre-labelled.
    `dsops view` shows unreviewed images in this order, least certain first."""
    scores = [b.score for b in sample.boxes if b.source in ("model", "model-edited") and b.score is not None]
    if scores:
        return float(min(scores))
    return 0.0 if TAG_UNREVIEWED in sample.tags or TAG_REVIEWED in sample.tags else None


def accept_reviewed_tag(sample: Sample) -> tuple[Sample, bool]:
    """Review in FiftyOne's App: a person who checked a pre-labelled image there tags it ``prelabel:reviewed``;
    `dsops tags pull` then marks its model boxes accepted (``reviewed``) and drops ``prelabel:unreviewed``.
    Returns (sample, whether it changed). Boxes moved or deleted need LabelImg (the App shows, it does not edit)."""
    if TAG_REVIEWED not in sample.tags:
        return sample, False
    pending = TAG_UNREVIEWED in sample.tags or any(b.source == "model" and not b.reviewed for b in sample.boxes)
    if not pending:
        return sample, False
    boxes = [_with(b, b.source, b.score, True) if b.source == "model" else b for b in sample.boxes]
    return sample.replace(boxes=boxes, tags=[t for t in sample.tags if t != TAG_UNREVIEWED]), True
