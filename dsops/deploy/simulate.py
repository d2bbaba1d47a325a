"""Simulated detector output from true boxes (noise, misses, second boxes), for tracking tests and benchmarks.

The noise model follows what a detector's boxes look like: centre and size errors proportional to the box width
(plus a floor), independent per frame; a detection is missed with probability ``drop``. True boxes come from a
synthetic path (``smooth_path``) or from a rendered flight's exact truth (``flight_boxes``, ``crossing_pass``).
"""
from __future__ import annotations

import numpy as np

from dsops.optics.camera import PROFILES
from dsops.synth.dataset import SequenceConfig, SynthConfig, render_clip, render_crossing


def flight_boxes(trajectory: str, d0: float, d1: float, frames: int = 60, fps: float = 30.0,
                 cls: str = "drone1", camera: str = "synth-vga") -> np.ndarray:
    """(frames, 4) exact xyxy boxes of one drone's rendered flight, as ``dsops synth --sequence TRAJECTORY --d0 D0
    --d1 D1 --cls CLS --pose fixed`` writes them to truth.json (the pixels are not drawn)."""
    seq = SequenceConfig(clips=1, frames=frames, fps=fps, trajectory=trajectory, d0=d0, d1=d1, cls=cls)
    cfg = SynthConfig(camera=PROFILES[camera], pose="fixed", sequence=seq, seed=0)
    return np.array([objs[0].box.xyxy for _, _, _, objs, _ in render_clip(cfg, 0, draw=False)])


def crossing_pass(frames: int = 90, near_m: float = 8.0, far_m: float = 11.0, camera: str = "synth-vga") -> np.ndarray:
    """(frames, 2, 4) exact boxes of dsops.synth's crossing pass (``render_crossing``, pixels not drawn): two drone1
    on one image row, the near one left to right, the far one right to left; mid-way the far box lies inside."""
    seq = SequenceConfig(clips=1, frames=frames, trajectory="lateral", cls="drone1")
    cfg = SynthConfig(camera=PROFILES[camera], pose="fixed", sequence=seq, seed=0)
    return np.array([[o.box.xyxy for o in objs] for _, _, _, objs, _ in render_crossing(cfg, 0, near_m, far_m,
                                                                                         draw=False)])


def weaving_lanes(rng: np.random.Generator, frames: int = 240, fps: float = 30.0) -> list[np.ndarray]:
    """Three (frames, 4) true boxes of drones on close lanes, two left to right and one right to left, weaving up
    and down: their paths cross and their boxes overlap for many frames (30-50 px wide)."""
    t = np.arange(frames) / fps
    truths = []
    for k in range(3):
        y = 200 + 25 * k + rng.uniform(-10, 10)
        x0, vx = (80, 90) if k % 2 == 0 else (560, -90)
        cx, cy = x0 + vx * t + rng.uniform(-30, 30), y + 30 * np.sin(0.8 * t + k) * (1 if k != 1 else -1)
        w = rng.uniform(30, 50)
        truths.append(np.stack([cx - w / 2, cy - 0.22 * w, cx + w / 2, cy + 0.22 * w], 1))
    return truths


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


def with_second_boxes(rng: np.random.Generator, dets: list[np.ndarray | None], p: float = 0.9,
                      scale: tuple[float, float] = (0.5, 0.8)) -> list[np.ndarray]:
    """Per frame the (N, 4) boxes of ``dets`` plus, with probability ``p``, a second box on part of the same target
    (``scale`` of its size, against one side of it): the duplicate a detector's NMS keeps when its boxes for one
    drone overlap by less than the NMS IoU (a part box of scale 0.7 has IoU 0.49 with the whole)."""
    out = []
    for d in dets:
        if d is None:
            out.append(np.zeros((0, 4)))
            continue
        x1, y1, x2, y2 = d
        boxes = [d]
        if rng.random() < p:
            s = rng.uniform(*scale)
            w, h = s * (x2 - x1), s * (y2 - y1)
            bx = x1 if rng.random() < 0.5 else x2 - w
            boxes.append(np.array([bx, y2 - h, bx + w, y2]))
        out.append(np.array(boxes, dtype=np.float64))
    return out
