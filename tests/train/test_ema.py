"""The multi-tensor (foreach) EMA update is the per-tensor update, bit for bit."""
from __future__ import annotations

import copy

import torch

from dsops.models import build_model
from dsops.train.ema import ModelEMA


def _per_tensor_update(ema: torch.nn.Module, model: torch.nn.Module, d: float) -> None:
    """The update as it was written before: two small kernels per floating tensor, a copy per integer one."""
    msd = model.state_dict()
    for k, v in ema.state_dict().items():
        if v.dtype.is_floating_point:
            v.mul_(d).add_(msd[k], alpha=1 - d)
        else:
            v.copy_(msd[k])


@torch.no_grad()
def test_foreach_ema_equals_the_per_tensor_ema():
    torch.manual_seed(0)
    model = build_model("yolo11n", nc=4).train()
    ema = ModelEMA(model, decay=0.9999, tau=3.0)  # short ramp: the decay changes a lot over the steps
    ref = copy.deepcopy(ema.module)
    for step in range(4):
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.1)
        model(torch.rand(2, 3, 64, 64))  # training forward: BatchNorm running stats and counters move
        ema.update(model)
        _per_tensor_update(ref, model, ema.current_decay())
    for (k, a), b in zip(ema.module.state_dict().items(), ref.state_dict().values()):
        assert torch.equal(a, b), k
    assert int(ema.module.state_dict()["model.0.bn.num_batches_tracked"]) == 4
