"""Exponential moving average of the weights with a warm-up ramp: decay_t = decay * (1 - exp(-t / tau)).

Early on the average follows the weights closely (the ramp), later it smooths over ~1 / (1 - decay) steps.
Buffers (BatchNorm statistics) are averaged too, as in the reference trainers.
"""
from __future__ import annotations

import copy
import math

import torch
from torch import nn


class ModelEMA:
    def __init__(self, model: nn.Module, decay: float = 0.9999, tau: float = 2000.0, updates: int = 0):
        self.module = copy.deepcopy(unwrap(model)).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, updates

    def current_decay(self) -> float:
        return self.decay * (1 - math.exp(-self.updates / self.tau))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.current_decay()
        msd = unwrap(model).state_dict()
        ema, raw, ema_int, raw_int = [], [], [], []
        for k, v in self.module.state_dict().items():
            if v.dtype.is_floating_point:
                ema.append(v), raw.append(msd[k])
            else:
                ema_int.append(v), raw_int.append(msd[k])
        # one multi-tensor kernel per step for all of them, not two small ones per tensor (hundreds on a GPU);
        # the same arithmetic as v.mul_(d).add_(w, alpha=1 - d)
        torch._foreach_mul_(ema, d)
        torch._foreach_add_(ema, raw, alpha=1 - d)
        torch._foreach_copy_(ema_int, raw_int)

    def state_dict(self) -> dict:
        return {"updates": self.updates, "decay": self.decay, "tau": self.tau}

    def load_state_dict(self, state: dict, weights: dict) -> None:
        self.updates, self.decay, self.tau = int(state["updates"]), float(state["decay"]), float(state["tau"])
        self.module.load_state_dict(weights)


def unwrap(model: nn.Module) -> nn.Module:
    """The plain model inside torch.compile's wrapper and / or DistributedDataParallel."""
    model = getattr(model, "_orig_mod", model)  # torch.compile
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model
