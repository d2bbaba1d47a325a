"""Letterbox resizing (aspect kept, gray 114 padding, centred) and its inverse for boxes."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAD_VALUE = 114


@dataclass(frozen=True)
class Letterbox:
    """How an original ``orig_w x orig_h`` image was mapped into the network input: x_in = x * ratio + pad_x."""

    ratio: float
    pad_x: float
    pad_y: float
    orig_w: int
    orig_h: int

    def to_original(self, xyxy: np.ndarray) -> np.ndarray:
        """Input-pixel boxes (N, 4) -> original-image pixels, clipped to the image."""
        out = np.asarray(xyxy, dtype=np.float32).copy()
        out[:, [0, 2]] = ((out[:, [0, 2]] - self.pad_x) / self.ratio).clip(0, self.orig_w)
        out[:, [1, 3]] = ((out[:, [1, 3]] - self.pad_y) / self.ratio).clip(0, self.orig_h)
        return out

    def to_input(self, xyxy: np.ndarray) -> np.ndarray:
        """Original-image boxes (N, 4) -> input pixels."""
        out = np.asarray(xyxy, dtype=np.float32).copy()
        out[:, [0, 2]] = out[:, [0, 2]] * self.ratio + self.pad_x
        out[:, [1, 3]] = out[:, [1, 3]] * self.ratio + self.pad_y
        return out


def input_hw(imgsz: int | tuple[int, int]) -> tuple[int, int]:
    """An input size (one side, or (h, w)) -> (h, w)."""
    return (imgsz, imgsz) if isinstance(imgsz, int) else (int(imgsz[0]), int(imgsz[1]))


def letterbox(img: np.ndarray, imgsz: int | tuple[int, int] = 640, pad_value: int = PAD_VALUE
              ) -> tuple[np.ndarray, Letterbox]:
    """Resize ``img`` (H, W, 3) uint8 to fit ``imgsz`` (an int, or (h, w)) keeping its aspect, pad the rest.

    The resized image is centred; an odd leftover pixel goes to the bottom / right (as in the YOLO reference).
    Returns the (h, w, 3) uint8 image and the Letterbox that undoes it.
    """
    import cv2

    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"letterbox expects an (H, W, 3) image, got shape {img.shape}")
    out_h, out_w = input_hw(imgsz)
    h, w = img.shape[:2]
    r = min(out_h / h, out_w / w)
    new_w, new_h = int(round(w * r)), int(round(h * r))
    dw, dh = (out_w - new_w) / 2, (out_h - new_h) / 2
    if (new_w, new_h) != (w, h):
        img = cv2.resize(img, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    top, left = int(round(dh - 0.1)), int(round(dw - 0.1))
    canvas = np.full((out_h, out_w, 3), pad_value, dtype=np.uint8)
    canvas[top:top + new_h, left:left + new_w] = img
    return canvas, Letterbox(ratio=r, pad_x=float(left), pad_y=float(top), orig_w=w, orig_h=h)


def to_input_tensor(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (1, 3, H, W) float32 in [0, 1], the network input."""
    return np.ascontiguousarray(img.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
