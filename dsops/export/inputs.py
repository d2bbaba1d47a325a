"""Network inputs written once, read by every backend: letterboxed uint8 RGB as (1, 3, H, W) ``.npy`` files.

uint8 NCHW is what the RKNN toolkit reads from a calibration ``.npy`` (it applies mean 0 / std 255 itself, as the
NPU will on the board); ONNX Runtime gets the same array divided by 255. One file per image keeps the worker in the
isolated environment and the main process on exactly the same pixels.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError
from dsops.core.manifest import Manifest
from dsops.core.types import Sample
from dsops.inference import Letterbox, letterbox


@dataclass(frozen=True)
class PreparedImage:
    key: str            # Sample.key
    image: str          # the original image file
    sha256: str         # of the original image bytes (as recorded in the manifest)
    array: Path         # (1, 3, imgsz, imgsz) uint8 .npy
    lb: Letterbox

    def load(self) -> np.ndarray:
        return np.load(self.array)

    def load_nhwc(self) -> np.ndarray:
        """(1, H, W, 3) uint8: what a dsops.inference Backend runs."""
        return self.load().transpose(0, 2, 3, 1)

    def load_float(self) -> np.ndarray:
        """The ONNX input: (1, 3, H, W) float32 in [0, 1]."""
        return self.load().astype(np.float32) / 255.0


def prepare(manifest: Manifest, samples: list[Sample], imgsz: int, folder: Path, *,
            verify_sha256: bool = False) -> list[PreparedImage]:
    """Letterbox each sample's image to ``imgsz`` and save it under ``folder`` as ``NNNN.npy``."""
    from dsops.core.image import read_image  # the decoder training and evaluation use
    from dsops.core.io import sha256_file

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i, s in enumerate(samples):
        path = manifest.image_path(s)
        if not path.is_file():
            raise DataError("image listed in the manifest is missing", file=str(path),
                            fix="restore the file or re-run `dsops ingest`")
        if verify_sha256 and sha256_file(path) != s.sha256:
            raise DataError("image bytes differ from the manifest's sha256 (the file changed after ingest)",
                            file=str(path), fix="re-run `dsops ingest` so the manifest matches the data")
        img, lb = letterbox(read_image(path), imgsz)
        array = folder / f"{i:04d}.npy"
        np.save(array, np.ascontiguousarray(img.transpose(2, 0, 1)[None]))  # (1, 3, H, W) uint8
        out.append(PreparedImage(s.key, str(path), s.sha256, array, lb))
    return out
