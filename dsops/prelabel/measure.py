"""How much of a person's labelling a model's pre-labels would save, measured on a set that is labelled already.

Each image is pre-labelled as `dsops prelabel` would (the same backend, threshold and LabelImg integer corners),
then its pre-labels are matched to the set's own boxes: pairs with IoU >= 0.5, greedily by IoU, whatever the
class. Per true box: **ok** (same class, IoU >= 0.9: nothing to do), **move** (same class, 0.5 <= IoU < 0.9: drag
a corner), **relabel** (IoU >= 0.5, another class), **missed** (no pre-label: draw it). A pre-label left over is
**false** (delete it). An image is **untouched** when all its true boxes are ok and it has no false box: a person
only looks at it (and presses Verify).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dsops.core.errors import UsageError
from dsops.core.geometry import box_iou
from dsops.core.progress import progress_bar

OK_IOU = 0.9
MATCH_IOU = 0.5
KINDS = ("ok", "move", "relabel", "missed")


@dataclass
class Tally:
    conf: float
    boxes: dict = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    false: int = 0
    predicted: int = 0
    images: int = 0
    untouched: int = 0
    ious: list = field(default_factory=list)   # IoU of every matched pair of the same class

    def to_dict(self) -> dict:
        truth = sum(self.boxes.values())
        share = {k: v / truth if truth else 0.0 for k, v in self.boxes.items()}
        return {"conf": self.conf, "true_boxes": truth, "predicted_boxes": self.predicted, "counts": dict(self.boxes),
                "false": self.false, "share": share, "false_share_of_predicted":
                self.false / self.predicted if self.predicted else 0.0, "images": self.images,
                "untouched_images": self.untouched,
                "untouched_share": self.untouched / self.images if self.images else 0.0,
                "corrections_per_image": (truth - self.boxes["ok"] + self.false) / self.images if self.images else 0.0,
                "median_iou_matched": float(np.median(self.ious)) if self.ious else None}


def classify(truth_xyxy: np.ndarray, truth_cls: list[str], pred_xyxy: np.ndarray, pred_cls: list[str],
             ious_out: list | None = None):
    """-> (kind per true box, number of false pre-labels); ``ious_out`` collects the IoU of same-class pairs."""
    kinds = ["missed"] * len(truth_cls)
    if len(truth_cls) and len(pred_cls):
        ious = box_iou(truth_xyxy, pred_xyxy)
        used_t, used_p = set(), set()
        for t, p in sorted(zip(*np.nonzero(ious >= MATCH_IOU)), key=lambda tp: -ious[tp[0], tp[1]]):
            if t in used_t or p in used_p:
                continue
            used_t.add(t)
            used_p.add(p)
            kinds[t] = ("ok" if ious[t, p] >= OK_IOU else "move") if truth_cls[t] == pred_cls[p] else "relabel"
            if ious_out is not None and kinds[t] != "relabel":
                ious_out.append(float(ious[t, p]))
        false = len(pred_cls) - len(used_p)
    else:
        false = len(pred_cls)
    return kinds, false


def load_dataset(dataset: str | os.PathLike, *, split: str | None = None, images: str | None = None,
                 fmt: str = "auto", classes: str | None = None, class_map=None):
    """A manifest (.jsonl; its ``split`` if given, else its test split when it has one, else all) or any folder /
    file ingest reads (LabelImg VOC / YOLO / CreateML, Ultralytics, ...) -> (manifest, samples, what was used)."""
    from dsops.core.manifest import Manifest

    p = Path(dataset)
    if p.is_file() and p.suffix == ".jsonl":
        m = Manifest.read(p)
        if split is None and any(s.split == "test" for s in m.samples):
            split = "test"
        samples = m.select(split=split) if split else list(m.samples)
        return m, samples, f"manifest {m.name} {m.version[:12]}" + (f", split {split}" if split else "")
    if not p.exists():
        raise UsageError("dataset not found", file=str(p), fix="pass a manifest .jsonl or a labelled folder")
    from dsops.ingest import SourceSpec, ingest

    m, report = ingest([SourceSpec(str(p), fmt, images=images, classes=classes)], name=p.name,
                       class_map=class_map, progress=False)
    if not m.samples:
        raise UsageError("no image was accepted", file=str(p), fix="check it with `dsops ingest`")
    samples = m.select(split=split) if split else list(m.samples)
    accepted = report.counts()["images"]["accepted"]
    return m, samples, f"folder {p} ({accepted} images)" + (f", split {split}" if split else "")


def measure(backend, manifest, samples, *, confs=(0.25,), iou: float = 0.7, max_det: int = 100, class_map=None,
            progress: bool = False) -> dict:
    """Pre-label every sample as if unlabelled; one Tally per threshold in ``confs`` (one inference per image at
    the lowest)."""
    from dsops.core.image import read_image
    from dsops.ingest.classmap import DROP
    from dsops.prelabel.writer import labelimg_corners

    names = []
    for n in backend.names:
        m = class_map.apply(n) if class_map is not None else n
        names.append(None if m is DROP else m)
    unknown = sorted({n for n in names if n is not None and n not in manifest.classes})
    tallies = [Tally(c) for c in sorted(confs)]
    lo = min(confs)
    it = progress_bar(samples, desc="prelabel benchmark", unit="img", enabled=progress, leave=True)
    t0 = time.perf_counter()
    for s in it:
        rgb = read_image(manifest.image_path(s))
        dets = backend.detect(rgb, conf=lo, iou=iou, max_det=max_det)
        truth = np.array([b.xyxy for b in s.boxes], np.float64).reshape(-1, 4)
        tcls = [manifest.classes[b.cls] for b in s.boxes]
        rows = []
        for xyxy, score, c in zip(dets.xyxy.tolist(), dets.conf.tolist(), dets.cls.tolist()):
            corners = labelimg_corners(xyxy, s.width, s.height)
            if names[int(c)] is not None and corners is not None:
                rows.append((score, corners, names[int(c)]))
        for t in tallies:
            kept = [r for r in rows if r[0] >= t.conf]
            pxy = np.array([r[1] for r in kept], np.float64).reshape(-1, 4)
            kinds, false = classify(truth, tcls, pxy, [r[2] for r in kept], t.ious)
            for k in kinds:
                t.boxes[k] += 1
            t.false += false
            t.predicted += len(kept)
            t.images += 1
            t.untouched += all(k == "ok" for k in kinds) and false == 0
    dt = time.perf_counter() - t0
    return {"images": len(samples), "model_classes": backend.names, "classes_not_in_dataset": unknown,
            "seconds": round(dt, 2), "by_conf": [t.to_dict() for t in tallies]}


def table(result: dict) -> str:
    """The correction table, one row per threshold (Markdown)."""
    out = ["| conf | true boxes | ok (IoU >= 0.9) | move (0.5-0.9) | relabel | missed | false (of pre-labels) | "
           "untouched images | corrections / image | median IoU (matched) |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in result["by_conf"]:
        c, sh = r["counts"], r["share"]
        out.append(f"| {r['conf']:g} | {r['true_boxes']} | {c['ok']} ({sh['ok']:.1%}) | {c['move']} ({sh['move']:.1%}) "
                   f"| {c['relabel']} ({sh['relabel']:.1%}) | {c['missed']} ({sh['missed']:.1%}) | {r['false']} "
                   f"({r['false_share_of_predicted']:.1%}) | {r['untouched_images']}/{r['images']} "
                   f"({r['untouched_share']:.1%}) | {r['corrections_per_image']:.2f} | "
                   + ("-" if r["median_iou_matched"] is None else f"{r['median_iou_matched']:.3f}") + " |")
    return "\n".join(out)
