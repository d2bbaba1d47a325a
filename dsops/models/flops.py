"""An exact operation counter for the networks, and a per-layer summary.

Counting rule (the reference's: its profiler, ultralytics-thop 2.x, on the BN-fused model; GFLOPs = 2 x MACs / 1e9):
  * ``nn.Conv2d``: out_elements x in_channels / groups x kh x kw MACs (the bias add is not counted),
  * ``nn.Linear``: out_elements x in_features MACs,
  * ``nn.Upsample`` (nearest) and ``nn.AvgPool2d`` modules: 1 per output element,
  * max-pooling, activations, concatenation, the DFL softmax: 0,
  * functional ops inside blocks (ADown's pools, attention's matmuls, softmax) are not modules and count 0.
Attention matmuls are added only with ``attention=True`` (q^T k and v attn^T: 2 x heads x N^2 x ... MACs), since
some reference versions count them (torch's profiler fallback) and others do not (thop).
Shapes are propagated on the ``meta`` device, so counting a 640x640 forward costs no arithmetic.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from dsops.models.blocks import Attention


@dataclass
class LayerRow:
    index: int
    source: str          # the "from" field
    module: str
    repeats: int
    params: int
    macs: int
    out_shape: tuple[int, ...]


def _conv_macs(m: nn.Conv2d, out: torch.Tensor) -> int:
    return out.numel() * (m.in_channels // m.groups) * m.kernel_size[0] * m.kernel_size[1]


def count_macs(model: nn.Module, imgsz: int | tuple[int, int] = 640, *, attention: bool = False,
               per_layer: bool = False):
    """Multiply-accumulates of one 1x3xHxW forward of a (deep) copy of ``model``, under the rule above.

    With ``per_layer`` (DetectionModel only) returns ``(total, macs per layer, output shape per layer)``."""
    h, w = (imgsz, imgsz) if isinstance(imgsz, int) else imgsz
    m = copy.deepcopy(model).to("meta").eval()
    total = [0]
    owner = [-1]
    per: dict[int, int] = {}
    shapes: dict[int, tuple[int, ...]] = {}

    def add(n: int) -> None:
        total[0] += n
        per[owner[0]] = per.get(owner[0], 0) + n

    def leaf_hook(mod, inp, out):
        if isinstance(mod, nn.Conv2d):
            add(_conv_macs(mod, out))
        elif isinstance(mod, nn.Linear):
            add(out.numel() * mod.in_features)
        elif isinstance(mod, (nn.AvgPool2d, nn.Upsample)):
            add(out.numel())
        elif attention and isinstance(mod, Attention):
            b, c, hh, ww = inp[0].shape
            n = hh * ww
            add(b * mod.num_heads * n * n * (mod.key_dim + mod.head_dim))

    handles = [x.register_forward_hook(leaf_hook) for x in m.modules()
               if isinstance(x, (nn.Conv2d, nn.Linear, nn.AvgPool2d, nn.Upsample, Attention))]
    if per_layer:
        for i, layer in enumerate(m.model):
            handles.append(layer.register_forward_pre_hook(lambda mod, inp, i=i: owner.__setitem__(0, i)))
            handles.append(layer.register_forward_hook(
                lambda mod, inp, out, i=i: shapes.__setitem__(i, tuple(out.shape) if torch.is_tensor(out) else ())))
    with torch.no_grad():
        m(torch.empty(1, 3, h, w, device="meta"))
    for hd in handles:
        hd.remove()
    if per_layer:
        n = len(m.model)
        return total[0], [per.get(i, 0) for i in range(n)], [shapes.get(i, ()) for i in range(n)]
    return total[0]


def gflops(model: nn.Module, imgsz: int | tuple[int, int] = 640, *, fused: bool = True,
           attention: bool = False) -> float:
    """2 x MACs / 1e9 of the model (fused first unless ``fused=False``)."""
    m = model
    if fused and not getattr(model, "is_fused", True):
        m = copy.deepcopy(model).fuse()
    return 2 * count_macs(m, imgsz, attention=attention) / 1e9


def n_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def summary(model, imgsz: int | tuple[int, int] = 640) -> dict:
    """Params (unfused and fused), GFLOPs (reference rule, with and without attention) and a per-layer table."""
    fused = copy.deepcopy(model).fuse()
    macs, per, shapes = count_macs(fused, imgsz, per_layer=True)
    h, w = (imgsz, imgsz) if isinstance(imgsz, int) else imgsz
    rows = []
    table = list(model.config.backbone) + list(model.config.head)
    for i, layer in enumerate(model.model):
        f, n, name, args = table[i]
        rows.append(LayerRow(i, str(f), name if name != "Detect" else f"Detect({model.config.head_style})",
                             n if n == 1 else max(round(n * model.config.depth), 1), n_params(layer), per[i],
                             shapes[i]))
    return {
        "name": model.config.name, "nc": model.nc, "imgsz": [h, w], "layers": len(rows),
        "params": n_params(model), "params_fused": n_params(fused),
        "gflops": round(2 * macs / 1e9, 4),
        "gflops_with_attention": round(2 * count_macs(fused, imgsz, attention=True) / 1e9, 4),
        "stride": [int(s) for s in model.stride.tolist()], "head_style": model.config.head_style,
        "table": [r.__dict__ for r in rows],
    }
