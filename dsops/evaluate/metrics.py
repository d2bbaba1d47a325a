"""COCO-protocol detection metrics on faster-coco-eval, with per-class and per-subset tables on top.

mAP@0.5 and mAP@0.5:0.95 come from faster-coco-eval's COCOeval (pycocotools' numbers to the last digit). Precision
and recall are reported at the confidence that maximises the class-mean F1 at IoU 0.5 (the operating point YOLO
trainers print), from a greedy IoU-0.5 matching of the same detections; that matching also gives per-sample
TP / FP / FN and the confusion matrix.
"""
from __future__ import annotations

import contextlib
import io

import numpy as np

from dsops.core.types import Sample
from dsops.core.geometry import box_iou
from dsops.inference import Detections

CONF_GRID = np.linspace(0, 1, 1001)


def coco_dicts(samples: list[Sample], predictions: dict[str, Detections], classes: list[str]):
    """-> (ground-truth COCO dict, list of detection dicts); image ids are the samples' positions."""
    images, anns, dets = [], [], []
    for i, s in enumerate(samples):
        images.append({"id": i, "width": s.width, "height": s.height, "file_name": s.key})
        for b in s.boxes:
            w, h = b.x2 - b.x1, b.y2 - b.y1
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": int(b.cls), "iscrowd": 0,
                         "bbox": [b.x1, b.y1, w, h], "area": w * h})
        d = predictions.get(s.key)
        if d is None:
            continue
        for (x1, y1, x2, y2), c, k in zip(d.xyxy.tolist(), d.conf.tolist(), d.cls.tolist()):
            dets.append({"image_id": i, "category_id": int(k), "bbox": [x1, y1, x2 - x1, y2 - y1],
                         "score": float(c), "area": (x2 - x1) * (y2 - y1)})
    gt = {"images": images, "annotations": anns,
          "categories": [{"id": i, "name": n} for i, n in enumerate(classes)]}
    return gt, dets


def coco_map(samples: list[Sample], predictions: dict[str, Detections], classes: list[str]) -> dict:
    """mAP50, mAP50_95 overall and per class (NaN for a class with no ground truth)."""
    from faster_coco_eval import COCO, COCOeval_faster

    gt, dets = coco_dicts(samples, predictions, classes)
    nc = len(classes)
    if not gt["annotations"]:
        return {"mAP50": float("nan"), "mAP50_95": float("nan"),
                "per_class": {c: {"mAP50": float("nan"), "mAP50_95": float("nan")} for c in classes}}
    if not dets:
        return {"mAP50": 0.0, "mAP50_95": 0.0,
                "per_class": {c: {"mAP50": 0.0, "mAP50_95": 0.0} for c in classes}}
    with contextlib.redirect_stdout(io.StringIO()):  # its progress prints; results are read from the arrays
        coco_gt = COCO(gt)
        coco_dt = coco_gt.loadRes(dets)
        ev = COCOeval_faster(coco_gt, coco_dt, iouType="bbox", print_function=lambda *a, **k: None)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    prec = np.asarray(ev.eval["precision"])  # (T iou, R recall, K class, A area, M maxdets); -1 = no gt
    cat_ids = list(ev.params.catIds)
    per_class = {}
    for k, name in enumerate(classes):
        p = prec[:, :, cat_ids.index(k), 0, -1] if k in cat_ids else np.full((1, 1), -1.0)
        valid = p > -1
        per_class[name] = {"mAP50": _mean(p[0][valid[0]]) if valid[0].any() else float("nan"),
                           "mAP50_95": _mean(p[valid]) if valid.any() else float("nan")}
    return {"mAP50": float(ev.stats[1]), "mAP50_95": float(ev.stats[0]), "per_class": per_class, "nc": nc}


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if x.size else float("nan")


def match(sample: Sample, det: Detections | None, iou: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Greedy same-class matching by descending confidence (as COCO does at one IoU threshold).

    Returns tp (N,) bool per detection, the matched gt index per detection (-1 none), and gt classes (G,)."""
    gt_xyxy = np.array([b.xyxy for b in sample.boxes], np.float32).reshape(-1, 4)
    gt_cls = np.array([b.cls for b in sample.boxes], np.int64)
    if det is None or not len(det):
        return np.zeros(0, bool), np.zeros(0, np.int64), gt_cls
    order = np.argsort(-det.conf, kind="stable")
    ious = box_iou(det.xyxy[order], gt_xyxy) if len(gt_xyxy) else np.zeros((len(order), 0))
    taken = np.zeros(len(gt_xyxy), bool)
    tp = np.zeros(len(order), bool)
    which = np.full(len(order), -1, np.int64)
    for r, j in enumerate(order):
        if not len(gt_xyxy):
            break
        cand = np.where((gt_cls == det.cls[j]) & ~taken, ious[r], -1.0)
        g = int(cand.argmax())
        if cand[g] >= iou:
            taken[g], tp[r], which[r] = True, True, g
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    return tp[inv], which[inv], gt_cls


def pr_at_max_f1(samples: list[Sample], predictions: dict[str, Detections], nc: int) -> dict:
    """Precision, recall, F1 and the confidence at the max of the class-mean F1 curve (IoU 0.5), plus PR curves."""
    confs, tps, clss, n_gt = [], [], [], np.zeros(nc, np.int64)
    for s in samples:
        d = predictions.get(s.key)
        tp, _, gt_cls = match(s, d)
        n_gt += np.bincount(gt_cls, minlength=nc)[:nc]
        if d is not None and len(d):
            confs.append(d.conf)
            tps.append(tp)
            clss.append(d.cls)
    conf = np.concatenate(confs) if confs else np.zeros(0)
    tp = np.concatenate(tps) if tps else np.zeros(0, bool)
    cls = np.concatenate(clss) if clss else np.zeros(0, np.int64)
    p_curve = np.zeros((nc, len(CONF_GRID)))
    r_curve = np.zeros((nc, len(CONF_GRID)))
    for c in range(nc):
        m = cls == c
        order = np.argsort(-conf[m], kind="stable")
        cc, t = conf[m][order], tp[m][order]
        ctp, cfp = np.cumsum(t), np.cumsum(~t)
        # detections with conf >= g are the first k of the sorted list
        k = np.searchsorted(-cc, -CONF_GRID, side="right")
        tp_at = np.where(k > 0, ctp[np.maximum(k - 1, 0)] if len(cc) else 0, 0)
        fp_at = np.where(k > 0, cfp[np.maximum(k - 1, 0)] if len(cc) else 0, 0)
        if not len(cc):  # a class never predicted has precision 0 (not the empty-set 1), as the reference reports
            continue
        p_curve[c] = np.where(tp_at + fp_at > 0, tp_at / np.maximum(tp_at + fp_at, 1), 1.0)
        r_curve[c] = tp_at / max(n_gt[c], 1)
    present = n_gt > 0
    f1 = 2 * p_curve * r_curve / np.maximum(p_curve + r_curve, 1e-16)
    mean_f1 = f1[present].mean(0) if present.any() else np.zeros(len(CONF_GRID))
    i = int(mean_f1.argmax())
    return {"precision": float(p_curve[present, i].mean()) if present.any() else 0.0,
            "recall": float(r_curve[present, i].mean()) if present.any() else 0.0,
            "f1": float(mean_f1[i]), "conf": float(CONF_GRID[i]),
            "per_class": {c: (float(p_curve[c, i]), float(r_curve[c, i])) for c in range(nc)},
            "curves": {"conf": CONF_GRID, "precision": p_curve, "recall": r_curve, "f1": f1, "n_gt": n_gt}}


def confusion_matrix(samples: list[Sample], predictions: dict[str, Detections], nc: int, conf: float,
                     iou: float = 0.5) -> np.ndarray:
    """(nc + 1, nc + 1) counts, rows predicted, columns true; the last row/column is background."""
    cm = np.zeros((nc + 1, nc + 1), np.int64)
    for s in samples:
        d = predictions.get(s.key)
        gt_xyxy = np.array([b.xyxy for b in s.boxes], np.float32).reshape(-1, 4)
        gt_cls = np.array([b.cls for b in s.boxes], np.int64)
        keep = d.conf >= conf if d is not None else np.zeros(0, bool)
        dx, dc = (d.xyxy[keep], d.cls[keep]) if d is not None else (np.zeros((0, 4)), np.zeros(0, np.int64))
        seen_gt, seen_det = np.zeros(len(gt_cls), bool), np.zeros(len(dc), bool)
        if len(dc) and len(gt_cls):
            ious = box_iou(dx, gt_xyxy)
            pairs = np.argwhere(ious >= iou)
            pairs = pairs[np.argsort(-ious[pairs[:, 0], pairs[:, 1]], kind="stable")]
            for di, gi in pairs:  # best-IoU pairs first, one-to-one, class-agnostic
                if not seen_det[di] and not seen_gt[gi]:
                    seen_det[di] = seen_gt[gi] = True
                    cm[dc[di], gt_cls[gi]] += 1
        for gi in np.where(~seen_gt)[0]:
            cm[nc, gt_cls[gi]] += 1
        for di in np.where(~seen_det)[0]:
            cm[dc[di], nc] += 1
    return cm


def evaluate(samples: list[Sample], predictions: dict[str, Detections], classes: list[str],
             subsets: bool = True) -> dict:
    """The evaluation summary of ``predictions`` (key -> Detections, original pixels) against ``samples``.

    -> {"mAP50", "mAP50_95", "precision", "recall", "f1", "conf", "images", "instances",
        "per_class": {name: {...}}, "per_subset": {subset: {...}}}
    """
    nc = len(classes)
    out = _summary(samples, predictions, classes)
    if subsets:
        out["per_subset"] = {}
        for sub in sorted({s.subset for s in samples if s.subset}):
            part = [s for s in samples if s.subset == sub]
            res = _summary(part, predictions, classes)
            out["per_subset"][sub] = {k: res[k] for k in ("mAP50", "mAP50_95", "precision", "recall", "f1",
                                                           "images", "instances")}
    out["nc"] = nc
    return out


def _summary(samples: list[Sample], predictions: dict[str, Detections], classes: list[str]) -> dict:
    nc = len(classes)
    cm = coco_map(samples, predictions, classes)
    pr = pr_at_max_f1(samples, predictions, nc)
    n_gt = pr["curves"]["n_gt"]
    per_class = {name: {"mAP50": cm["per_class"][name]["mAP50"], "mAP50_95": cm["per_class"][name]["mAP50_95"],
                        "precision": pr["per_class"][k][0], "recall": pr["per_class"][k][1],
                        "instances": int(n_gt[k])} for k, name in enumerate(classes)}
    return {"mAP50": cm["mAP50"], "mAP50_95": cm["mAP50_95"], "precision": pr["precision"], "recall": pr["recall"],
            "f1": pr["f1"], "conf": pr["conf"], "images": len(samples), "instances": int(n_gt.sum()),
            "per_class": per_class}


def fitness(metrics: dict) -> float:
    """Checkpoint selection: 0.1 mAP50 + 0.9 mAP50-95 (NaN counts as 0)."""
    m50, m = metrics.get("mAP50", 0.0), metrics.get("mAP50_95", 0.0)
    return 0.1 * (0.0 if m50 != m50 else m50) + 0.9 * (0.0 if m != m else m)
