"""Run a detector over manifest samples through the deployment path: letterbox -> backend -> postprocess_decoded.

A backend is any callable taking a letterboxed uint8 RGB batch ``(B, H, W, 3)`` and returning the decoded head
output ``(B, 4 + nc, A)`` (cx, cy, w, h input pixels; scores). ``TorchBackend`` wraps a PyTorch model; the export
code plugs ONNX Runtime / RKNN in the same way, so every backend is scored by the same code.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np
import torch

from dsops.core.manifest import Manifest
from dsops.core.types import Sample
from dsops.core.image import read_image
from dsops.inference import Detections, letterbox, postprocess_decoded

Backend = Callable[[np.ndarray], np.ndarray]


class TorchBackend:
    """A PyTorch model as a backend; ``precision`` "bf16" / "fp16" runs under autocast, "fp32" plainly."""

    def __init__(self, model: torch.nn.Module, device: str | torch.device = "cpu", precision: str = "fp32",
                 channels_last: bool = False):
        self.model, self.device, self.precision, self.channels_last = model, torch.device(device), precision, channels_last

    @torch.no_grad()
    def __call__(self, batch: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(batch).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        was_training = self.model.training
        self.model.eval()
        try:
            with autocast(self.device, self.precision):
                out = self.model(x)
        finally:
            self.model.train(was_training)
        return out.float().cpu().numpy()


def autocast(device: torch.device, precision: str):
    if precision == "fp32":
        return torch.autocast(device.type, enabled=False)
    return torch.autocast(device.type, dtype=torch.bfloat16 if precision == "bf16" else torch.float16)


def predict(model_or_backend, manifest: Manifest, samples: list[Sample], imgsz: int, conf: float = 0.001,
            iou: float = 0.7, max_det: int = 300, batch: int = 16, speed: dict | None = None,
            progress: bool = False) -> dict[str, Detections]:
    """-> {sample.key: Detections in original-image pixels}. ``speed``, if given, receives ms per image for
    "preprocess", "inference" and "postprocess"."""
    backend = TorchBackend(model_or_backend) if isinstance(model_or_backend, torch.nn.Module) else model_or_backend
    out: dict[str, Detections] = {}
    t_pre = t_inf = t_post = 0.0
    chunks = range(0, len(samples), batch)
    if progress:
        from tqdm import tqdm
        chunks = tqdm(chunks, desc="predict", unit="batch", leave=False)
    for start in chunks:
        part = samples[start:start + batch]
        t0 = time.perf_counter()
        imgs, boxes = [], []
        for s in part:
            img, lb = letterbox(read_image(manifest.image_path(s)), imgsz)
            imgs.append(img)
            boxes.append(lb)
        x = np.stack(imgs)
        t1 = time.perf_counter()
        y = backend(x)
        t2 = time.perf_counter()
        for s, lb, yi in zip(part, boxes, y):
            out[s.key] = postprocess_decoded(yi[None], lb, conf=conf, iou=iou, max_det=max_det)
        t3 = time.perf_counter()
        t_pre, t_inf, t_post = t_pre + t1 - t0, t_inf + t2 - t1, t_post + t3 - t2
    if speed is not None and samples:
        n = len(samples)
        speed.update(preprocess=1e3 * t_pre / n, inference=1e3 * t_inf / n, postprocess=1e3 * t_post / n,
                     batch=batch)
    return out
