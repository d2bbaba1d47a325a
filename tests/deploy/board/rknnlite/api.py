"""A stand-in for rknn-toolkit-lite2's ``RKNNLite`` on the host: the board guide's test runs dsops' board path with
it where the NPU would run the .rknn model.

It runs the FP32 ONNX the .rknn was converted from (``model-fp32.onnx``: the rknn head, the same nine outputs in
the same order and layout) with ONNX Runtime, and takes what the real runtime takes: a list of one NHWC uint8
array (``data_format`` None or "nhwc"; "nchw" is transposed, as the real one does), normalised as the conversion
set it (mean 0, std 255). ``load_rknn`` refuses a file other than the .rknn export.json describes, and the ONNX
other than the one it describes, so the stand-in cannot run some other model.

$RKNNLITE_STANDIN_ONNX names the ONNX (the board folder has only the .rknn). Its imports (onnxruntime) are the
stand-in's, not the board's: the test's sitecustomize lets them through for this package only.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


class RKNNLite:
    NPU_CORE_AUTO, NPU_CORE_0, NPU_CORE_1, NPU_CORE_2 = 0, 1, 2, 4
    NPU_CORE_0_1, NPU_CORE_0_1_2 = 3, 7

    def __init__(self, verbose: bool = False, verbose_file: str | None = None):
        self.session = None
        self.ready = False

    def load_rknn(self, path: str) -> int:
        rknn = Path(path)
        record = json.loads(rknn.with_name("export.json").read_text(encoding="utf-8"))
        arts = record["artefacts"]
        onnx = Path(os.environ["RKNNLITE_STANDIN_ONNX"])
        if rknn.name != arts["rknn"]["path"] or _sha256(rknn) != arts["rknn"]["sha256"]:
            print(f"E RKNN: {rknn} is not the .rknn export.json describes")
            return -1
        if onnx.name != arts["fp32_onnx"]["path"] or _sha256(onnx) != arts["fp32_onnx"]["sha256"]:
            print(f"E RKNN: {onnx} is not the FP32 ONNX the .rknn was converted from")
            return -1
        import onnxruntime as ort

        opts = ort.SessionOptions()
        opts.intra_op_num_threads = opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(onnx), opts, providers=["CPUExecutionProvider"])
        _, _, self.h, self.w = self.session.get_inputs()[0].shape  # static 1x3xHxW
        return 0

    def init_runtime(self, target=None, device_id=None, core_mask: int = NPU_CORE_AUTO) -> int:
        if self.session is None or core_mask not in (0, 1, 2, 4, 3, 7):
            return -1
        self.ready = True
        return 0

    def inference(self, inputs, data_type=None, data_format=None, inputs_pass_through=None, get_frame_id=False):
        if not self.ready or len(inputs) != 1:
            print("E RKNN: inference needs init_runtime and one input")
            return None
        x = np.asarray(inputs[0])
        if data_format == "nchw":
            x = x.transpose(0, 2, 3, 1)
        if x.dtype != np.uint8 or x.shape != (1, self.h, self.w, 3):
            print(f"E RKNN: the input must be (1, {self.h}, {self.w}, 3) uint8 NHWC, got {x.shape} {x.dtype}")
            return None
        nchw = np.ascontiguousarray(x.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0  # mean 0, std 255
        return list(self.session.run(None, {self.session.get_inputs()[0].name: nchw}))

    def release(self) -> None:
        self.session, self.ready = None, False
