"""The one way dsops runs a model: a ``Backend`` over a PyTorch checkpoint, an ONNX model (FP32 or ORT INT8) or, on
the board, an .rknn model. Every backend takes letterboxed uint8 RGB and ends in the shared post-processing, so
training's validation, `dsops eval`, the INT8 export's side-by-side table, `dsops detect`, prelabel and the
deploy evaluation all score the same Detections.

    backend = load_backend("model.onnx")                  # or RUN/best.pt, model-int8.onnx, model.rknn
    dets = backend.detect(rgb_uint8, conf=0.25, iou=0.7)  # Detections in original pixels

A backend implements ``run`` (a batch at once) or ``raw`` (one image; ``run`` then loops). The RKNN simulator is
the one runtime outside: it exists only inside RKNN Toolkit 2's isolated environment, during conversion
(dsops.export.rknn_convert), and its raw outputs go through the same ``Backend.postprocess`` rule.

Importing this module needs numpy only; torch, onnxruntime and rknnlite are imported by the backend that uses
them (the board has no torch).
"""
from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError, UsageError
from dsops.inference.letterbox import Letterbox, input_hw, letterbox, to_input_tensor
from dsops.inference.postprocess import Detections, postprocess_decoded, postprocess_rknn


class Backend:
    """``kind`` names the runtime; ``head`` is "decoded" ([B, 4 + nc, A]) or "rknn" (nine maps per image)."""

    kind: str = ""
    head: str = "decoded"
    names: list[str]
    imgsz: tuple[int, int]        # network input (h, w)

    def raw(self, img_lb: np.ndarray):
        """One letterboxed (h, w, 3) uint8 RGB image -> the head's outputs (an array, or a list of arrays), each
        with a leading batch dimension of 1."""
        raise NotImplementedError(f"{type(self).__name__} implements neither run() nor raw()")

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        """Letterboxed (B, h, w, 3) uint8 RGB -> the head's outputs, each with the batch first."""
        per_image = [_as_list(self.raw(img)) for img in batch]
        return [np.concatenate(parts) for parts in zip(*per_image)]

    def postprocess(self, outputs: list[np.ndarray], index: int, lb: Letterbox | None, conf: float = 0.25,
                    iou: float = 0.7, max_det: int = 300) -> Detections:
        """Image ``index`` of ``run``'s outputs -> Detections (original pixels when ``lb`` is given)."""
        one = [np.asarray(o[index:index + 1], dtype=np.float32) for o in outputs]
        if self.head == "rknn":
            return postprocess_rknn(one, lb, conf=conf, iou=iou, max_det=max_det, imgsz=self.imgsz)
        return postprocess_decoded(one[0], lb, conf=conf, iou=iou, max_det=max_det)

    def detect_batch(self, images: list[np.ndarray], conf: float = 0.25, iou: float = 0.7,
                     max_det: int = 300) -> list[Detections]:
        boxed = [letterbox(rgb, self.imgsz) for rgb in images]
        outs = self.run(np.stack([img for img, _ in boxed]))
        return [self.postprocess(outs, i, lb, conf, iou, max_det) for i, (_, lb) in enumerate(boxed)]

    def detect(self, rgb: np.ndarray, conf: float = 0.25, iou: float = 0.7, max_det: int = 300) -> Detections:
        return self.detect_batch([rgb], conf, iou, max_det)[0]

    def close(self) -> None:
        """Free the runtime (the NPU context on the board); the others need nothing."""


def _as_list(out) -> list[np.ndarray]:
    return list(out) if isinstance(out, (list, tuple)) else [out]


class TorchBackend(Backend):
    """A PyTorch detector; ``precision`` "bf16" / "fp16" runs under autocast, "fp32" plainly. The model is put in
    eval mode for each batch and back in the mode it had (training's validation runs between train steps)."""

    kind = "torch"

    def __init__(self, model, *, names=(), imgsz=640, device="cpu", precision: str = "fp32",
                 channels_last: bool | None = None, meta: dict | None = None):
        import torch

        self.model, self.device, self.precision = model, torch.device(device), precision
        self.channels_last = precision != "fp32" if channels_last is None else channels_last
        self.names, self.imgsz, self.meta = list(names), input_hw(imgsz), meta or {}

    @classmethod
    def load(cls, path: str | os.PathLike, imgsz=None, device="cpu", precision: str = "fp32",
             channels_last: bool | None = None) -> "TorchBackend":
        """A checkpoint written by `dsops train` (its EMA weights, class names and training input size)."""
        from dsops.models.checkpoint import load_model

        model, meta = load_model(path, device=device)
        train_imgsz = (meta.get("train_config") or {}).get("imgsz", 640)
        return cls(model, names=meta.get("names") or [], imgsz=imgsz or train_imgsz, device=device,
                   precision=precision, channels_last=channels_last, meta=meta)

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        import torch

        from dsops.core.device import autocast

        with torch.no_grad():
            x = torch.from_numpy(np.ascontiguousarray(batch)).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
            if self.channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            was_training = self.model.training
            self.model.eval()
            try:
                with autocast(self.device, self.precision):
                    out = self.model(x)
            finally:
                self.model.train(was_training)
        return [out.float().cpu().numpy()]


def ort_session(path: str | os.PathLike, threads: int | None = None):
    """An ONNX Runtime CPU session; ``threads`` pins intra-op threads (1 for latency figures)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    if threads:
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # ORT raises several types for bad graphs; say which file, keep the cause
        raise DataError(f"ONNX Runtime cannot load the model: {e}", file=str(path),
                        fix="re-export it with `dsops export onnx`") from e


class OnnxBackend(Backend):
    """An ONNX model on ONNX Runtime's CPU provider: dsops' FP32 export (either head) or its INT8 QDQ model.
    Names, head and input size come from the dsops metadata in the file."""

    kind = "onnx"

    def __init__(self, path: str | os.PathLike, imgsz=None, threads: int | None = None):
        from dsops.models.export_onnx import read_metadata

        meta = read_metadata(path)
        self.path = Path(path)
        self.session = ort_session(path, threads)
        self.input = self.session.get_inputs()[0]
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.names = list(meta.get("names") or [])
        self.head = meta.get("head") or ("rknn" if len(self.output_names) > 1 else "decoded")
        batch, *shape = self.input.shape[:1] + self.input.shape[2:]
        fixed = tuple(shape) if all(isinstance(v, int) for v in shape) else None
        self.fixed_batch = batch if isinstance(batch, int) else None
        self.imgsz = input_hw(imgsz or meta.get("imgsz") or fixed or 640)
        if fixed and self.imgsz != fixed:
            raise UsageError(f"{path} has a fixed input of {fixed[1]}x{fixed[0]}, not {self.imgsz[1]}x{self.imgsz[0]}",
                             fix="drop --imgsz or re-export at that size")

    def raw(self, img_lb):
        return self.session.run(None, {self.input.name: to_input_tensor(img_lb)})

    def run(self, batch: np.ndarray) -> list[np.ndarray]:
        if self.fixed_batch == 1 or len(batch) == 1:
            return super().run(batch)
        x = np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0
        return self.session.run(None, {self.input.name: x})


def export_record(model: Path) -> dict:
    """export.json beside an exported model (written by `dsops export int8`), or {}."""
    path = Path(model).with_name("export.json")
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


RKNN_CORE_MASKS = ("auto", "0", "1", "2", "0_1", "0_1_2")


class RknnLiteBackend(Backend):
    """The RK3588S NPU through Rockchip's rknn-toolkit-lite2 (RKNNLite), on the board. The model takes NHWC uint8
    and normalises inside (the export sets mean 0 / std 255). Input size and names come from export.json beside it."""

    kind = "rknn"
    head = "rknn"

    def __init__(self, path: str | os.PathLike, imgsz=None, names: list[str] | None = None, core_mask: str = "auto"):
        try:
            from rknnlite.api import RKNNLite
        except ImportError as e:
            raise UsageError("an .rknn model runs only on the Rockchip board with rknn-toolkit-lite2 installed",
                             fix="on the host, run the ONNX model instead (the same post-processing)") from e
        if core_mask not in RKNN_CORE_MASKS:
            raise UsageError(f"unknown NPU core mask {core_mask!r}", fix=f"use one of {', '.join(RKNN_CORE_MASKS)}")
        record = export_record(Path(path))
        self.names = list(names or (record.get("source") or {}).get("names") or [])
        self.imgsz = input_hw(imgsz or (record.get("config") or {}).get("imgsz") or 640)
        self.rknn = RKNNLite()
        if self.rknn.load_rknn(str(path)) != 0:
            raise UsageError(f"rknn-toolkit-lite2 could not load {path} (see its log above)",
                             fix="check the toolkit version used to convert it")
        mask = getattr(RKNNLite, "NPU_CORE_AUTO" if core_mask == "auto" else f"NPU_CORE_{core_mask}")
        if self.rknn.init_runtime(core_mask=mask) != 0:
            raise UsageError("RKNNLite init_runtime failed", fix="run on an RK3588/RK3588S with the NPU driver and a "
                             "librknnrt.so at least as new as the converting toolkit")

    def raw(self, img_lb):
        outs = self.rknn.inference(inputs=[img_lb[None]])
        if outs is None:
            raise DataError("RKNN inference returned no outputs (see the runtime log above)")
        return [np.asarray(o, dtype=np.float32) for o in outs]

    def close(self) -> None:
        self.rknn.release()


def load_backend(path: str | os.PathLike, imgsz=None, **kwargs) -> Backend:
    """A run folder or .pt (PyTorch), an .onnx (ONNX Runtime) or an .rknn (the board's NPU) -> its Backend.
    ``kwargs`` go to the backend (``threads`` for ONNX; ``device`` / ``precision`` for torch; ``core_mask``)."""
    from dsops.inference.weights import model_file

    path = model_file(path)
    if not path.is_file():
        raise UsageError("model not found", file=str(path), fix="pass a run folder, a .pt, an .onnx or an .rknn model")
    suffix = path.suffix.lower()
    if suffix == ".pt":
        return TorchBackend.load(path, imgsz, **kwargs)
    if suffix == ".onnx":
        return OnnxBackend(path, imgsz, **kwargs)
    if suffix == ".rknn":
        return RknnLiteBackend(path, imgsz, **kwargs)
    raise UsageError(f"unknown model type {suffix!r}", file=str(path), fix="use a .pt, .onnx or .rknn model")


def latency_ms(backend: Backend, img_lb: np.ndarray, runs: int, warmup: int = 2) -> float:
    """Median wall time of one ``run`` of one letterboxed image, after ``warmup`` runs."""
    batch = img_lb[None]
    for _ in range(warmup):
        backend.run(batch)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        backend.run(batch)
        times.append((time.perf_counter() - t) * 1000)
    return float(statistics.median(times))
