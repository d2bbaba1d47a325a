"""Task-aligned label assignment (TOOD, Feng et al. 2021), as used by YOLOv8 / YOLO11.

For each ground-truth box, the anchors whose centres lie inside it are ranked by the alignment metric
``t = score^alpha * IoU^beta`` (score: the predicted probability of the box's class); the top ``k`` become positives.
An anchor claimed by several boxes keeps the one it overlaps most. Soft targets are ``t`` normalised per box so the
best anchor of each box gets that box's best IoU.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from dsops.train.boxes import box_iou_ciou


@dataclass
class Assignment:
    labels: torch.Tensor   # (B, A) long
    bboxes: torch.Tensor   # (B, A, 4) xyxy, same units as the gt boxes
    scores: torch.Tensor   # (B, A, C) soft class targets
    fg: torch.Tensor       # (B, A) bool


class TaskAlignedAssigner:
    def __init__(self, num_classes: int, topk: int = 10, alpha: float = 0.5, beta: float = 6.0, eps: float = 1e-9):
        self.nc, self.topk, self.alpha, self.beta, self.eps = num_classes, topk, alpha, beta, eps

    @torch.no_grad()
    def __call__(self, pd_scores: torch.Tensor, pd_bboxes: torch.Tensor, anchors: torch.Tensor,
                 gt_labels: torch.Tensor, gt_bboxes: torch.Tensor, gt_mask: torch.Tensor) -> Assignment:
        """pd_scores (B, A, C) probabilities; pd_bboxes (B, A, 4) xyxy; anchors (A, 2) same units;
        gt_labels (B, M) long; gt_bboxes (B, M, 4); gt_mask (B, M) bool (real boxes vs padding)."""
        b, a, c = pd_scores.shape
        m = gt_bboxes.shape[1]
        dev = pd_scores.device
        if m == 0:
            return Assignment(torch.zeros(b, a, dtype=torch.long, device=dev), torch.zeros_like(pd_bboxes),
                              torch.zeros_like(pd_scores), torch.zeros(b, a, dtype=torch.bool, device=dev))
        # Anchor centres strictly inside each gt box: (B, M, A).
        lt = anchors[None, None] - gt_bboxes[:, :, None, :2]
        rb = gt_bboxes[:, :, None, 2:] - anchors[None, None]
        inside = torch.cat((lt, rb), -1).amin(-1) > self.eps
        valid = inside & gt_mask[:, :, None]

        # Alignment metric of every (gt, anchor) pair, zero where not valid. Dense on purpose: gathering only the
        # valid pairs (nonzero) or branching on a mask (``if x.any()``) would make the host wait for the GPU.
        overlaps = torch.where(valid, box_iou_ciou(pd_bboxes[:, None], gt_bboxes[:, :, None]).clamp(min=0)
                               .to(pd_bboxes.dtype), 0.0)                          # (B, M, A)
        cls_score = pd_scores.gather(2, gt_labels[:, None, :].expand(b, a, m)).transpose(1, 2)  # (B, M, A)
        scores = torch.where(valid, cls_score, 0.0)
        align = scores.pow(self.alpha) * overlaps.pow(self.beta)

        # Top-k anchors per gt box.
        k = min(self.topk, a)
        top_idx = align.topk(k, dim=-1).indices                                  # (B, M, k)
        topk_mask = torch.zeros(b, m, a, dtype=torch.bool, device=dev).scatter_(-1, top_idx, True)
        pos = topk_mask & valid                                                   # (B, M, A)

        # An anchor claimed by several boxes keeps the box it overlaps most.
        multi = pos.sum(1, keepdim=True) > 1                                      # (B, 1, A)
        best = overlaps.argmax(1, keepdim=True)                                   # (B, 1, A)
        best_mask = torch.zeros_like(pos).scatter_(1, best, True)
        pos = torch.where(multi, best_mask & valid, pos)
        fg = pos.any(1)                                                           # (B, A)
        gt_idx = pos.float().argmax(1)                                            # (B, A)

        batch = torch.arange(b, device=dev)[:, None]
        labels = gt_labels[batch, gt_idx].clamp(min=0)                            # (B, A)
        bboxes = gt_bboxes[batch, gt_idx]                                         # (B, A, 4)
        target = torch.zeros(b, a, c, dtype=pd_scores.dtype, device=dev)
        target.scatter_(-1, labels[..., None], 1.0)
        target *= fg[..., None]

        align = align * pos
        norm = (align * (overlaps * pos).amax(-1, keepdim=True) / (align.amax(-1, keepdim=True) + self.eps)).amax(1)
        return Assignment(labels, bboxes, target * norm[..., None], fg)
