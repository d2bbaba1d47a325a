"""Geometry for training images: scale the long side to ``imgsz``, pad to a square, move the boxes along.

Inference uses ``dsops.inference.letterbox`` (same rule: scale to fit, gray 114, centred); this is the training-side
twin that also carries the boxes, so the network sees the same framing in training and in deployment.
"""
from __future__ import annotations

import cv2
import numpy as np

PAD_VALUE = 114


def fit_long_side(width: int, height: int, imgsz: int) -> tuple[int, int, float]:
    """The size (w, h) of a width x height image scaled so its longer side is ``imgsz``, and the scale."""
    r = imgsz / max(width, height)
    return max(1, round(width * r)), max(1, round(height * r)), r


def resize_to(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """Area averaging to shrink, bilinear to enlarge (the rule inference's letterbox follows)."""
    if (w, h) == (img.shape[1], img.shape[0]):
        return img
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA if w < img.shape[1] else cv2.INTER_LINEAR)


def pad_to_square(img: np.ndarray, boxes: np.ndarray, imgsz: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``img`` (already fitted into imgsz) on an imgsz x imgsz gray canvas; boxes ``(N, 4)`` xyxy move with it."""
    h, w = img.shape[:2]
    top, left = (imgsz - h) // 2, (imgsz - w) // 2
    out = np.full((imgsz, imgsz, 3), PAD_VALUE, dtype=np.uint8)
    out[top:top + h, left:left + w] = img
    return out, boxes + np.array([left, top, left, top], dtype=np.float32)
