"""Model backends for deployment: one small interface over a .pt checkpoint, an ONNX model (FP32 or INT8) and,
on the board, an .rknn model. Every backend letterboxes the frame and ends in the shared post-processing
(dsops.inference), so all three produce comparable Detections.

    backend = load_backend("model.onnx")
    dets = backend.detect(rgb_uint8, conf=0.25, iou=0.7)     # Detections in original pixels
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from dsops.core.errors import UsageError
from dsops.inference import Detections, letterbox, postprocess_decoded, postprocess_rknn, to_input_tensor


class Backend:
    kind: str = ""
    names: list[str]
    imgsz: tuple[int, int]        # network input (h, w)

    def raw(self, img_lb: np.ndarray):
        """Letterboxed (h, w, 3) uint8 RGB -> the head's outputs."""
        raise NotImplementedError

    def head(self) -> str:
        return "decoded"

    def detect(self, rgb: np.ndarray, conf: float = 0.25, iou: float = 0.7, max_det: int = 300) -> Detections:
        img, lb = letterbox(rgb, self.imgsz)
        out = self.raw(img)
        if self.head() == "rknn":
            return postprocess_rknn(list(out), lb, conf=conf, iou=iou, max_det=max_det, imgsz=self.imgsz)
        return postprocess_decoded(out, lb, conf=conf, iou=iou, max_det=max_det)


def _hw(imgsz) -> tuple[int, int]:
    if isinstance(imgsz, int):
        return imgsz, imgsz
    return int(imgsz[0]), int(imgsz[1])


class TorchBackend(Backend):
    kind = "torch"

    def __init__(self, path: Path, imgsz=None, precision: str = "fp32", device: str = "cpu"):
        from dsops.evaluate.predict import TorchBackend as _Torch
        from dsops.train.checkpoint import load_model

        model, meta = load_model(path, device=device)
        self.names = list(meta.get("names") or [])
        train_imgsz = (meta.get("train_config") or {}).get("imgsz", 640)
        self.imgsz = _hw(imgsz or train_imgsz)
        self._run = _Torch(model, device=device, precision=precision, channels_last=precision != "fp32")

    def raw(self, img_lb):
        return self._run(img_lb[None])


class OnnxBackend(Backend):
    kind = "onnx"

    def __init__(self, path: Path, imgsz=None, threads: int | None = None):
        import onnxruntime as ort

        from dsops.models.export_onnx import read_metadata

        meta = read_metadata(path)
        so = ort.SessionOptions()
        if threads:
            so.intra_op_num_threads = threads
        self.session = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        self.input = self.session.get_inputs()[0]
        self.names = list(meta.get("names") or [])
        self._head = meta.get("head") or ("rknn" if len(self.session.get_outputs()) > 1 else "decoded")
        shape = self.input.shape[2:]
        fixed = tuple(shape) if all(isinstance(v, int) for v in shape) else None
        self.imgsz = _hw(imgsz or meta.get("imgsz") or fixed or 640)
        if fixed and self.imgsz != fixed:
            raise UsageError(f"{path} has a fixed input of {fixed[1]}x{fixed[0]}, not {self.imgsz[1]}x{self.imgsz[0]}",
                             fix="drop --imgsz or re-export at that size")

    def head(self) -> str:
        return self._head

    def raw(self, img_lb):
        outs = self.session.run(None, {self.input.name: to_input_tensor(img_lb)})
        return outs if self._head == "rknn" else outs[0]


class RknnBackend(Backend):
    """The NPU on the board through Rockchip's rknn-toolkit-lite2 (RKNNLite); the model takes NHWC uint8 and
    normalises inside (the export sets mean 0 / std 255). Uses dsops.export.rknn_lite when it provides a runner."""
    kind = "rknn"

    def __init__(self, path: Path, imgsz=None, names: list[str] | None = None):
        try:
            from rknnlite.api import RKNNLite
        except ImportError as e:
            raise UsageError("an .rknn model runs only on the Rockchip board with rknn-toolkit-lite2 installed",
                             fix="on the host, run the ONNX model instead (the same post-processing)") from e
        self.rknn = RKNNLite()
        if self.rknn.load_rknn(str(path)) != 0 or self.rknn.init_runtime() != 0:
            raise UsageError(f"RKNNLite could not load {path}", fix="check the toolkit version used to convert it")
        sidecar = Path(path).with_suffix(".json")
        meta = {}
        if sidecar.is_file():
            import json

            meta = json.loads(sidecar.read_text(encoding="utf-8"))
        self.names = list(names or meta.get("names") or [])
        self.imgsz = _hw(imgsz or meta.get("imgsz") or 640)

    def head(self) -> str:
        return "rknn"

    def raw(self, img_lb):
        return self.rknn.inference(inputs=[img_lb[None]])


def load_backend(path: str | os.PathLike, imgsz=None, **kwargs) -> Backend:
    path = Path(path)
    if not path.is_file():
        raise UsageError("model not found", file=str(path), fix="pass a .pt checkpoint, an .onnx or an .rknn model")
    suffix = path.suffix.lower()
    if suffix == ".pt":
        return TorchBackend(path, imgsz, **kwargs)
    if suffix == ".onnx":
        return OnnxBackend(path, imgsz, **kwargs)
    if suffix == ".rknn":
        return RknnBackend(path, imgsz, **kwargs)
    raise UsageError(f"unknown model type {suffix!r}", file=str(path), fix="use a .pt, .onnx or .rknn model")
