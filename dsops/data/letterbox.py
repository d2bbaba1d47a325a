"""Geometry for training images: resize the long side to ``imgsz``, pad to a square, move the boxes along.

Inference uses ``dsops.inference.letterbox`` (same rule: scale to fit, gray 114, centred); this is the training-side
twin that also carries the boxes, so the network sees the same framing in training and in deployment.
"""
from __future__ import annotations

import cv2
import numpy as np

PAD_VALUE = 114


def resize_long_side(img: np.ndarray, imgsz: int) -> tuple[np.ndarray, float]:
    """Scale so the longer side is ``imgsz``; returns the image and the scale factor."""
    h, w = img.shape[:2]
    r = imgsz / max(h, w)
    if r != 1:
        interp = cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR
        img = cv2.resize(img, (max(1, round(w * r)), max(1, round(h * r))), interpolation=interp)
    return img, r


def pad_to_square(img: np.ndarray, boxes: np.ndarray, imgsz: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``img`` (already fitted into imgsz) on an imgsz x imgsz gray canvas; boxes ``(N, 4)`` xyxy move with it."""
    h, w = img.shape[:2]
    top, left = (imgsz - h) // 2, (imgsz - w) // 2
    out = np.full((imgsz, imgsz, 3), PAD_VALUE, dtype=np.uint8)
    out[top:top + h, left:left + w] = img
    return out, boxes + np.array([left, top, left, top], dtype=np.float32)
