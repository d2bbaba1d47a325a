"""Network blocks of the YOLOv8 / YOLOv11 / ADG-YOLO family, written from their published descriptions.

Sources: YOLOv8 and YOLO11 (Jocher et al., Ultralytics, 2023/2024; architecture as documented), GhostNet
(Han et al., CVPR 2020: "GhostNet: More Features from Cheap Operations"), ADown (Wang et al., "YOLOv9: Learning
What You Want to Learn Using Programmable Gradient Information", 2024), DFL (Li et al., "Generalized Focal Loss",
NeurIPS 2020). Channel arithmetic follows the reference implementation exactly so that parameter counts match to
the unit; the code is our own.

Shapes: every block maps (B, c1, H, W) -> (B, c2, H', W') with H' = H (stride 1) or H / 2 (stride 2).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

# BatchNorm settings of the reference family (not PyTorch's defaults 1e-5 / 0.1).
BN_EPS = 1e-3
BN_MOMENTUM = 0.03


class _CatDenseGrads(torch.autograd.Function):
    """``torch.cat`` whose backward hands each input a dense gradient in that input's layout. The gradient of a
    concatenated input is a slice of the output's gradient, which in channels_last (and NCHW with batch > 1) is not
    dense; BatchNorm's and SiLU's backward kernels then take a generic path, ~9x slower on 16 x 16 x 160 x 160
    (5.2 ms against 0.6 ms a call on a 2-core AMD EPYC): copying the slice first costs a tenth of that."""

    @staticmethod
    def forward(ctx, dim: int, *xs: torch.Tensor) -> torch.Tensor:
        ctx.dim, ctx.sizes = dim, [x.shape[dim] for x in xs]
        ctx.formats = [torch.channels_last if x.dim() == 4 and x.shape[1] > 1 and x.stride(1) == 1
                       else torch.contiguous_format for x in xs]
        return torch.cat(xs, dim)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        parts = grad.split(ctx.sizes, ctx.dim)
        return (None, *(g.contiguous(memory_format=f) for g, f in zip(parts, ctx.formats)))


def _eager_autograd(*xs: torch.Tensor) -> bool:
    """Autograd records this op in eager mode: where the custom backward Functions here apply. Tracing, scripting,
    ONNX export and torch.compile see the plain op."""
    return (torch.is_grad_enabled() and any(x.requires_grad for x in xs) and not torch.jit.is_scripting()
            and not torch.jit.is_tracing() and not torch.compiler.is_compiling())


def cat(xs: list[torch.Tensor] | tuple[torch.Tensor, ...], dim: int = 1) -> torch.Tensor:
    """Concatenate; when autograd records it (training, eager), with dense gradients for the inputs (above)."""
    return _CatDenseGrads.apply(dim, *xs) if _eager_autograd(*xs) else torch.cat(xs, dim)


class _AvgPool2x2(torch.autograd.Function):
    """A 2 x 2 stride-1 average pool (ADown's) whose backward is the same pool over the gradient zero-padded by one:
    input pixel (i, j) gets a quarter of the output gradients at (i-1..i, j-1..j), exactly what the padded pool sums.
    PyTorch's own avg_pool2d backward is slow in bf16 channels_last: 4.5 ms against 1.6 ms on 16 x 64 x 80 x 80
    (2-core AMD EPYC Zen 5), a bf16 training step 3 % faster (250 against 258 ms); in fp32 the two are level, so
    fp32 keeps PyTorch's."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(x, 2, 1, 0, False, True)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        return F.avg_pool2d(grad, 2, 1, 1, False, True)


def avg_pool_2x2(x: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) -> (B, C, H-1, W-1), the mean of each 2 x 2 window; a faster backward when training in bf16 /
    fp16 (above)."""
    if x.dtype != torch.float32 and _eager_autograd(x):
        return _AvgPool2x2.apply(x)
    return F.avg_pool2d(x, 2, 1, 0, False, True)


def autopad(k: int, p: int | None = None, d: int = 1) -> int:
    """'Same' padding for an odd kernel ``k`` with dilation ``d``."""
    if p is not None:
        return p
    k = d * (k - 1) + 1
    return k // 2


class Conv(nn.Module):
    """Conv2d (no bias) -> BatchNorm2d -> SiLU. After ``fuse_bn`` the BN is folded into a biased conv."""

    def __init__(self, c1: int, c2: int, k: int = 1, s: int = 1, p: int | None = None, g: int = 1, d: int = 1,
                 act: bool = True):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, autopad(k, p, d), groups=g, dilation=d, bias=False)
        self.bn: nn.Module = nn.BatchNorm2d(c2, eps=BN_EPS, momentum=BN_MOMENTUM)
        self.act: nn.Module = nn.SiLU() if act else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))

    @torch.no_grad()
    def fuse_bn(self) -> None:
        """Fold BN into the conv: w' = w * g / sqrt(var + eps), b' = beta - mean * g / sqrt(var + eps).

        Computed in float64 and rounded once, so folding adds no more error than storing the weights."""
        if isinstance(self.bn, nn.Identity):
            return
        conv, bn = self.conv, self.bn
        w = conv.weight
        fused = nn.Conv2d(conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding,
                          dilation=conv.dilation, groups=conv.groups, bias=True).to(w.device, w.dtype)
        scale = bn.weight.double() / torch.sqrt(bn.running_var.double() + bn.eps)  # (c2,)
        fused.weight.copy_(w.double() * scale.view(-1, 1, 1, 1))
        fused.bias.copy_(bn.bias.double() - bn.running_mean.double() * scale)
        fused.weight.requires_grad_(w.requires_grad)
        self.conv, self.bn = fused, nn.Identity()


class DWConv(Conv):
    """Depth-wise Conv: groups = gcd(c1, c2) (= c1 when c1 == c2)."""

    def __init__(self, c1: int, c2: int, k: int = 1, s: int = 1, d: int = 1, act: bool = True):
        super().__init__(c1, c2, k, s, g=math.gcd(c1, c2), d=d, act=act)


class GhostConv(nn.Module):
    """Ghost convolution (GhostNet): half the outputs from a primary conv, half from a cheap 5x5 depth-wise conv."""

    def __init__(self, c1: int, c2: int, k: int = 1, s: int = 1, g: int = 1, act: bool = True):
        super().__init__()
        c_ = c2 // 2
        self.cv1 = Conv(c1, c_, k, s, None, g, act=act)
        self.cv2 = Conv(c_, c_, 5, 1, None, c_, act=act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv1(x)  # (B, c2/2, H', W')
        return cat((y, self.cv2(y)), 1)


class GhostBottleneck(nn.Module):
    """GhostNet bottleneck: GhostConv -> (depth-wise stride-2 conv) -> GhostConv, plus a residual path."""

    def __init__(self, c1: int, c2: int, k: int = 3, s: int = 1):
        super().__init__()
        c_ = c2 // 2
        self.conv = nn.Sequential(
            GhostConv(c1, c_, 1, 1),
            DWConv(c_, c_, k, s, act=False) if s == 2 else nn.Identity(),
            GhostConv(c_, c2, 1, 1, act=False),
        )
        self.shortcut = (nn.Sequential(DWConv(c1, c1, k, s, act=False), Conv(c1, c2, 1, 1, act=False))
                         if s == 2 else nn.Identity())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x) + self.shortcut(x)


class Bottleneck(nn.Module):
    """Two convs with an optional residual (only when c1 == c2)."""

    def __init__(self, c1: int, c2: int, shortcut: bool = True, g: int = 1, k: tuple[int, int] = (3, 3),
                 e: float = 0.5):
        super().__init__()
        c_ = int(c2 * e)
        self.cv1 = Conv(c1, c_, k[0], 1)
        self.cv2 = Conv(c_, c2, k[1], 1, g=g)
        self.add = shortcut and c1 == c2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C3(nn.Module):
    """CSP bottleneck with 3 convs (YOLOv5): cv3(cat(m(cv1(x)), cv2(x)))."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = True, g: int = 1, e: float = 0.5):
        super().__init__()
        c_ = int(c2 * e)
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c1, c_, 1, 1)
        self.cv3 = Conv(2 * c_, c2, 1)
        self.m: nn.Module = nn.Sequential(*(Bottleneck(c_, c_, shortcut, g, k=(1, 3), e=1.0) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cv3(cat((self.m(self.cv1(x)), self.cv2(x)), 1))


class C3Ghost(C3):
    """C3 whose bottlenecks are GhostBottlenecks (the ADG-YOLO replacement for C3k2)."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = True, g: int = 1, e: float = 0.5):
        super().__init__(c1, c2, n, shortcut, g, e)
        c_ = int(c2 * e)
        self.m = nn.Sequential(*(GhostBottleneck(c_, c_) for _ in range(n)))


class C3k(C3):
    """C3 with a configurable bottleneck kernel ``k`` (YOLO11)."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = True, g: int = 1, e: float = 0.5,
                 k: int = 3):
        super().__init__(c1, c2, n, shortcut, g, e)
        c_ = int(c2 * e)
        self.m = nn.Sequential(*(Bottleneck(c_, c_, shortcut, g, k=(k, k), e=1.0) for _ in range(n)))


class C2f(nn.Module):
    """CSP bottleneck with 2 convs, every bottleneck output concatenated (YOLOv8)."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = False, g: int = 1, e: float = 0.5):
        super().__init__()
        self.c = int(c2 * e)
        self.cv1 = Conv(c1, 2 * self.c, 1, 1)
        self.cv2 = Conv((2 + n) * self.c, c2, 1)
        self.m = nn.ModuleList(Bottleneck(self.c, self.c, shortcut, g, k=(3, 3), e=1.0) for _ in range(n))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = list(self.cv1(x).chunk(2, 1))  # 2 x (B, c, H, W)
        y.extend(m(y[-1]) for m in self.m)
        return self.cv2(cat(y, 1))  # (B, (2 + n) c, H, W) -> (B, c2, H, W)


class C3k2(C2f):
    """YOLO11's C2f variant whose inner blocks are Bottlenecks (e = 0.5) or, with ``c3k``, C3k blocks."""

    def __init__(self, c1: int, c2: int, n: int = 1, c3k: bool = False, e: float = 0.5, g: int = 1,
                 shortcut: bool = True):
        super().__init__(c1, c2, n, shortcut, g, e)
        self.m = nn.ModuleList(C3k(self.c, self.c, 2, shortcut, g) if c3k else Bottleneck(self.c, self.c, shortcut, g)
                               for _ in range(n))


class ADown(nn.Module):
    """YOLOv9's ADown: stride-2 downsampling by an average pool, then half the channels through a 3x3 stride-2 conv
    and half through max-pool + 1x1 conv."""

    def __init__(self, c1: int, c2: int):
        super().__init__()
        self.c = c2 // 2
        self.cv1 = Conv(c1 // 2, self.c, 3, 2, 1)
        self.cv2 = Conv(c1 // 2, self.c, 1, 1, 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = avg_pool_2x2(x)  # (B, c1, H-1, W-1)
        x1, x2 = x.chunk(2, 1)
        x1 = self.cv1(x1)  # (B, c2/2, H/2, W/2)
        x2 = self.cv2(F.max_pool2d(x2, 3, 2, 1))
        return cat((x1, x2), 1)


class SPPF(nn.Module):
    """Spatial pyramid pooling, fast (YOLOv5): three chained k x k max-pools, concatenated."""

    def __init__(self, c1: int, c2: int, k: int = 5):
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c_ * 4, c2, 1, 1)
        self.m = nn.MaxPool2d(kernel_size=k, stride=1, padding=k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = [self.cv1(x)]
        y.extend(self.m(y[-1]) for _ in range(3))
        return self.cv2(cat(y, 1))


class Attention(nn.Module):
    """Multi-head self-attention over the H*W positions with a depth-wise positional conv on V (YOLO11's PSA)."""

    def __init__(self, dim: int, num_heads: int = 8, attn_ratio: float = 0.5):
        super().__init__()
        self.num_heads = num_heads
        self.head_dim = dim // num_heads
        self.key_dim = int(self.head_dim * attn_ratio)
        self.scale = self.key_dim ** -0.5
        h = dim + self.key_dim * num_heads * 2
        self.qkv = Conv(dim, h, 1, act=False)
        self.proj = Conv(dim, dim, 1, act=False)
        self.pe = Conv(dim, dim, 3, 1, g=dim, act=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, C, H, W = x.shape
        N = H * W
        qkv = self.qkv(x)  # (B, C + 2 heads key_dim, H, W)
        q, k, v = qkv.view(B, self.num_heads, self.key_dim * 2 + self.head_dim, N).split(
            [self.key_dim, self.key_dim, self.head_dim], dim=2)  # (B, heads, d, N) each
        attn = ((q.transpose(-2, -1) @ k) * self.scale).softmax(dim=-1)  # (B, heads, N, N)
        x = (v @ attn.transpose(-2, -1)).view(B, C, H, W) + self.pe(v.reshape(B, C, H, W))
        return self.proj(x)


class PSABlock(nn.Module):
    """Attention + feed-forward, each with a residual."""

    def __init__(self, c: int, attn_ratio: float = 0.5, num_heads: int = 4, shortcut: bool = True):
        super().__init__()
        self.attn = Attention(c, attn_ratio=attn_ratio, num_heads=num_heads)
        self.ffn = nn.Sequential(Conv(c, c * 2, 1), Conv(c * 2, c, 1, act=False))
        self.add = shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(x) if self.add else self.attn(x)
        return x + self.ffn(x) if self.add else self.ffn(x)


class C2PSA(nn.Module):
    """CSP block with ``n`` PSA blocks on half the channels (YOLO11 layer 10)."""

    def __init__(self, c1: int, c2: int, n: int = 1, e: float = 0.5):
        super().__init__()
        if c1 != c2:
            raise ValueError(f"C2PSA needs c1 == c2, got {c1} and {c2}")
        self.c = int(c1 * e)
        self.cv1 = Conv(c1, 2 * self.c, 1, 1)
        self.cv2 = Conv(2 * self.c, c1, 1)
        self.m = nn.Sequential(*(PSABlock(self.c, attn_ratio=0.5, num_heads=max(self.c // 64, 1)) for _ in range(n)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a, b = self.cv1(x).split((self.c, self.c), dim=1)
        return self.cv2(cat((a, self.m(b)), 1))


class Concat(nn.Module):
    def __init__(self, dim: int = 1):
        super().__init__()
        self.d = dim

    def forward(self, xs: list[torch.Tensor]) -> torch.Tensor:
        return cat(xs, self.d)


class DFL(nn.Module):
    """Distribution Focal Loss integral (GFL): expectation of a softmax over ``reg_max`` bins, as a fixed 1x1 conv."""

    def __init__(self, reg_max: int = 16):
        super().__init__()
        self.conv = nn.Conv2d(reg_max, 1, 1, bias=False).requires_grad_(False)
        self.conv.weight.data[:] = torch.arange(reg_max, dtype=torch.float).view(1, reg_max, 1, 1)
        self.reg_max = reg_max

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, _, a = x.shape  # (B, 4 reg_max, A)
        x = x.view(b, 4, self.reg_max, a).transpose(2, 1).softmax(1)  # (B, reg_max, 4, A)
        return self.conv(x).view(b, 4, a)  # distances in grid units, (B, 4, A)
