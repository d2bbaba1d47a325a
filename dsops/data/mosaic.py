"""4-image mosaic (Bochkovskiy et al., YOLOv4): four images tile a 2s x 2s canvas around a random centre; the
central s x s window is kept, so every output shows parts of all four images at varied scales and positions."""
from __future__ import annotations

import numpy as np

from dsops.data.letterbox import PAD_VALUE


def mosaic4(images: list[np.ndarray], boxes: list[np.ndarray], s: int, rng: np.random.Generator,
            min_size: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``images``: four HWC uint8 arrays with long side <= s; ``boxes``: four ``(N, 5)`` [cls, x1, y1, x2, y2].

    Returns the s x s image, boxes ``(M, 4)`` xyxy clipped to it, and their classes ``(M,)``; boxes cut down
    below ``min_size`` pixels in width or height are dropped.
    """
    canvas = np.full((2 * s, 2 * s, 3), PAD_VALUE, dtype=np.uint8)
    xc, yc = (int(v) for v in rng.uniform(0.5 * s, 1.5 * s, size=2))
    out = []
    for k, (img, b) in enumerate(zip(images, boxes)):
        h, w = img.shape[:2]
        # Where the image goes on the canvas (a) and which part of it is used (b); quadrant k around (xc, yc).
        if k == 0:    # top left
            ax1, ay1, ax2, ay2 = max(xc - w, 0), max(yc - h, 0), xc, yc
            bx1, by1 = w - (ax2 - ax1), h - (ay2 - ay1)
        elif k == 1:  # top right
            ax1, ay1, ax2, ay2 = xc, max(yc - h, 0), min(xc + w, 2 * s), yc
            bx1, by1 = 0, h - (ay2 - ay1)
        elif k == 2:  # bottom left
            ax1, ay1, ax2, ay2 = max(xc - w, 0), yc, xc, min(yc + h, 2 * s)
            bx1, by1 = w - (ax2 - ax1), 0
        else:         # bottom right
            ax1, ay1, ax2, ay2 = xc, yc, min(xc + w, 2 * s), min(yc + h, 2 * s)
            bx1, by1 = 0, 0
        canvas[ay1:ay2, ax1:ax2] = img[by1:by1 + (ay2 - ay1), bx1:bx1 + (ax2 - ax1)]
        if len(b):
            shifted = b.copy()
            shifted[:, [1, 3]] += ax1 - bx1
            shifted[:, [2, 4]] += ay1 - by1
            out.append(shifted)
    half = s // 2
    img = canvas[half:half + s, half:half + s].copy()
    b = np.concatenate(out, 0) if out else np.zeros((0, 5), np.float32)
    b[:, 1:] = np.clip(b[:, 1:] - half, 0, s)
    keep = ((b[:, 3] - b[:, 1]) >= min_size) & ((b[:, 4] - b[:, 2]) >= min_size)
    b = b[keep]
    return img, b[:, 1:].astype(np.float32), b[:, 0].astype(np.int64)
