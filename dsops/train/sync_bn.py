"""BatchNorm whose training statistics are those of the global batch, on any device and process-group backend.

torch's ``nn.SyncBatchNorm`` only has CUDA kernels, so DDP on CPU (gloo) would otherwise normalise each rank over
its own share of the batch, and 2 processes x batch 8 would not train like 1 process x batch 16. This one
all-reduces per-channel (count, sum, sum of squares) once in the forward pass and (sum dy, sum dy * x_hat) once in
the backward pass, so outputs, input gradients and running statistics equal single-process ``nn.BatchNorm2d``'s up
to float rounding. Weight and bias gradients stay local: DDP combines them like every other parameter's.

It subclasses ``nn.BatchNorm2d`` and adds no parameters or buffers, so state_dict keys, ``isinstance`` checks
(optimizer groups, ``is_fused``) and eval mode (plain running-statistics BatchNorm) are unchanged.
"""
from __future__ import annotations

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn

_DIMS = (0, 2, 3)  # every axis but the channel one of (N, C, H, W)


def _world(group) -> int:
    return dist.get_world_size(group) if dist.is_available() and dist.is_initialized() else 1


def _per_channel(t: torch.Tensor) -> torch.Tensor:
    return t.view(1, -1, 1, 1)


class _SyncBatchNormFn(torch.autograd.Function):
    """Train-mode BatchNorm over the global batch; statistics and gradients in float32 whatever the input dtype."""

    @staticmethod
    def forward(ctx, x, weight, bias, eps: float, group):
        xf = x.float()  # bf16 autocast: statistics of bf16 activations accumulate in float32, as torch's kernel does
        n = x.numel() // x.shape[1]
        if n:
            var, mean = torch.var_mean(xf, dim=_DIMS, correction=0)
        else:  # a rank with no images this step still joins the collective
            var = mean = xf.new_zeros(x.shape[1])
        # Per-rank mean and variance are accurate (two-pass); they are combined as (count, sum, sum of squares) in
        # float64, where E[x^2] - E[x]^2 loses nothing that matters for activations.
        m64 = mean.double()
        stats = torch.cat([m64.new_full((1,), n), n * m64, n * (var.double() + m64 * m64)])
        dist.all_reduce(stats, group=group)
        count = stats[0]
        if count < 2:
            raise ValueError(f"BatchNorm in training needs more than 1 value per channel over all ranks, got "
                             f"{int(count)} (input {tuple(x.shape)} on this rank); use a larger batch or eval mode")
        s, ss = stats[1:].chunk(2)
        g_mean = s / count
        g_var = (ss / count - g_mean * g_mean).clamp_(min=0)
        invstd = torch.rsqrt(g_var + eps).float()
        g_mean = g_mean.float()
        scale = invstd if weight is None else invstd * weight.float()
        y = (xf - _per_channel(g_mean)) * _per_channel(scale)
        if bias is not None:
            y = y + _per_channel(bias.float())
        g_var = g_var.float()
        ctx.save_for_backward(x, weight, g_mean, invstd)
        ctx.group, ctx.count = group, count.item()
        ctx.mark_non_differentiable(g_mean, g_var, count)  # only for the running statistics
        return y.to(x.dtype), g_mean, g_var, count

    @staticmethod
    def backward(ctx, dy, _dmean, _dvar, _dcount):
        x, weight, mean, invstd = ctx.saved_tensors
        dyf = dy.float()
        x_hat = (x.float() - _per_channel(mean)) * _per_channel(invstd)  # recomputed: saves keeping a float copy
        sum_dy = dyf.sum(_DIMS)
        sum_dy_xhat = (dyf * x_hat).sum(_DIMS)
        dx = None
        if ctx.needs_input_grad[0]:
            # dx = w * invstd * (dy - mean(dy) - x_hat * mean(dy * x_hat)), the means over the global batch
            sums = torch.cat([sum_dy, sum_dy_xhat])
            dist.all_reduce(sums, group=ctx.group)
            g_dy, g_dy_xhat = (sums / ctx.count).chunk(2)
            scale = invstd if weight is None else invstd * weight.float()
            dx = (dyf - _per_channel(g_dy) - x_hat * _per_channel(g_dy_xhat)) * _per_channel(scale)
            dx = dx.to(x.dtype)
        dw = sum_dy_xhat.to(weight.dtype) if weight is not None and ctx.needs_input_grad[1] else None
        db = sum_dy.to(weight.dtype) if weight is not None and ctx.needs_input_grad[2] else None
        return dx, dw, db, None, None


class SyncBatchNorm2d(nn.BatchNorm2d):
    """``nn.BatchNorm2d`` whose train-mode statistics span every rank of ``process_group`` (default: the world).

    Without an initialised process group, with one rank, or in eval mode it is exactly ``nn.BatchNorm2d``.
    """

    def __init__(self, num_features: int, eps: float = 1e-5, momentum: float | None = 0.1, affine: bool = True,
                 track_running_stats: bool = True, process_group=None, device=None, dtype=None):
        super().__init__(num_features, eps, momentum, affine, track_running_stats, device, dtype)
        self.process_group = process_group

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or _world(self.process_group) == 1:
            return super().forward(x)
        self._check_input_dim(x)
        y, mean, var, count = _SyncBatchNormFn.apply(x, self.weight, self.bias, self.eps, self.process_group)
        if self.track_running_stats:
            self._update_running_stats(mean, var, count)
        return y

    @torch.no_grad()
    def _update_running_stats(self, mean: torch.Tensor, var: torch.Tensor, count: torch.Tensor) -> None:
        """As nn.BatchNorm2d: momentum (or a cumulative average when None), unbiased variance of the batch."""
        self.num_batches_tracked.add_(1)
        factor = 1.0 / float(self.num_batches_tracked) if self.momentum is None else self.momentum
        unbiased = var * (count / (count - 1)).float()
        self.running_mean.mul_(1 - factor).add_(mean.to(self.running_mean.dtype), alpha=factor)
        self.running_var.mul_(1 - factor).add_(unbiased.to(self.running_var.dtype), alpha=factor)


def convert_sync_batchnorm(module: nn.Module, process_group=None) -> nn.Module:
    """Every ``nn.BatchNorm2d`` in ``module`` replaced by a ``SyncBatchNorm2d`` sharing its parameters and buffers
    (as ``nn.SyncBatchNorm.convert_sync_batchnorm``); returns the new root when ``module`` itself is one."""
    return _swap(module, lambda m: type(m) is nn.BatchNorm2d, SyncBatchNorm2d, process_group=process_group)


def revert_sync_batchnorm(module: nn.Module) -> nn.Module:
    """The inverse of ``convert_sync_batchnorm``: plain ``nn.BatchNorm2d`` again, same parameters and buffers."""
    return _swap(module, lambda m: isinstance(m, SyncBatchNorm2d), nn.BatchNorm2d)


def _swap(module: nn.Module, match, cls: type[nn.BatchNorm2d], **kwargs) -> nn.Module:
    if match(module):
        new = cls(module.num_features, module.eps, module.momentum, module.affine, module.track_running_stats,
                  **kwargs)
        if module.affine:
            new.weight, new.bias = module.weight, module.bias
        new.running_mean, new.running_var = module.running_mean, module.running_var
        new.num_batches_tracked = module.num_batches_tracked
        new.train(module.training)
        return new
    for name, child in module.named_children():
        module.add_module(name, _swap(child, match, cls, **kwargs))
    return module
