"""Box geometry for the loss and the assigner (torch, xyxy)."""
from __future__ import annotations

import math

import torch


def box_iou_ciou(b1: torch.Tensor, b2: torch.Tensor, ciou: bool = True, eps: float = 1e-7) -> torch.Tensor:
    """Element-wise IoU (or Complete-IoU, Zheng et al. 2020) of broadcastable xyxy boxes ``(..., 4)`` -> ``(...)``."""
    b1x1, b1y1, b1x2, b1y2 = b1.unbind(-1)
    b2x1, b2y1, b2x2, b2y2 = b2.unbind(-1)
    w1, h1 = b1x2 - b1x1, (b1y2 - b1y1).clamp(min=eps)
    w2, h2 = b2x2 - b2x1, (b2y2 - b2y1).clamp(min=eps)
    inter = (torch.minimum(b1x2, b2x2) - torch.maximum(b1x1, b2x1)).clamp(min=0) * \
            (torch.minimum(b1y2, b2y2) - torch.maximum(b1y1, b2y1)).clamp(min=0)
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    if not ciou:
        return iou
    cw = torch.maximum(b1x2, b2x2) - torch.minimum(b1x1, b2x1)  # enclosing box
    ch = torch.maximum(b1y2, b2y2) - torch.minimum(b1y1, b2y1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((b2x1 + b2x2 - b1x1 - b1x2) ** 2 + (b2y1 + b2y2 - b1y1 - b1y2) ** 2) / 4  # centre distance squared
    v = (4 / math.pi ** 2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)).pow(2)
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


def make_anchor_grid(shapes, strides, device, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell centres in grid units ``(A, 2)`` and per-anchor stride ``(A, 1)``, level by level, row-major."""
    from dsops.models.head import make_anchors

    return make_anchors([tuple(s) for s in shapes], [float(s) for s in strides], device=device, dtype=dtype)


def ltrb_to_xyxy(ltrb: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    lt, rb = ltrb.chunk(2, -1)
    return torch.cat((points - lt, points + rb), -1)


def xyxy_to_ltrb(xyxy: torch.Tensor, points: torch.Tensor, limit: float) -> torch.Tensor:
    x1y1, x2y2 = xyxy.chunk(2, -1)
    return torch.cat((points - x1y1, x2y2 - points), -1).clamp(0, limit - 0.01)
