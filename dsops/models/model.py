"""A detector built from a YOLO-style layer table (from, repeats, module, args), with an explicit block registry.

The table format is the one users of YOLOv8 / YOLO11 know (``dsops/models/cfg/*.yaml``); scaling follows the
reference rules: repeats ``n -> max(round(n * depth), 1)`` for n > 1, channels ``c -> ceil(min(c, max_ch) * width
/ 8) * 8``.  Unlike the reference there is no ``eval()``/``globals()`` lookup: every module name maps to a class and
one argument builder in ``BLOCKS``.
"""
from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import torch
from torch import nn

from dsops.models import blocks as B
from dsops.models.head import Detect

REG_MAX = 16


@dataclass
class ModelConfig:
    """Everything needed to rebuild a network; saved into every checkpoint and export."""

    name: str                 # e.g. "yolo11n", "adg-yolo"
    family: str               # the cfg file stem, e.g. "yolo11", "adg-yolo"
    nc: int
    scale: str
    depth: float
    width: float
    max_channels: int
    head_style: str           # "v8" | "v11"
    backbone: list = field(default_factory=list)
    head: list = field(default_factory=list)
    reg_max: int = REG_MAX

    def to_dict(self) -> dict:
        return copy.deepcopy(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> "ModelConfig":
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown model config keys {sorted(unknown)}; known: {sorted(known)}")
        return cls(**copy.deepcopy(d))


def make_divisible(x: float, divisor: int = 8) -> int:
    return int(math.ceil(x / divisor) * divisor)


@dataclass(frozen=True)
class _Built:
    module: nn.Module
    c2: int
    stride: int  # cumulative stride of this layer's output


def _ch(cfg: ModelConfig, c: int) -> int:
    return make_divisible(min(c, cfg.max_channels) * cfg.width, 8)


def _conv_like(cls: type, stride_arg: int | None, repeats_inside: bool) -> Callable:
    """Builder for blocks whose args are ``[c2, *rest]``: c1 comes from the input, c2 is width-scaled.

    ``repeats_inside`` blocks (CSP blocks) take the depth-scaled repeat count as their third argument and are built
    once; others are stacked ``n`` times in a Sequential. ``stride_arg`` is the index in ``rest`` holding the stride
    (None: stride 1, or a fixed value given as a negative number, e.g. -2 for ADown)."""

    def build(cfg: ModelConfig, c1: int, in_stride: int, n: int, args: list, ch_from: list[int]) -> _Built:
        c2 = _ch(cfg, args[0])
        rest = list(args[1:])
        if stride_arg is None:
            s = 1
        elif stride_arg < 0:
            s = -stride_arg
        else:
            s = int(rest[stride_arg]) if len(rest) > stride_arg else 1
        if repeats_inside:
            if cls is B.C3k2 and cfg.scale in ("m", "l", "x"):  # reference: larger scales use C3k inner blocks
                rest = [True, *rest[1:]] if rest else [True]
            return _Built(cls(c1, c2, n, *rest), c2, in_stride * s)
        mods = [cls(c1 if i == 0 else c2, c2, *rest) for i in range(n)]
        return _Built(mods[0] if n == 1 else nn.Sequential(*mods), c2, in_stride * s ** n)

    return build


def _upsample(cfg, c1, in_stride, n, args, ch_from) -> _Built:
    size, factor, mode = args
    return _Built(nn.Upsample(size=size, scale_factor=factor, mode=mode), c1, in_stride // int(factor))


def _concat(cfg, c1, in_stride, n, args, ch_from) -> _Built:
    return _Built(B.Concat(*args), sum(ch_from), in_stride)


def _detect(cfg, c1, in_stride, n, args, ch_from) -> _Built:
    return _Built(Detect(cfg.nc, tuple(ch_from), cfg.reg_max, cfg.head_style), 0, in_stride)


# name -> builder. The stride index refers to the args after c2 (Conv: [c2, k, s]).
BLOCKS: dict[str, Callable] = {
    "Conv": _conv_like(B.Conv, 1, False),
    "DWConv": _conv_like(B.DWConv, 1, False),
    "GhostConv": _conv_like(B.GhostConv, 1, False),
    "GhostBottleneck": _conv_like(B.GhostBottleneck, 1, False),
    "Bottleneck": _conv_like(B.Bottleneck, None, False),
    "ADown": _conv_like(B.ADown, -2, False),
    "SPPF": _conv_like(B.SPPF, None, False),
    "C3": _conv_like(B.C3, None, True),
    "C3Ghost": _conv_like(B.C3Ghost, None, True),
    "C3k": _conv_like(B.C3k, None, True),
    "C3k2": _conv_like(B.C3k2, None, True),
    "C2f": _conv_like(B.C2f, None, True),
    "C2PSA": _conv_like(B.C2PSA, None, True),
    "nn.Upsample": _upsample,
    "Concat": _concat,
    "Detect": _detect,
}


class DetectionModel(nn.Module):
    """A sequence of layers, each reading from the previous layer or earlier saved outputs, ending in ``Detect``."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        layers, self.froms, save, ch, strides = [], [], set(), [], []
        table = list(config.backbone) + list(config.head)
        for i, row in enumerate(table):
            try:
                f, n, name, args = row
            except (TypeError, ValueError):
                raise ValueError(f"layer {i}: expected [from, repeats, module, args], got {row!r}") from None
            if name not in BLOCKS:
                raise ValueError(f"layer {i}: unknown module {name!r}; known: {', '.join(BLOCKS)}")
            fs = [f] if isinstance(f, int) else list(f)
            idx = [x if x >= 0 else i + x for x in fs]
            c_in = [ch[j] if j >= 0 else 3 for j in idx]
            s_in = [strides[j] if j >= 0 else 1 for j in idx]
            n = max(round(n * config.depth), 1) if n > 1 else n
            args = [config.nc if a == "nc" else a for a in args]
            built = BLOCKS[name](config, c_in[0], s_in[0], n, args, c_in)
            layers.append(built.module)
            self.froms.append(f)
            if f != -1:
                save.update(idx)  # outputs read later by index are kept during forward
            ch.append(built.c2)
            strides.append(built.stride)
        self.model = nn.Sequential(*layers)
        self.save = sorted(save)
        if not isinstance(self.model[-1], Detect):
            raise ValueError("the last layer of a model table must be Detect")
        head = self.head
        head.level_strides = tuple(float(strides[j]) for j in idx)  # idx: the Detect row's inputs
        head.init_bias(list(head.level_strides))
        self.register_buffer("stride", torch.tensor(head.level_strides), persistent=False)

    @property
    def head(self) -> Detect:
        return self.model[-1]

    @property
    def nc(self) -> int:
        return self.config.nc

    @property
    def reg_max(self) -> int:
        return self.config.reg_max

    def _features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Run every layer but the head; returns the head's inputs."""
        y: list[torch.Tensor | None] = []
        for i, m in enumerate(self.model[:-1]):
            f = self.froms[i]
            if f != -1:
                x = y[f] if isinstance(f, int) else [x if j == -1 else y[j] for j in f]
            x = m(x)
            y.append(x if i in self.save else None)
        f = self.froms[-1]
        return [x if j == -1 else y[j] for j in f]

    def forward_raw(self, x: torch.Tensor) -> list[torch.Tensor]:
        """The three raw level maps ``[B, 4 reg_max + nc, H/s, W/s]`` in any mode (for validation losses)."""
        return self.head.raw(self._features(x))

    def forward(self, x: torch.Tensor):
        """Train mode: list of 3 raw maps. Eval mode: ``[B, 4 + nc, A]`` decoded (cx, cy, w, h px; scores)."""
        return self.head(self._features(x))

    def fuse(self) -> "DetectionModel":
        """Fold every BatchNorm into its conv, in place (deploy-time conversion)."""
        for m in self.modules():
            if isinstance(m, B.Conv):
                m.fuse_bn()
        return self

    @property
    def is_fused(self) -> bool:
        return not any(isinstance(m, nn.BatchNorm2d) for m in self.modules())
