"""NMS, decoding of both heads and the shared selection path, against independent computations."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from dsops.core.geometry import box_iou, box_overlap
from dsops.inference import Letterbox, decode_rknn, nms, postprocess_decoded, postprocess_rknn


def test_nms_suppresses_overlaps_only():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 10, 10.5]], np.float32)
    scores = np.array([0.9, 0.8, 0.7, 0.95], np.float32)
    keep = nms(boxes, scores, iou=0.5)
    assert keep.tolist() == [3, 2]  # 3 suppresses 0 and 1 (IoU > 0.5); 2 is far away
    assert nms(boxes, scores, iou=0.99).tolist() == [3, 0, 1, 2]
    assert nms(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), 0.5).tolist() == []


def test_overlap_is_the_intersection_over_the_smaller_box():
    whole = np.array([[0, 0, 100, 40]], np.float64)
    part = np.array([[0, 10, 70, 40], [50, 0, 150, 40], [200, 0, 210, 10]], np.float64)   # inside, half out, apart
    assert box_overlap(whole, part)[0].tolist() == pytest.approx([1.0, 0.5, 0.0])
    assert box_overlap(part, whole)[:, 0].tolist() == pytest.approx([1.0, 0.5, 0.0])      # symmetric
    assert box_iou(whole, part)[0, 0] == pytest.approx(0.525)  # IoU: the part box inside the whole one, 2100 / 4000


def test_nms_matches_brute_force():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (200, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(5, 40, (200, 2))], 1).astype(np.float32)
    scores = rng.uniform(0, 1, 200).astype(np.float32)
    iou = box_iou(boxes, boxes)
    alive, expected = np.ones(200, bool), []
    for i in np.argsort(-scores):
        if alive[i]:
            expected.append(i)
            alive &= iou[i] <= 0.45
    assert nms(boxes, scores, 0.45).tolist() == expected


def test_class_aware_nms_keeps_overlapping_boxes_of_other_classes():
    # two identical boxes, classes 0 and 1: both survive; a third (class 0) overlapping is removed
    scores = np.zeros((3, 2), np.float32)
    scores[0, 0], scores[1, 1], scores[2, 0] = 0.9, 0.8, 0.6
    out = np.zeros((1, 6, 3), np.float32)
    out[0, :4] = np.array([[50, 50, 20, 20], [50, 50, 20, 20], [51, 50, 20, 20]], np.float32).T
    out[0, 4:] = scores.T
    det = postprocess_decoded(out, None, conf=0.25, iou=0.5)
    assert det.cls.tolist() == [0, 1]
    np.testing.assert_allclose(det.xyxy, [[40, 40, 60, 60], [40, 40, 60, 60]])
    assert postprocess_decoded(out, None, conf=0.95).xyxy.shape == (0, 4)


def test_max_det_and_letterbox_inversion():
    n = 50
    out = np.zeros((1, 5, n), np.float32)
    out[0, 0] = np.arange(n) * 30 + 15  # cx: disjoint boxes in a row
    out[0, 1], out[0, 2], out[0, 3] = 20, 10, 10
    out[0, 4] = np.linspace(0.3, 0.9, n)
    lb = Letterbox(ratio=2.0, pad_x=4.0, pad_y=8.0, orig_w=1000, orig_h=100)
    det = postprocess_decoded(out, lb, conf=0.25, max_det=7)
    assert len(det) == 7 and np.all(np.diff(det.conf) <= 0)
    # top-scoring box: cx 49 * 30 + 15 = 1485 in input px -> (1485 - 5 - 4) / 2 = 738 in original px
    np.testing.assert_allclose(det.xyxy[0], [(1480 - 4) / 2, (15 - 8) / 2, (1490 - 4) / 2, (25 - 8) / 2])


@pytest.mark.parametrize("style", ["v8", "v11"])
def test_rknn_decoding_equals_the_model_decoding(style):
    """decode_rknn on the raw maps gives the same boxes as the PyTorch head's own decoding."""
    from dsops.models.head import Detect

    torch.manual_seed(0)
    head = Detect(nc=3, ch=(16, 32, 64), style=style)
    head.level_strides = (8.0, 16.0, 32.0)
    feats = [torch.randn(1, 67, 12, 16) * 3, torch.randn(1, 67, 6, 8) * 3, torch.randn(1, 67, 3, 4) * 3]
    with torch.no_grad():
        ref = head.decode(feats)[0].numpy()  # (4 + nc, A): cx, cy, w, h, scores
    maps = []
    for f in feats:
        cls = f[:, 64:].sigmoid()
        maps += [f[:, :64].numpy(), cls.numpy(), cls.sum(1, keepdim=True).clamp(0, 1).numpy()]
    xyxy, scores = decode_rknn(maps, (96, 128))
    cx, cy, w, h = ref[:4]
    np.testing.assert_allclose(xyxy, np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1), atol=1e-3)
    np.testing.assert_allclose(scores, ref[4:].T, atol=1e-6)
    # and both post-processing paths agree on the final detections
    a = postprocess_decoded(ref[None], None, conf=0.5, iou=0.7)
    b = postprocess_rknn(maps, None, conf=0.5, iou=0.7, imgsz=(96, 128))
    assert len(a) > 5 and a.cls.tolist() == b.cls.tolist()
    np.testing.assert_allclose(a.xyxy, b.xyxy, atol=1e-3)


def test_rknn_output_count_is_checked():
    with pytest.raises(ValueError, match="3 outputs per level"):
        decode_rknn([np.zeros((1, 64, 2, 2))] * 4, (16, 16))
