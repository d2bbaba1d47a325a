"""dsops.models.blocks.avg_pool_2x2 (ADown's pool): the values and gradients of F.avg_pool2d(x, 2, 1), its backward
computed as the same pool over the zero-padded gradient; export sees the plain pool."""
from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dsops.models import build_model
from dsops.models.blocks import avg_pool_2x2


@pytest.mark.parametrize("layout", [torch.channels_last, torch.contiguous_format])
@pytest.mark.parametrize("dtype", [torch.float32, torch.bfloat16])
def test_avg_pool_2x2_matches_torchs_pool_and_its_gradient(layout, dtype):
    torch.manual_seed(0)
    x = torch.randn(2, 5, 7, 9).to(dtype).contiguous(memory_format=layout)  # odd sizes: the borders matter
    g = torch.randn(2, 5, 6, 8).to(dtype)
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    ya, yb = avg_pool_2x2(a), F.avg_pool2d(b, 2, 1, 0, False, True)
    assert torch.equal(ya, yb)
    # fp32 keeps torch's own backward (as fast there); bf16 takes the padded pool
    assert (ya.grad_fn.name() == "AvgPool2DBackward0") == (dtype == torch.float32)
    ya.backward(g), yb.backward(g)
    if dtype == torch.float32:
        assert torch.equal(a.grad, b.grad)
    else:  # the same four quarters summed in another order: one bf16 rounding apart at most
        assert torch.allclose(a.grad.float(), b.grad.float(), rtol=1e-2, atol=1e-2)
    assert a.grad.is_contiguous(memory_format=layout)
    # each corner pixel gets a quarter of its one window's gradient: the padding is where it must be
    assert torch.allclose(a.grad[..., 0, 0].float(), g[..., 0, 0].float() / 4, rtol=1e-2)
    assert torch.allclose(a.grad[..., -1, -1].float(), g[..., -1, -1].float() / 4, rtol=1e-2)


def test_avg_pool_2x2_is_the_plain_pool_without_autograd_and_under_tracing():
    with torch.no_grad():
        assert avg_pool_2x2(torch.randn(1, 2, 4, 4, dtype=torch.bfloat16, requires_grad=True)).grad_fn is None
    model = build_model("adg-yolo", nc=1).eval()
    traced = torch.jit.trace(model, torch.zeros(1, 3, 64, 64), check_trace=False)
    kinds = {n.kind() for n in traced.inlined_graph.nodes()}
    assert "aten::avg_pool2d" in kinds and "prim::PythonOp" not in kinds   # what the ONNX exporter reads
