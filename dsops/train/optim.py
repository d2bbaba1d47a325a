"""SGD/AdamW with three parameter groups (decayed weights; BN weights and biases undecayed), the linear lr
schedule and the per-iteration warm-up (bias lr from ``warmup_bias_lr`` down, others from 0 up, momentum from
``warmup_momentum`` up), as in the YOLOv5/v8 recipe the paper trains with."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import nn

from dsops.train.config import TrainConfig
from dsops.train.schedule import PAPER


# optimizer: auto. Below this many optimizer steps AdamW, above it SGD (Ultralytics' rule and threshold). Measured
# (benchmarks/train.py, DroneNet 400 / 100 images, imgsz 320, 10 epochs = 70 steps, 2-core AMD EPYC, fp32): SGD at
# lr 0.01 reached val mAP50 0.285, AdamW at the fitted lr 0.541 (a run no results file keeps); over three seeds on an
# AMD EPYC Zen 5 (bf16) AdamW led at 70, 140 and 210 steps in every seed (mean mAP50 0.555 / 0.837 / 0.887 against
# SGD's 0.201 / 0.772 / 0.861), and at 700 steps in one seed (0.978 against 0.956); at 1400 steps the two were level
# (0.966 against 0.969). The paper's 500 epochs over 2363 images (18500 steps at nbs 64) stay on SGD, so the default
# reproduces its recipe.
AUTO_SGD_ABOVE_STEPS = 10_000
AUTO_ADAMW_MOMENTUM = 0.9


def auto_adamw_lr(nc: int) -> float:
    """AdamW's learning rate fitted to the class count: 0.002 for one class, lower for more (Ultralytics' fit)."""
    return round(0.002 * 5 / (4 + nc), 6)


@dataclass(frozen=True)
class OptimizerChoice:
    """What ``optimizer: auto`` (or an explicit name) resolves to for this run; recorded in run.json."""
    name: str            # "SGD" | "AdamW"
    lr0: float
    momentum: float      # SGD momentum / AdamW beta1
    warmup_bias_lr: float
    steps: int           # optimizer steps the run plans (images / max(batch, nbs), rounded up, x epochs)
    rule: str            # why: "asked for" | "auto: N steps <= 10000" ...

    def apply(self, cfg: TrainConfig) -> TrainConfig:
        return replace(cfg, optimizer=self.name, lr0=self.lr0, momentum=self.momentum,
                       warmup_bias_lr=self.warmup_bias_lr)

    def to_dict(self) -> dict:
        return {"name": self.name, "lr0": self.lr0, "momentum": self.momentum, "warmup_bias_lr": self.warmup_bias_lr,
                "steps": self.steps, "rule": self.rule}


def resolve_optimizer(cfg: TrainConfig, train_images: int, nc: int) -> OptimizerChoice:
    """auto: SGD with the config's lr0 / momentum (defaults: the paper's) when the run plans more than
    AUTO_SGD_ABOVE_STEPS optimizer steps; below, AdamW with lr auto_adamw_lr(nc), beta1 0.9 and no bias warm-up
    (a bias lr of 0.1 would throw Adam's first steps far off), in place of the config's lr0 / momentum."""
    nbs = cfg.nbs if cfg.nbs is not None else PAPER["nbs"]  # unset outside a trainer (which fills it first)
    steps = math.ceil(train_images / max(cfg.batch, nbs)) * cfg.epochs
    if cfg.optimizer != "auto":
        return OptimizerChoice(cfg.optimizer, cfg.lr0, cfg.momentum, cfg.warmup_bias_lr, steps, "asked for")
    if steps > AUTO_SGD_ABOVE_STEPS:
        return OptimizerChoice("SGD", cfg.lr0, cfg.momentum, cfg.warmup_bias_lr, steps,
                               f"auto: {steps} steps > {AUTO_SGD_ABOVE_STEPS}")
    return OptimizerChoice("AdamW", auto_adamw_lr(nc), AUTO_ADAMW_MOMENTUM, 0.0, steps,
                           f"auto: {steps} steps <= {AUTO_SGD_ABOVE_STEPS}")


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
        # fused: one kernel for all parameters, and no per-step read of the step counters (.item()) that the
        # for-each implementation does for its bias correction
        opt = torch.optim.AdamW(no_decay, lr=cfg.lr0, betas=(cfg.momentum, 0.999), weight_decay=0.0, fused=True)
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
