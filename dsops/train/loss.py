"""The YOLOv8 / YOLO11 detection loss: BCE on soft task-aligned class targets, CIoU and Distribution Focal Loss
(GFL, Li et al. 2020) on the positives, with gains box 7.5, cls 0.5, dfl 1.5.

Normalisation follows the reference: each term is divided by the sum of the soft targets, and the total is scaled by
the batch size (so the gradient magnitude matches the reference's hyper-parameters, e.g. lr0 0.01).
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from dsops.train.assigner import TaskAlignedAssigner
from dsops.train.boxes import box_iou_ciou, ltrb_to_xyxy, make_anchor_grid, xyxy_to_ltrb

LOSS_NAMES = ("box", "cls", "dfl")


@dataclass
class LossGains:
    box: float = 7.5
    cls: float = 0.5
    dfl: float = 1.5


class DetectionLoss(nn.Module):
    def __init__(self, nc: int, strides, reg_max: int = 16, gains: LossGains | None = None,
                 topk: int = 10, alpha: float = 0.5, beta: float = 6.0):
        super().__init__()
        self.nc, self.reg_max, self.gains = nc, reg_max, gains or LossGains()
        self.strides = [float(s) for s in strides]
        self.assigner = TaskAlignedAssigner(nc, topk=topk, alpha=alpha, beta=beta)
        self.register_buffer("bins", torch.arange(reg_max, dtype=torch.float32), persistent=False)

    def decode(self, distri: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """(B, A, 4 reg_max) DFL logits -> (B, A, 4) xyxy in grid units."""
        b, a, _ = distri.shape
        ltrb = distri.view(b, a, 4, self.reg_max).softmax(-1) @ self.bins.to(distri.dtype)
        return ltrb_to_xyxy(ltrb, points)

    def forward(self, feats: list[torch.Tensor], targets: torch.Tensor, world: int = 1,
                all_sum=None) -> tuple[torch.Tensor, torch.Tensor]:
        """feats: 3 maps (B, 4 reg_max + nc, H, W); targets (N, 6) [batch_idx, cls, x1, y1, x2, y2] input pixels.

        Returns (total loss scaled by the global batch, detached (3,) tensor of box, cls, dfl). Under DDP
        (``world`` ranks, ``all_sum`` summing a tensor over them) every rank normalises by the *global* sum of
        soft targets, so the ranks' terms add up to exactly the loss one process would compute on the whole
        batch (summing the returned parts over ranks gives that process's parts)."""
        b = feats[0].shape[0]
        dev = feats[0].device
        x = torch.cat([f.float().flatten(2) for f in feats], 2).transpose(1, 2)    # (B, A, no), fp32 for the loss
        distri, logits = x.split((4 * self.reg_max, self.nc), -1)
        points, stride = make_anchor_grid([f.shape[2:] for f in feats], self.strides, dev)  # (A, 2), (A, 1)
        pred_grid = self.decode(distri, points)                                    # (B, A, 4) grid units

        gt_labels, gt_boxes, gt_mask = pad_targets(targets, b, dev)                 # (B, M), (B, M, 4), (B, M)
        asg = self.assigner(logits.detach().sigmoid(), pred_grid.detach() * stride, points * stride,
                            gt_labels, gt_boxes, gt_mask)
        norm = asg.scores.sum()
        if all_sum is not None:
            norm = all_sum(norm)
        norm = norm.clamp(min=1.0)

        loss_cls = F.binary_cross_entropy_with_logits(logits, asg.scores, reduction="sum") / norm
        # Box and DFL terms over every anchor, weighted 0 off the positives: selecting the positives with a boolean
        # mask (or skipping a batch without any) would read a count back from the GPU every step.
        weight = asg.scores.sum(-1) * asg.fg                                       # (B, A), 0 off the positives
        tgt_grid = asg.bboxes / stride                                             # (B, A, 4)
        iou = box_iou_ciou(pred_grid, tgt_grid)                                    # (B, A)
        loss_box = ((1.0 - iou) * weight).sum() / norm
        ltrb = xyxy_to_ltrb(tgt_grid, points, self.reg_max - 1)                    # (B, A, 4)
        loss_dfl = (dfl(distri.reshape(-1, self.reg_max), ltrb.reshape(-1)).view(b, -1, 4).mean(-1)
                    * weight).sum() / norm
        parts = torch.stack((loss_box * self.gains.box, loss_cls * self.gains.cls, loss_dfl * self.gains.dfl))
        return parts.sum() * b * world, parts.detach()


def dfl(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Distribution Focal Loss: cross-entropy towards the two bins around a continuous target, linearly weighted.
    logits (N, reg_max), target (N,) in [0, reg_max - 1) -> (N,)."""
    left = target.long()
    wl = (left + 1).float() - target
    logp = logits.log_softmax(-1)                                                  # one softmax for both bins
    both = logp.gather(-1, torch.stack((left, left + 1), -1))                      # (N, 2)
    return -(both[:, 0] * wl + both[:, 1] * (1 - wl))


def pad_targets(targets: torch.Tensor, batch: int, device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(N, 6) flat targets -> labels (B, M) long, boxes (B, M, 4), mask (B, M) bool on ``device``, M = most boxes in
    one image. Built where ``targets`` lies, then moved: pass the loader's CPU targets, since sizing M reads a
    number, which on a GPU tensor would stall the host until the GPU has caught up."""
    src = targets.device
    idx = targets[:, 0].long()
    counts = torch.bincount(idx, minlength=batch) if len(idx) else torch.zeros(batch, dtype=torch.long, device=src)
    m = int(counts.max()) if len(idx) else 0
    labels = torch.zeros(batch, m, dtype=torch.long, device=src)
    boxes = torch.zeros(batch, m, 4, dtype=torch.float32, device=src)
    mask = torch.zeros(batch, m, dtype=torch.bool, device=src)
    if m:
        order = torch.argsort(idx, stable=True)
        idx, t = idx[order], targets[order]
        starts = torch.cumsum(counts, 0) - counts
        slot = torch.arange(len(idx), device=src) - starts[idx]
        labels[idx, slot] = t[:, 1].long()
        boxes[idx, slot] = t[:, 2:6].float()
        mask[idx, slot] = True
    device = torch.device(device)
    if device.type == "cuda" and src.type == "cpu":  # pinned: the copies run behind the GPU's queue, host free
        return tuple(x.pin_memory().to(device, non_blocking=True) for x in (labels, boxes, mask))
    return labels.to(device), boxes.to(device), mask.to(device)
