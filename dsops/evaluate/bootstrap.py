"""Paired bootstrap of a mAP50 difference between two sets of detections on the same images.

Comparing an INT8 model with its FP32 original on N test images, the question is whether a difference in mAP50 is
the model's or the draw of test images'. Resampling the *images* with replacement, the same draw for both models
(paired), and recomputing both mAP50s gives the distribution of the difference; its percentiles are the interval.

mAP50 is recomputed here, not by faster-coco-eval (one call per resample would take minutes): the COCO protocol at
IoU 0.5, area "all", 100 detections per image and class, 101-point interpolated precision, mean over classes with
ground truth. A resampled image that is drawn k times counts k times in every cumulative sum. With every image drawn
once it equals faster-coco-eval's mAP50 (tests/evaluate/test_bootstrap.py checks that).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsops.core.types import Sample
from dsops.evaluate.metrics import match
from dsops.inference import Detections

REC_THRS = np.linspace(0.0, 1.0, 101)
MAX_DETS = 100  # COCO's maxDets for AP50
CHUNK = 64      # resamples per vectorised block (bounds memory: CHUNK x detections of one class)


@dataclass
class ClassTable:
    """One class's detections over all images, sorted as COCO sorts them (score descending, stable)."""

    image: np.ndarray   # (D,) image index of each detection
    tp: np.ndarray      # (D,) float 1.0 / 0.0: matched at IoU 0.5


@dataclass
class MatchTable:
    classes: list[ClassTable]
    n_gt: np.ndarray    # (images, nc) ground-truth boxes per image and class


def match_table(samples: list[Sample], predictions: dict[str, Detections], nc: int) -> MatchTable:
    """Match every image's detections once (COCO's per-image, per-class greedy matching at IoU 0.5)."""
    n_gt = np.zeros((len(samples), nc), np.float64)
    per_class: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in range(nc)]
    for i, s in enumerate(samples):
        for b in s.boxes:
            n_gt[i, b.cls] += 1
        d = predictions.get(s.key)
        if d is None or not len(d):
            continue
        for c in range(nc):
            m = np.flatnonzero(d.cls == c)
            if not len(m):
                continue
            m = m[np.argsort(-d.conf[m], kind="mergesort")][:MAX_DETS]
            tp, _, _ = match(s, Detections(d.xyxy[m], d.conf[m], d.cls[m]))
            per_class[c].append((np.full(len(m), i), d.conf[m].astype(np.float64), tp.astype(np.float64)))
    tables = []
    for parts in per_class:
        if not parts:
            tables.append(ClassTable(np.zeros(0, np.int64), np.zeros(0)))
            continue
        img, conf, tp = (np.concatenate(x) for x in zip(*parts))
        order = np.argsort(-conf, kind="mergesort")
        tables.append(ClassTable(img[order], tp[order]))
    return MatchTable(tables, n_gt)


def weighted_map50(table: MatchTable, weights: np.ndarray) -> np.ndarray:
    """mAP50 under image weights ``(B, images)`` (how often each image is drawn) -> ``(B,)``; NaN where no class
    has ground truth in the draw."""
    weights = np.atleast_2d(np.asarray(weights, np.float64))
    B = len(weights)
    gt = weights @ table.n_gt                            # (B, nc)
    ap = np.full(gt.shape, np.nan)
    for c, ct in enumerate(table.classes):
        has = gt[:, c] > 0
        ap[has, c] = 0.0
        if not len(ct.tp) or not has.any():
            continue
        w = weights[:, ct.image]                         # (B, D)
        ctp = np.cumsum(w * ct.tp, axis=1)
        cfp = np.cumsum(w * (1.0 - ct.tp), axis=1)
        denom = ctp + cfp
        prec = np.divide(ctp, denom, out=np.zeros_like(ctp), where=denom > 0)
        env = np.maximum.accumulate(prec[:, ::-1], axis=1)[:, ::-1]
        for b in np.flatnonzero(has):
            rec = ctp[b] / gt[b, c]
            idx = np.searchsorted(rec, REC_THRS, side="left")
            ok = idx < len(rec)
            ap[b, c] = float(env[b, idx[ok]].sum()) / len(REC_THRS)
    with np.errstate(invalid="ignore"):
        counted = np.isfinite(ap).sum(1)
        return np.where(counted > 0, np.nansum(ap, 1) / np.maximum(counted, 1), np.nan)


def paired_delta_map50(samples: list[Sample], reference: dict[str, Detections], other: dict[str, Detections],
                       nc: int, *, resamples: int = 1000, level: float = 0.95, seed: int = 0) -> dict:
    """The paired bootstrap interval of ``mAP50(other) - mAP50(reference)``, in points (0-100).

    -> {"delta", "low", "high", "level", "resamples", "images"}; ``delta`` is this module's point value (equal to
    the COCO one), ``low``/``high`` the ``level`` percentile interval."""
    ta, tb = match_table(samples, reference, nc), match_table(samples, other, nc)
    n = len(samples)
    ones = np.ones((1, n))
    point = float(weighted_map50(tb, ones)[0] - weighted_map50(ta, ones)[0])
    rng = np.random.default_rng(seed)
    deltas = []
    for start in range(0, resamples, CHUNK):
        b = min(CHUNK, resamples - start)
        w = np.stack([np.bincount(rng.integers(0, n, n), minlength=n) for _ in range(b)]).astype(np.float64)
        deltas.append(weighted_map50(tb, w) - weighted_map50(ta, w))
    d = np.concatenate(deltas)
    d = d[np.isfinite(d)]
    alpha = (1.0 - level) / 2
    low, high = (np.quantile(d, [alpha, 1 - alpha]) if len(d) else (np.nan, np.nan))
    return {"delta": round(100 * point, 3), "low": round(100 * float(low), 3), "high": round(100 * float(high), 3),
            "level": level, "resamples": int(len(d)), "images": n}
