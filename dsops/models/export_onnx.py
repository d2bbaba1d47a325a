"""ONNX export of a detector with one of two heads, through torch's TorchScript exporter (``dynamo=False``; the
dynamo exporter needs onnxscript, which dsops does not depend on).

Heads:
  * ``rknn`` (default, for the RK3588S NPU): per stride 8, 16, 32 the raw DFL box logits ``[1, 4 reg_max, H, W]``,
    sigmoid class scores ``[1, nc, H, W]`` and ``clamp(sum of scores, 0, 1)`` ``[1, 1, H, W]``: nine outputs, no
    decoding in the graph. This is the layout of Rockchip's rknn_model_zoo YOLO11 post-processing; keeping
    coordinates (0..640) and scores (0..1) in separate tensors lets each get its own INT8 scale.
  * ``decoded``: ``[1, 4 + nc, A]``, cx, cy, w, h in input pixels and sigmoid scores (the eval-mode forward).
The model is BN-fused and in eval mode in the exported graph; the input is a static ``1 x 3 x H x W`` float tensor
in [0, 1], RGB. The model config, class names, head and image size are stored as ONNX metadata.
"""
from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import torch
from torch import nn

from dsops.core.errors import UsageError
from dsops.core.types import HEADS

OPSET_MIN, OPSET_MAX = 13, 19  # RKNN Toolkit 2 accepts opsets up to 19
INPUT_NAME = "images"


class RknnHead(nn.Module):
    """Wraps a DetectionModel so that forward returns the nine rknn-layout maps."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        head = self.model.head
        outs = []
        for i, f in enumerate(self.model._features(x)):
            box = head.cv2[i](f)                  # (1, 4 reg_max, H, W) raw DFL logits
            cls = head.cv3[i](f).sigmoid()        # (1, nc, H, W)
            outs += [box, cls, cls.sum(1, keepdim=True).clamp(0, 1)]  # score sum lets the NPU skip empty cells
        return tuple(outs)


def output_names(head: str, nl: int = 3, strides=(8, 16, 32)) -> list[str]:
    if head == "decoded":
        return ["output0"]
    return [f"{kind}_s{int(s)}" for s in strides[:nl] for kind in ("box", "cls", "score_sum")]


def export_model(model: nn.Module, head: str) -> nn.Module:
    """A fused, eval-mode copy of ``model`` wrapped to produce ``head``'s outputs (what the ONNX graph computes)."""
    if head not in HEADS:
        raise UsageError(f"unknown head {head!r}", fix=f"choose one of {', '.join(HEADS)}")
    m = copy.deepcopy(model).float().eval().fuse()
    for p in m.parameters():
        p.requires_grad_(False)
    return RknnHead(m) if head == "rknn" else m


def export_onnx(model: nn.Module, path: str | Path, imgsz: int | tuple[int, int] = 640, head: str = "rknn",
                opset: int = 19, names: list[str] | None = None) -> Path:
    """Write ``model`` as ONNX to ``path`` (atomically) and return the path.

    ``imgsz`` is an int or (h, w), each a multiple of the largest stride (32)."""
    import onnx

    from dsops.core.io import atomic_write_bytes

    if not OPSET_MIN <= int(opset) <= OPSET_MAX:
        raise UsageError(f"opset {opset} is outside {OPSET_MIN}..{OPSET_MAX}",
                         fix=f"RKNN Toolkit 2 accepts opsets up to {OPSET_MAX}; pass --opset {OPSET_MAX}")
    h, w = (imgsz, imgsz) if isinstance(imgsz, int) else (int(imgsz[0]), int(imgsz[1]))
    smax = int(model.stride.max())
    if h % smax or w % smax or h <= 0 or w <= 0:
        raise UsageError(f"image size {h}x{w} is not a multiple of the model's largest stride {smax}",
                         fix=f"use e.g. {max(smax, round(h / smax) * smax)}")
    if names is not None and len(names) != model.nc:
        raise UsageError(f"{len(names)} class names for a model with nc={model.nc}",
                         fix="pass one name per class, in class-index order")
    wrapped = export_model(model, head)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.export.tmp")
    outs = output_names(head, len(model.stride), model.stride.tolist())
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # the TorchScript exporter is deprecated in favour of dynamo, which needs onnxscript: chosen on purpose
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            torch.onnx.export(wrapped, (torch.zeros(1, 3, h, w),), str(tmp), dynamo=False, opset_version=int(opset),
                              input_names=[INPUT_NAME], output_names=outs, do_constant_folding=True)
        proto = onnx.load(str(tmp))
    finally:
        tmp.unlink(missing_ok=True)
    onnx.checker.check_model(proto)
    cfg = model.config
    meta = {
        "dsops.model_config": json.dumps(cfg.to_dict()),
        "dsops.names": json.dumps(list(names) if names else [f"class{i}" for i in range(cfg.nc)]),
        "dsops.head": head, "dsops.imgsz": json.dumps([h, w]), "dsops.stride": json.dumps(model.stride.tolist()),
        "dsops.reg_max": str(cfg.reg_max), "dsops.input": "RGB float32 [0,1], letterboxed with gray 114",
    }
    for k, v in meta.items():
        proto.metadata_props.add(key=k, value=v)
    proto.producer_name = "dsops"
    data = proto.SerializeToString()
    n_params = sum(p.numel() for p in wrapped.parameters())
    if len(data) < 2 * n_params:  # fp32 weights are 4 bytes each; far below that means the weights went missing
        raise RuntimeError(f"exported ONNX is implausibly small ({len(data)} bytes for {n_params} parameters)")
    atomic_write_bytes(path, data)
    return path


def read_metadata(path: str | Path) -> dict:
    """The dsops metadata of an exported ONNX file (model config, names, head, imgsz, stride)."""
    import onnx

    proto = onnx.load(str(path), load_external_data=False)
    meta = {p.key: p.value for p in proto.metadata_props if p.key.startswith("dsops.")}
    out = {}
    for k, v in meta.items():
        key = k.removeprefix("dsops.")
        try:
            out[key] = json.loads(v)
        except json.JSONDecodeError:
            out[key] = v
    return out
