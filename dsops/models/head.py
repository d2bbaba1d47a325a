"""The anchor-free, decoupled detection head with DFL box regression (YOLOv8 / YOLO11), and its decoding.

Two styles exist in the reference family and both are kept because parameter and FLOP parity depend on them:
  * ``v8``:  class branch = Conv3x3 -> Conv3x3 -> Conv1x1(nc)
  * ``v11``: class branch = (DWConv3x3 -> Conv1x1) -> (DWConv3x3 -> Conv1x1) -> Conv1x1(nc)
The box branch is Conv3x3 -> Conv3x3 -> Conv1x1(4 * reg_max) in both. Box regression follows GFL (Li et al. 2020):
each side's distance is the expectation of a softmax over ``reg_max`` bins, in units of the level's stride.
"""
from __future__ import annotations

import contextlib
import math

import torch
from torch import nn

from dsops.models.blocks import DFL, Conv, DWConv, cat

HEAD_STYLES = ("v8", "v11")


def make_anchors(shapes: list[tuple[int, int]], strides: list[float], offset: float = 0.5,
                 device=None, dtype=torch.float32) -> tuple[torch.Tensor, torch.Tensor]:
    """Anchor points (cell centres, grid units) ``(A, 2)`` and their strides ``(A, 1)``, level by level, row-major."""
    points, stride_col = [], []
    for (h, w), s in zip(shapes, strides):
        sy, sx = torch.meshgrid(torch.arange(h, device=device, dtype=dtype) + offset,
                                torch.arange(w, device=device, dtype=dtype) + offset, indexing="ij")
        points.append(torch.stack((sx, sy), -1).view(-1, 2))
        stride_col.append(torch.full((h * w, 1), float(s), device=device, dtype=dtype))
    return torch.cat(points), torch.cat(stride_col)


def dist2bbox(distance: torch.Tensor, anchors: torch.Tensor, xywh: bool = True, dim: int = -1) -> torch.Tensor:
    """(left, top, right, bottom) distances from anchor points -> cx, cy, w, h (or x1, y1, x2, y2)."""
    lt, rb = distance.chunk(2, dim)
    x1y1 = anchors - lt
    x2y2 = anchors + rb
    if xywh:
        return torch.cat(((x1y1 + x2y2) / 2, x2y2 - x1y1), dim)
    return torch.cat((x1y1, x2y2), dim)


class Detect(nn.Module):
    """Per level: box DFL logits (4 * reg_max channels) then class logits (nc channels).

    Train mode returns the three raw maps ``[B, 4 reg_max + nc, H/s, W/s]``; eval mode returns
    ``[B, 4 + nc, A]``: cx, cy, w, h in input pixels and sigmoid class scores.
    """

    def __init__(self, nc: int, ch: tuple[int, ...], reg_max: int = 16, style: str = "v11"):
        super().__init__()
        if style not in HEAD_STYLES:
            raise ValueError(f"head style {style!r} is not one of {HEAD_STYLES}")
        self.nc, self.nl, self.reg_max, self.style = nc, len(ch), reg_max, style
        self.no = nc + 4 * reg_max
        self.level_strides: tuple[float, ...] = ()  # set by the model; a plain tuple so tracing sees constants
        c2 = max(16, ch[0] // 4, 4 * reg_max)
        c3 = max(ch[0], min(nc, 100))
        self.cv2 = nn.ModuleList(nn.Sequential(Conv(x, c2, 3), Conv(c2, c2, 3), nn.Conv2d(c2, 4 * reg_max, 1))
                                 for x in ch)
        if style == "v8":
            self.cv3 = nn.ModuleList(nn.Sequential(Conv(x, c3, 3), Conv(c3, c3, 3), nn.Conv2d(c3, nc, 1)) for x in ch)
        else:
            self.cv3 = nn.ModuleList(nn.Sequential(nn.Sequential(DWConv(x, x, 3), Conv(x, c3, 1)),
                                                   nn.Sequential(DWConv(c3, c3, 3), Conv(c3, c3, 1)),
                                                   nn.Conv2d(c3, nc, 1)) for x in ch)
        self.dfl = DFL(reg_max) if reg_max > 1 else nn.Identity()

    def init_bias(self, strides: list[float], imgsz: int = 640) -> None:
        """Prior bias init (reference): box logits 1.0; class logits so that ~5 objects per 640 image score high."""
        for a, b, s in zip(self.cv2, self.cv3, strides):
            a[-1].bias.data[:] = 1.0
            b[-1].bias.data[: self.nc] = math.log(5 / self.nc / (imgsz / s) ** 2)

    def raw(self, xs: list[torch.Tensor]) -> list[torch.Tensor]:
        """Per level ``(B, 4 reg_max + nc, H, W)``: box logits then class logits."""
        return [cat((self.cv2[i](x), self.cv3[i](x)), 1) for i, x in enumerate(xs)]

    def decode(self, feats: list[torch.Tensor]) -> torch.Tensor:
        """Raw level maps -> ``(B, 4 + nc, A)`` with cx, cy, w, h in pixels and sigmoid scores, always fp32.

        In fp32 even under bf16 / fp16 autocast: bf16 keeps 8 significant bits, so a coordinate above 256 px would
        round to 2 px (4 px above 512), which biases mAP50-95 at 640 and with it the choice of best.pt. The DFL
        1x1 conv would run in low precision under autocast even on fp32 inputs, hence autocast off here.
        """
        b = feats[0].shape[0]
        kind = feats[0].device.type
        low = kind in ("cpu", "cuda") and torch.is_autocast_enabled(kind)  # (never while tracing for export)
        with torch.autocast(kind, enabled=False) if low else contextlib.nullcontext():
            dtype = torch.promote_types(feats[0].dtype, torch.float32)  # fp32, or fp64 where the model is
            anchors, strides = make_anchors([f.shape[2:] for f in feats], self.level_strides,
                                            device=feats[0].device, dtype=dtype)
            x = torch.cat([f.to(dtype).reshape(b, self.no, -1) for f in feats], 2)  # (B, no, A)
            box, cls = x.split((4 * self.reg_max, self.nc), 1)
            dbox = dist2bbox(self.dfl(box), anchors.t().unsqueeze(0), xywh=True, dim=1) * strides.t()
            return torch.cat((dbox, cls.sigmoid()), 1)

    def forward(self, xs: list[torch.Tensor]):
        feats = self.raw(xs)
        return feats if self.training else self.decode(feats)
