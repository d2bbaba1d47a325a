"""dsops.models.blocks.cat: the same values and gradients as torch.cat, with the gradients of its inputs dense in the
inputs' layout (BatchNorm / SiLU backward are several times slower on a strided gradient); export sees torch.cat."""
from __future__ import annotations

import torch
from torch import nn

from dsops.models import build_model
from dsops.models.blocks import Conv, cat


def grads_reaching_the_inputs(concat, layout):
    torch.manual_seed(0)
    a, b = Conv(3, 4, 3), Conv(3, 6, 1)
    head = nn.Conv2d(10, 5, 1)
    x = torch.randn(2, 3, 8, 8).contiguous(memory_format=layout)
    for m in (a, b, head):
        m.to(memory_format=layout)
    seen = []
    ya, yb = a(x), b(x)
    for y in (ya, yb):
        y.register_hook(seen.append)
    (head(concat((ya, yb), 1)) ** 2).sum().backward()
    return seen, [p.grad.clone() for m in (a, b, head) for p in m.parameters()]


def test_cat_gives_torch_cats_gradients_dense_in_each_inputs_layout():
    for layout in (torch.channels_last, torch.contiguous_format):
        plain_seen, plain = grads_reaching_the_inputs(lambda xs, d: torch.cat(xs, d), layout)
        dense_seen, dense = grads_reaching_the_inputs(cat, layout)
        assert not any(g.is_contiguous(memory_format=layout) for g in plain_seen)   # slices of the output's grad
        assert all(g.is_contiguous(memory_format=layout) for g in dense_seen)
        assert all(torch.equal(p, d) for p, d in zip(plain_seen, dense_seen))
        assert all(torch.allclose(p, d, rtol=1e-5, atol=1e-7) for p, d in zip(plain, dense))


def test_cat_is_plain_torch_cat_without_autograd_and_under_tracing():
    xs = (torch.randn(1, 2, 4, 4, requires_grad=True), torch.randn(1, 3, 4, 4))
    assert cat(xs, 1).grad_fn.name() != "CatBackward0"             # recorded: our backward
    with torch.no_grad():
        assert cat(xs, 1).grad_fn is None
    model = build_model("adg-yolo", nc=1).eval()
    traced = torch.jit.trace(model, torch.zeros(1, 3, 64, 64), check_trace=False)
    kinds = {n.kind() for n in traced.inlined_graph.nodes()}
    assert "aten::cat" in kinds and "prim::PythonOp" not in kinds   # what the ONNX exporter reads
