"""Board-side detection on the RK3588S NPU with rknn-toolkit-lite2, through the same letterbox and
post-processing as every other backend (dsops.inference).

This module runs on the board (aarch64 Linux, Python 3.8-3.12), not on the exporting host. It needs only numpy,
OpenCV, rknn-toolkit-lite2 (which brings librknnrt.so's Python binding), dsops' numpy-only inference package and
its one image reader (dsops.core.image):

    pip install rknn-toolkit-lite2 numpy opencv-python-headless
    pip install --no-deps dsops            # or put the dsops source folder on PYTHONPATH
    python -m dsops.export.rknn_lite exports/adg/model-rk3588-int8.rknn frame.jpg --conf 0.25

The librknnrt.so on the board must be at least as new as the toolkit that converted the model (an older runtime
fails with "Invalid RKNN model version"). The input size is read from export.json beside the model when present.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from dsops.inference import Detections, letterbox, postprocess_rknn

CORE_MASKS = ("auto", "0", "1", "2", "0_1", "0_1_2")


class RknnLiteDetector:
    """``detector(rgb_uint8_hwc) -> Detections`` in original-image pixels."""

    def __init__(self, model: str | Path, imgsz: int | None = None, core_mask: str = "auto", conf: float = 0.25,
                 iou: float = 0.7, max_det: int = 300):
        from rknnlite.api import RKNNLite  # only on the board

        self.imgsz = imgsz or imgsz_from_export(Path(model)) or 640
        self.conf, self.iou, self.max_det = conf, iou, max_det
        self.rknn = RKNNLite()
        mask = {"auto": RKNNLite.NPU_CORE_AUTO, "0": RKNNLite.NPU_CORE_0, "1": RKNNLite.NPU_CORE_1,
                "2": RKNNLite.NPU_CORE_2, "0_1": RKNNLite.NPU_CORE_0_1, "0_1_2": RKNNLite.NPU_CORE_0_1_2}[core_mask]
        if self.rknn.load_rknn(str(model)) != 0:
            raise RuntimeError(f"{model}: rknn-toolkit-lite2 could not load the model (see its log above)")
        if self.rknn.init_runtime(core_mask=mask) != 0:
            raise RuntimeError("init_runtime failed: is this an RK3588/RK3588S with the NPU driver and a "
                               "librknnrt.so at least as new as the converting toolkit?")

    def __call__(self, rgb: np.ndarray) -> Detections:
        img, lb = letterbox(rgb, self.imgsz)
        # NHWC uint8: the model divides by 255 on the NPU (mean 0, std 255 were set at conversion)
        outs = self.rknn.inference(inputs=[img[None]])
        if outs is None:
            raise RuntimeError("RKNN inference returned no outputs (see the runtime log above)")
        return postprocess_rknn([np.asarray(o, dtype=np.float32) for o in outs], lb, conf=self.conf, iou=self.iou,
                                max_det=self.max_det)

    def close(self) -> None:
        self.rknn.release()


def imgsz_from_export(model: Path) -> int | None:
    meta = model.with_name("export.json")
    if meta.is_file():
        return int(json.loads(meta.read_text(encoding="utf-8"))["config"]["imgsz"])
    return None


def main(argv: list[str] | None = None) -> int:
    from dsops.core.image import ImageError, read_image

    ap = argparse.ArgumentParser(prog="python -m dsops.export.rknn_lite", description=__doc__.splitlines()[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("images", nargs="+", type=Path)
    ap.add_argument("--imgsz", type=int)
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.7)
    ap.add_argument("--core-mask", choices=CORE_MASKS, default="auto")
    args = ap.parse_args(argv)
    det = RknnLiteDetector(args.model, args.imgsz, args.core_mask, args.conf, args.iou)
    try:
        for path in args.images:
            try:
                rgb = read_image(path)  # the one reader: the pixels as training saw them (EXIF ignored)
            except ImageError as e:
                print(e, file=sys.stderr)
                return 1
            d = det(rgb)
            print(json.dumps({"image": str(path), "detections": [
                {"cls": int(c), "conf": round(float(s), 4), "xyxy": [round(float(v), 1) for v in b]}
                for b, s, c in zip(d.xyxy, d.conf, d.cls)]}))
    finally:
        det.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
