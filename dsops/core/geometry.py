"""Box geometry on numpy arrays: the one IoU of dsops (evaluation, NMS matching, tracking, duplicates, review).

Boxes are continuous ``x1, y1, x2, y2`` (the core Box convention), one row per box.
"""
from __future__ import annotations

import numpy as np


def _as_boxes(a) -> np.ndarray:
    a = np.asarray(a)
    return (a if a.dtype.kind == "f" else a.astype(np.float64)).reshape(-1, 4)  # float32 stays float32


def _intersection(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(intersection areas (len(a), len(b)), areas of a, areas of b) of xyxy boxes."""
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0, None), axis=2)
    return inter, box_area(a), box_area(b)


def box_area(a) -> np.ndarray:
    """Areas (len(a),) of xyxy boxes."""
    a = _as_boxes(a)
    return np.prod(a[:, 2:] - a[:, :2], axis=1)


def box_iou(a, b) -> np.ndarray:
    """IoU matrix (len(a), len(b)) of xyxy boxes (arrays or sequences of 4 numbers; either side may be empty)."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter, area_a, area_b = _intersection(a, b)
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def box_coverage(a, b) -> np.ndarray:
    """Share of each box of ``a`` that lies inside each box of ``b``, (len(a), len(b)): intersection over a's area."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter, area_a, _ = _intersection(a, b)
    return inter / np.maximum(area_a[:, None], 1e-9)


def box_overlap(a, b) -> np.ndarray:
    """Intersection over the smaller box's area, (len(a), len(b)): 1 when one box lies inside the other, whatever
    their sizes (IoU would call a part-of-the-drone box inside a whole-drone box a poor match)."""
    a, b = _as_boxes(a), _as_boxes(b)
    inter, area_a, area_b = _intersection(a, b)
    return inter / np.maximum(np.minimum(area_a[:, None], area_b[None, :]), 1e-9)
