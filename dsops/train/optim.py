"""SGD/AdamW with three parameter groups (decayed weights; BN weights and biases undecayed), the linear lr
schedule and the per-iteration warm-up (bias lr from ``warmup_bias_lr`` down, others from 0 up, momentum from
``warmup_momentum`` up), as in the YOLOv5/v8 recipe the paper trains with."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from dsops.train.config import TrainConfig


def build_optimizer(model: nn.Module, cfg: TrainConfig, weight_decay: float) -> torch.optim.Optimizer:
    decay, no_decay, bias = [], [], []
    for module in model.modules():
        for name, p in module.named_parameters(recurse=False):
            if not p.requires_grad:
                continue
            if name == "bias":
                bias.append(p)
            elif isinstance(module, (nn.BatchNorm2d, nn.SyncBatchNorm, nn.GroupNorm, nn.LayerNorm)):
                no_decay.append(p)
            else:
                decay.append(p)
    if cfg.optimizer == "SGD":
        opt = torch.optim.SGD(no_decay, lr=cfg.lr0, momentum=cfg.momentum, nesterov=cfg.nesterov)
    else:
        opt = torch.optim.AdamW(no_decay, lr=cfg.lr0, betas=(cfg.momentum, 0.999), weight_decay=0.0)
    opt.add_param_group({"params": decay, "weight_decay": weight_decay})
    opt.add_param_group({"params": bias, "weight_decay": 0.0})
    return opt


def lr_factor(cfg: TrainConfig):
    """Epoch -> lr multiplier: linear from 1 to lrf over the run."""
    return lambda e: max(1 - e / cfg.epochs, 0) * (1.0 - cfg.lrf) + cfg.lrf


def warmup(opt: torch.optim.Optimizer, cfg: TrainConfig, it: int, warmup_iters: int, epoch: int, lf) -> None:
    """Set lr (and SGD momentum) for iteration ``it`` (counted from the run's start) inside the warm-up."""
    xi = [0, warmup_iters]
    for j, g in enumerate(opt.param_groups):
        start = cfg.warmup_bias_lr if j == 2 else 0.0  # group 2: biases
        g["lr"] = float(np.interp(it, xi, [start, g["initial_lr"] * lf(epoch)]))
        if "momentum" in g:
            g["momentum"] = float(np.interp(it, xi, [cfg.warmup_momentum, cfg.momentum]))
