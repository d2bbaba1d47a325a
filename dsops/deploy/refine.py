"""Zoom refinement: re-detect each small target on a crop around it, at a finer scale than the whole frame gets.

The letterbox shrinks a 1920x1080 frame 3x at imgsz 640, so a drone 50 m away behind a 12 mm lens (51 px) reaches
the network 17 px wide and one pixel of box error there is 6 % of range. Refinement crops a square window around
each detection, sized so the box fills ``fill`` of it (never upsampled more than ``max_zoom``), runs the same
detector on the crop through the same post-processing, and keeps the crop's box when it matches (same class,
IoU >= ``iou_min``). Each refined target costs one more inference, so it is limited to the ``max_targets`` most
confident detections, and skipped where the crop would not be at least ``min_gain`` times finer than the frame.
With the tracker's predictions, the budget left also searches the crop around each tracked target that the
whole-frame pass missed (a far drone the 17 px view loses is often found at 2x on its predicted position).

    dets = refine(rgb, backend.detect(rgb), backend, RefineConfig(enabled=True))
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dsops.core.errors import UsageError
from dsops.core.geometry import box_iou
from dsops.inference import Detections


@dataclass(frozen=True)
class RefineConfig:
    enabled: bool = False
    fill: float = 0.3          # the box's longer side as a fraction of the crop side
    max_zoom: float = 2.0      # crop pixels per input pixel >= 1 / max_zoom (limits upsampling blur)
    min_gain: float = 1.5      # refine only when the crop is this much finer than the full-frame letterbox
    max_targets: int = 4       # extra inferences per frame at most
    iou_min: float = 0.3

    def __post_init__(self):
        if not 0.05 <= self.fill <= 0.9:
            raise UsageError(f"refine fill {self.fill} is outside 0.05-0.9",
                             fix="e.g. 0.3: the box fills 30 % of the crop")
        if self.max_zoom <= 0 or self.min_gain < 1 or self.max_targets < 0:
            raise UsageError("refine: max_zoom must be > 0, min_gain >= 1, max_targets >= 0")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RefineKeys:
    """The refinement keys of a stage's params (deploy_eval's FlightsConfig, range_eval's RangingConfig): spelled,
    defaulted and checked here once, as ``dsops detect --refine`` / ``--refine-fill`` / ``--refine-max-zoom``."""
    refine: bool = False                       # zoom refinement on (one more inference per refined target)
    refine_fill: float = RefineConfig.fill
    refine_max_zoom: float = RefineConfig.max_zoom

    def __post_init__(self):
        self.refine_config()  # checks fill and max_zoom, on or off

    def refine_config(self) -> RefineConfig:
        return RefineConfig(enabled=self.refine, fill=self.refine_fill, max_zoom=self.refine_max_zoom)


def crop_window(xyxy, frame_wh: tuple[int, int], input_side: int, cfg: RefineConfig) -> tuple[int, int, int] | None:
    """(x0, y0, side) of the square crop around a box, inside the frame, or None when it would not be finer than
    the full-frame letterbox by ``min_gain``, or when the frame is too small for the box to fill at most twice
    ``fill`` of it (the crop would show the network a target larger than the whole-frame view ever does)."""
    W, H = frame_wh
    x1, y1, x2, y2 = (float(v) for v in xyxy)
    long_side = max(x2 - x1, y2 - y1)
    side = max(long_side / cfg.fill, input_side / cfg.max_zoom)
    side = int(round(min(side, W, H)))
    full_scale = input_side / max(W, H)          # network pixels per frame pixel, whole frame
    if input_side / side < cfg.min_gain * full_scale or long_side > min(0.9, 2 * cfg.fill) * side:
        return None
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    x0 = int(round(min(max(cx - side / 2, 0), W - side)))
    y0 = int(round(min(max(cy - side / 2, 0), H - side)))
    return x0, y0, side


def _redetect(rgb, win, box, cls: int, backend, conf: float, iou: float, iou_min: float):
    """The best same-class detection on the crop ``win`` (x0, y0, side) as (xyxy, conf) in frame pixels, or None
    when nothing there overlaps ``box`` by ``iou_min``."""
    x0, y0, side = win
    sub = backend.detect(rgb[y0:y0 + side, x0:x0 + side], conf=conf, iou=iou)
    same = np.flatnonzero(sub.cls == cls)
    if not len(same):
        return None
    cand = sub.xyxy[same] + np.array([x0, y0, x0, y0], np.float32)
    overlap = box_iou(np.asarray(box, np.float64).reshape(1, 4), cand.astype(np.float64))[0]
    j = int(np.argmax(overlap))
    return (cand[j], float(sub.conf[same[j]])) if overlap[j] >= iou_min else None


def refine(rgb: np.ndarray, dets: Detections, backend, cfg: RefineConfig, conf: float = 0.25, iou: float = 0.7,
           predicted=()) -> Detections:
    """``dets`` with the boxes of up to ``max_targets`` targets replaced by their re-detection on a zoomed crop
    (boxes without a matching re-detection are kept as they were). ``predicted``: (class, xyxy) of tracked targets
    at this frame (Tracker.predicted); with the budget left, each one that no detection of its class overlaps is
    searched for on a crop around its prediction, and added when found there."""
    if not cfg.enabled or cfg.max_targets == 0:
        return dets
    H, W = rgb.shape[:2]
    side_in = min(backend.imgsz)
    xyxy, score, cls = list(dets.xyxy), list(dets.conf), list(dets.cls)
    budget = cfg.max_targets                 # extra inferences left this frame
    for i in np.argsort(-dets.conf, kind="stable"):
        win = crop_window(dets.xyxy[i], (W, H), side_in, cfg) if budget else None
        if win is None:
            continue
        budget -= 1
        found = _redetect(rgb, win, dets.xyxy[i], int(dets.cls[i]), backend, conf, iou, cfg.iou_min)
        if found is not None:
            xyxy[i], score[i] = found
    for c, box in predicted:
        same = [b for b, k in zip(dets.xyxy, dets.cls) if k == c]
        if same and box_iou(np.asarray(box, np.float64).reshape(1, 4), np.asarray(same, np.float64)).max() >= 0.1:
            continue  # the detector has it
        win = crop_window(box, (W, H), side_in, cfg) if budget else None
        if win is None:
            continue
        budget -= 1
        # a coasting prediction drifts: accept any overlap with it
        found = _redetect(rgb, win, box, int(c), backend, conf, iou, 0.05)
        if found is not None:
            xyxy.append(found[0])
            score.append(found[1])
            cls.append(c)
    if not xyxy:
        return dets
    return Detections(np.asarray(xyxy, np.float32).reshape(-1, 4), np.asarray(score, np.float32),
                      np.asarray(cls, np.int64))
