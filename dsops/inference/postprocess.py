"""Host-side post-processing shared by PyTorch validation, ONNX Runtime, the RKNN simulator and deployment.

Numpy only. Two entry points, one per exported head:
  * ``postprocess_decoded``: the ``decoded`` head ``[1, 4 + nc, A]`` (cx, cy, w, h in input pixels; scores).
  * ``postprocess_rknn``: the ``rknn`` head, nine maps per image: for each stride (8, 16, 32) the raw DFL box logits
    ``[1, 4 reg_max, H, W]``, sigmoid class scores ``[1, nc, H, W]`` and the clamped score sum ``[1, 1, H, W]``
    (layout of Rockchip's rknn_model_zoo YOLO11 demo). Decoding follows GFL (Li et al. 2020): distance = sum over
    bins of softmax(logits) * bin, box = (cell centre -/+ distance) * stride.
Both end in the same class-aware greedy NMS and letterbox inversion.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsops.inference.letterbox import Letterbox, input_hw

MAX_WH = 7680.0   # class offset for class-aware NMS in one pass: larger than any input side
MAX_NMS = 30000   # candidates kept (by score) before NMS


@dataclass
class Detections:
    """Detections of one image, in original-image pixels (core Box convention: continuous x1, y1, x2, y2)."""

    xyxy: np.ndarray  # (N, 4) float32
    conf: np.ndarray  # (N,) float32
    cls: np.ndarray   # (N,) int64

    def __len__(self) -> int:
        return len(self.conf)

    @classmethod
    def empty(cls) -> "Detections":
        return cls(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64))


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Greedy NMS; indices of kept boxes in descending score order (ties keep the lower index first)."""
    order = np.argsort(-scores, kind="stable")
    keep = []
    x1, y1, x2, y2 = boxes.T
    areas = (x2 - x1) * (y2 - y1)
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        w = np.clip(np.minimum(x2[i], x2[rest]) - np.maximum(x1[i], x1[rest]), 0, None)
        h = np.clip(np.minimum(y2[i], y2[rest]) - np.maximum(y1[i], y1[rest]), 0, None)
        inter = w * h
        ov = inter / np.maximum(areas[i] + areas[rest] - inter, 1e-9)
        order = rest[ov <= iou]
    return np.asarray(keep, dtype=np.int64)


def _select(xyxy: np.ndarray, scores: np.ndarray, lb: Letterbox | None, conf: float, iou: float,
            max_det: int) -> Detections:
    """xyxy (A, 4) input pixels, scores (A, nc) -> best class per anchor, threshold, class-aware NMS, un-letterbox."""
    cls = scores.argmax(1)
    best = scores[np.arange(len(scores)), cls]
    m = best > conf
    xyxy, best, cls = xyxy[m], best[m], cls[m]
    if len(best) > MAX_NMS:
        top = np.argsort(-best, kind="stable")[:MAX_NMS]
        xyxy, best, cls = xyxy[top], best[top], cls[top]
    if not len(best):
        return Detections.empty()
    keep = nms(xyxy + cls[:, None].astype(np.float32) * MAX_WH, best, iou)[:max_det]
    out = xyxy[keep]
    if lb is not None:
        out = lb.to_original(out)
    return Detections(out.astype(np.float32), best[keep].astype(np.float32), cls[keep].astype(np.int64))


def postprocess_decoded(out: np.ndarray, lb: Letterbox | None = None, conf: float = 0.25, iou: float = 0.7,
                        max_det: int = 300) -> Detections:
    """``out``: ``[1, 4 + nc, A]`` or ``[4 + nc, A]`` -> Detections of that image (original pixels if ``lb``)."""
    out = np.asarray(out, dtype=np.float32)
    if out.ndim == 3:
        if out.shape[0] != 1:
            raise ValueError(f"postprocess_decoded takes one image, got batch {out.shape[0]}; loop over the batch")
        out = out[0]
    pred = out.T  # (A, 4 + nc)
    cxcy, wh = pred[:, :2], pred[:, 2:4]
    xyxy = np.concatenate((cxcy - wh / 2, cxcy + wh / 2), 1)
    return _select(xyxy, pred[:, 4:], lb, conf, iou, max_det)


def _softmax(x: np.ndarray, axis: int) -> np.ndarray:
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def decode_rknn(outputs: list[np.ndarray], imgsz: tuple[int, int], reg_max: int = 16
                ) -> tuple[np.ndarray, np.ndarray]:
    """Nine rknn-head maps -> xyxy (A, 4) in input pixels and scores (A, nc), anchors ordered like the model's."""
    if len(outputs) % 3:
        raise ValueError(f"the rknn head has 3 outputs per level (box, scores, score sum), got {len(outputs)}")
    in_h, in_w = imgsz
    boxes, scores = [], []
    for i in range(0, len(outputs), 3):
        box = np.asarray(outputs[i], dtype=np.float32)[0]      # (4 reg_max, H, W)
        cls = np.asarray(outputs[i + 1], dtype=np.float32)[0]  # (nc, H, W)
        _, h, w = box.shape
        stride_y, stride_x = in_h / h, in_w / w
        p = _softmax(box.reshape(4, reg_max, h * w), axis=1)   # (4, reg_max, HW)
        dist = (p * np.arange(reg_max, dtype=np.float32)[None, :, None]).sum(1)  # (4, HW) in grid units
        gy, gx = np.meshgrid(np.arange(h, dtype=np.float32) + 0.5, np.arange(w, dtype=np.float32) + 0.5,
                             indexing="ij")
        gx, gy = gx.reshape(-1), gy.reshape(-1)
        boxes.append(np.stack(((gx - dist[0]) * stride_x, (gy - dist[1]) * stride_y,
                               (gx + dist[2]) * stride_x, (gy + dist[3]) * stride_y), 1))
        scores.append(cls.reshape(cls.shape[0], -1).T)
    return np.concatenate(boxes), np.concatenate(scores)


def postprocess_rknn(outputs: list[np.ndarray], lb: Letterbox | None = None, conf: float = 0.25, iou: float = 0.7,
                     max_det: int = 300, imgsz: int | tuple[int, int] | None = None,
                     reg_max: int = 16) -> Detections:
    """The rknn head's nine outputs of one image -> Detections (original pixels if ``lb``).

    The input size is inferred from the first map and stride 8 unless ``imgsz`` is given.
    """
    if imgsz is None:
        h, w = np.asarray(outputs[0]).shape[2:]
        imgsz = (h * 8, w * 8)
    xyxy, scores = decode_rknn(outputs, input_hw(imgsz), reg_max)
    return _select(xyxy, scores, lb, conf, iou, max_det)
