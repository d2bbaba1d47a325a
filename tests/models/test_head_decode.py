"""The head decodes boxes in fp32 under bf16 / fp16 autocast, so validation boxes keep sub-pixel precision at 640."""
from __future__ import annotations

import torch

from dsops.models import build_model


def test_bf16_autocast_decode_equals_fp32_decode_at_640():
    torch.manual_seed(0)
    model = build_model("adg-yolo", nc=4).eval()
    head = model.model[-1]
    # raw maps as a bf16 forward leaves them: bf16 values (B, 4 reg_max + nc, H, W) for P3 / P4 / P5 at 640
    feats = [(torch.randn(2, head.no, 640 // s, 640 // s) * 3).bfloat16() for s in (8, 16, 32)]
    want = head.decode([f.float() for f in feats])                      # fp32 all the way
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        got = head.decode(feats)
    assert got.dtype == torch.float32
    # boxes in pixels (coordinates up to 640): bf16 arithmetic would round them to 2-4 px
    assert (got[:, :4] - want[:, :4]).abs().max() <= 1e-3
    assert (got[:, 4:] - want[:, 4:]).abs().max() <= 1e-6
    assert want[:, :2].max() > 600  # the check covers coordinates where bf16's spacing is 4 px


def test_a_whole_bf16_forward_returns_fp32_boxes():
    torch.manual_seed(0)
    model = build_model("yolo11n", nc=4).eval()
    x = torch.rand(1, 3, 640, 640)
    with torch.no_grad():
        ref = model(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = model(x)
    assert low.dtype == torch.float32 and low.shape == ref.shape
