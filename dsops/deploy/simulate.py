"""Simulated detector output from true boxes (noise, misses, false positives), for tracking tests and benchmarks.

The noise model follows what a detector's boxes look like: centre and size errors proportional to the box width
(plus a floor), independent per frame; a detection is missed with probability ``drop``.
"""
from __future__ import annotations

import numpy as np


def smooth_path(rng: np.random.Generator, frames: int, fps: float, width: int = 640, height: int = 480,
                w0: float = 60.0, w1: float = 25.0) -> np.ndarray:
    """(frames, 4) xyxy true boxes of a target weaving across the view and shrinking from w0 to w1 px."""
    t = np.arange(frames) / fps
    ax, ay = rng.uniform(0.25, 0.4) * width, rng.uniform(0.15, 0.3) * height
    fx, fy = rng.uniform(0.05, 0.12), rng.uniform(0.06, 0.15)  # periods of 7-20 s: a drone's pace
    px, py = rng.uniform(0, 2 * np.pi, 2)
    cx = width / 2 + ax * np.sin(2 * np.pi * fx * t + px)
    cy = height / 2 + ay * np.sin(2 * np.pi * fy * t + py)
    w = w0 + (w1 - w0) * np.linspace(0, 1, frames)
    h = 0.45 * w
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)


def noisy(rng: np.random.Generator, truth: np.ndarray, pos_frac: float = 0.05, size_frac: float = 0.05,
          floor_px: float = 0.5, drop: float = 0.1) -> list[np.ndarray | None]:
    """Per frame a noisy xyxy detection of each true box, or None when missed."""
    out = []
    for b in np.asarray(truth, np.float64):
        if rng.random() < drop:
            out.append(None)
            continue
        w, h = b[2] - b[0], b[3] - b[1]
        sp, ss = max(pos_frac * w, floor_px), max(size_frac * w, floor_px)
        cx, cy = (b[0] + b[2]) / 2 + rng.normal(0, sp), (b[1] + b[3]) / 2 + rng.normal(0, sp)
        nw, nh = max(1.0, w + rng.normal(0, ss)), max(1.0, h + rng.normal(0, ss * h / w))
        out.append(np.array([cx - nw / 2, cy - nh / 2, cx + nw / 2, cy + nh / 2]))
    return out
