"""Letterbox geometry and its inverse."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.inference import letterbox, to_input_tensor


@pytest.mark.parametrize("w,h,size", [(390, 280, 640), (280, 390, 320), (640, 640, 640), (1920, 1080, (384, 640))])
def test_letterbox_fits_centres_and_inverts(w, h, size):
    img = np.random.default_rng(0).integers(0, 255, (h, w, 3), dtype=np.uint8)
    out, lb = letterbox(img, size)
    oh, ow = (size, size) if isinstance(size, int) else size
    assert out.shape == (oh, ow, 3) and out.dtype == np.uint8
    assert lb.ratio == pytest.approx(min(oh / h, ow / w))
    new_w, new_h = round(w * lb.ratio), round(h * lb.ratio)
    # padding is gray 114 and split evenly (odd pixel to the bottom/right)
    assert lb.pad_x == (ow - new_w) // 2 and lb.pad_y == (oh - new_h) // 2
    if lb.pad_y:
        assert (out[: int(lb.pad_y)] == 114).all() and (out[int(lb.pad_y) + new_h:] == 114).all()
    if lb.pad_x:
        assert (out[:, : int(lb.pad_x)] == 114).all()
    # a box maps to the input and back exactly
    box = np.array([[10.5, 20.25, w - 3.0, h - 7.5]], np.float32)
    np.testing.assert_allclose(lb.to_original(lb.to_input(box)), box, atol=1e-3)
    # the whole image maps to the unpadded region
    full = lb.to_input(np.array([[0, 0, w, h]], np.float32))[0]
    np.testing.assert_allclose(full, [lb.pad_x, lb.pad_y, lb.pad_x + w * lb.ratio, lb.pad_y + h * lb.ratio], atol=1e-3)


def test_to_original_clips_to_the_image():
    img = np.zeros((100, 200, 3), np.uint8)
    _, lb = letterbox(img, 64)
    out = lb.to_original(np.array([[-5, -5, 70, 70]], np.float32))
    np.testing.assert_allclose(out, [[0, 0, 200, 100]])


def test_input_tensor_layout():
    img = np.zeros((32, 32, 3), np.uint8)
    img[..., 0] = 255
    t = to_input_tensor(img)
    assert t.shape == (1, 3, 32, 32) and t.dtype == np.float32
    assert t[0, 0].min() == 1.0 and t[0, 1:].max() == 0.0


def test_rejects_gray_images():
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        letterbox(np.zeros((10, 10), np.uint8), 64)


def test_dronenet_image_round_trip(dronenet):
    import cv2

    path = sorted((dronenet / "images").glob("*.jpg"))[0]
    img = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    out, lb = letterbox(img, 640)
    assert (lb.orig_w, lb.orig_h) == (img.shape[1], img.shape[0])
    y0, x0 = int(lb.pad_y), int(lb.pad_x)
    inner = out[y0:y0 + round(img.shape[0] * lb.ratio), x0:x0 + round(img.shape[1] * lb.ratio)]
    back = cv2.resize(inner, (img.shape[1], img.shape[0]), interpolation=cv2.INTER_AREA)
    assert np.abs(back.astype(int) - img.astype(int)).mean() < 6  # the content, not the padding, was resized
