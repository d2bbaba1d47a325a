"""Board-side detection on the RK3588S NPU with rknn-toolkit-lite2: ``RknnLiteBackend`` (dsops.inference), the
same letterbox and post-processing as every other backend, as a small command.

This runs on the board (aarch64 Linux, Python 3.10-3.12), not on the exporting host. It needs only numpy, OpenCV,
rknn-toolkit-lite2 (which brings librknnrt.so's Python binding), dsops' numpy-only inference package and its one
image reader (dsops.core.image):

    pip install rknn-toolkit-lite2 numpy opencv-python-headless
    pip install --no-deps dsops            # or put the dsops source folder on PYTHONPATH
    python -m dsops.inference.rknn_lite exports/adg/model-rk3588-int8.rknn frame.jpg --conf 0.25

The librknnrt.so on the board must be at least as new as the toolkit that converted the model (an older runtime
fails with "Invalid RKNN model version"). Input size and class names are read from export.json beside the model.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dsops.inference.backends import RKNN_CORE_MASKS, RknnLiteBackend


def main(argv: list[str] | None = None) -> int:
    from dsops.core.errors import DsopsError
    from dsops.core.image import read_image

    ap = argparse.ArgumentParser(prog="python -m dsops.inference.rknn_lite", description=__doc__.splitlines()[0])
    ap.add_argument("model", type=Path)
    ap.add_argument("images", nargs="+", type=Path)
    ap.add_argument("--imgsz", type=int, help="network input side (default: export.json beside the model, else 640)")
    ap.add_argument("--conf", type=float, default=0.25)
    ap.add_argument("--iou", type=float, default=0.7)
    ap.add_argument("--core-mask", choices=RKNN_CORE_MASKS, default="auto")
    args = ap.parse_args(argv)
    try:
        backend = RknnLiteBackend(args.model, args.imgsz, core_mask=args.core_mask)
    except DsopsError as e:
        print(e, file=sys.stderr)
        return e.exit_code
    try:
        for path in args.images:
            try:
                rgb = read_image(path)  # the one reader: the pixels as training saw them (EXIF ignored)
            except DsopsError as e:
                print(e, file=sys.stderr)
                return e.exit_code
            d = backend.detect(rgb, conf=args.conf, iou=args.iou)
            names = backend.names
            print(json.dumps({"image": str(path), "detections": [
                {"cls": int(c), **({"name": names[int(c)]} if int(c) < len(names) else {}),
                 "conf": round(float(s), 4), "xyxy": [round(float(v), 1) for v in b]}
                for b, s, c in zip(d.xyxy, d.conf, d.cls)]}))
    finally:
        backend.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
