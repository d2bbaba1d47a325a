"""COCO metrics on faster-coco-eval equal pycocotools; P/R at max F1; per-class and per-subset tables; predict()."""
from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample, Source
from dsops.evaluate import evaluate, fitness
from dsops.inference import Backend, predict
from dsops.evaluate.metrics import coco_dicts, confusion_matrix, match
from dsops.inference import Detections

CLASSES = ["drone1", "drone2", "drone3"]


def _samples(n: int = 40, seed: int = 0) -> list[Sample]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        boxes = []
        for _ in range(int(rng.integers(0, 4))):
            x, y = rng.uniform(0, 500), rng.uniform(0, 380)
            w, h = rng.uniform(8, 120, size=2)
            boxes.append(Box(int(rng.integers(0, 3)), x, y, min(x + w, 640), min(y + h, 480)))
        out.append(Sample(f"img{i}.jpg", "0" * 64, 640, 480, tuple(boxes), source="s",
                          subset="custom" if i % 2 else "generalization", split="test"))
    return out


def _noisy_predictions(samples: list[Sample], seed: int = 1) -> dict[str, Detections]:
    rng = np.random.default_rng(seed)
    preds = {}
    for s in samples:
        gt = np.array([b.xyxy for b in s.boxes], np.float32).reshape(-1, 4)
        cls = np.array([b.cls for b in s.boxes], np.int64)
        keep = rng.random(len(gt)) < 0.85                               # some misses
        xyxy = gt[keep] + rng.normal(0, 4, (int(keep.sum()), 4)).astype(np.float32)
        flip = rng.random(int(keep.sum())) < 0.1                        # some wrong classes
        c = np.where(flip, (cls[keep] + 1) % 3, cls[keep])
        nf = int(rng.integers(0, 3))                                    # false positives
        fx = rng.uniform(0, 500, (nf, 2))
        fp = np.concatenate([fx, fx + rng.uniform(10, 80, (nf, 2))], 1).astype(np.float32)
        xyxy = np.concatenate([xyxy, fp])
        preds[s.key] = Detections(xyxy, rng.uniform(0.01, 1, len(xyxy)).astype(np.float32),
                                  np.concatenate([c, rng.integers(0, 3, nf)]).astype(np.int64))
    return preds


def _pycocotools(samples, preds):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt, dets = coco_dicts(samples, preds, CLASSES)
    with contextlib.redirect_stdout(io.StringIO()):
        coco = COCO()
        coco.dataset = gt
        coco.createIndex()
        ev = COCOeval(coco, coco.loadRes(dets), "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return ev


def test_map_equals_pycocotools_on_identical_detections():
    samples = _samples()
    preds = _noisy_predictions(samples)
    ours = evaluate(samples, preds, CLASSES)
    ref = _pycocotools(samples, preds)
    assert 0.2 < ours["mAP50"] < 0.95  # a non-trivial case
    assert ours["mAP50"] == pytest.approx(ref.stats[1], abs=1e-12)
    assert ours["mAP50_95"] == pytest.approx(ref.stats[0], abs=1e-12)
    prec = ref.eval["precision"]  # per class: mean over IoU thresholds and recall points, area all, 100 dets
    for k, name in enumerate(CLASSES):
        p = prec[:, :, k, 0, -1]
        assert ours["per_class"][name]["mAP50_95"] == pytest.approx(p[p > -1].mean(), abs=1e-12)
        assert ours["per_class"][name]["mAP50"] == pytest.approx(p[0][p[0] > -1].mean(), abs=1e-12)
    for sub in ("custom", "generalization"):
        part = [s for s in samples if s.subset == sub]
        assert ours["per_subset"][sub]["mAP50_95"] == pytest.approx(_pycocotools(part, preds).stats[0], abs=1e-12)
        assert ours["per_subset"][sub]["images"] == len(part)


def test_perfect_detections_score_one_and_none_score_zero():
    samples = _samples(10)
    perfect = {s.key: Detections(np.array([b.xyxy for b in s.boxes], np.float32).reshape(-1, 4),
                                 np.full(len(s.boxes), 0.9, np.float32), np.array([b.cls for b in s.boxes], np.int64))
               for s in samples}
    r = evaluate(samples, perfect, CLASSES)
    assert r["mAP50"] == pytest.approx(1.0) and r["mAP50_95"] == pytest.approx(1.0)
    assert r["precision"] == pytest.approx(1.0) and r["recall"] == pytest.approx(1.0)
    assert fitness(r) == pytest.approx(1.0)
    empty = evaluate(samples, {}, CLASSES)
    assert empty["mAP50"] == 0 and empty["precision"] == 0 and empty["recall"] == 0


def test_precision_recall_at_max_f1_and_matching():
    s = Sample("a.jpg", "0" * 64, 100, 100, (Box(0, 10, 10, 30, 30), Box(0, 50, 50, 80, 80)), source="s")
    # a TP at 0.9, a FP at 0.8, the second TP at 0.3: best F1 keeps all (P 2/3, R 1) or the first (P 1, R 0.5)
    d = Detections(np.array([[10, 10, 30, 30], [0, 60, 5, 70], [50, 50, 80, 81]], np.float32),
                   np.array([0.9, 0.8, 0.3], np.float32), np.zeros(3, np.int64))
    tp, which, _ = match(s, d)
    assert tp.tolist() == [True, False, True] and which.tolist() == [0, -1, 1]
    r = evaluate([s], {s.key: d}, ["drone"], subsets=False)
    assert r["recall"] == pytest.approx(1.0) and r["precision"] == pytest.approx(2 / 3)
    assert r["f1"] == pytest.approx(0.8) and r["conf"] <= 0.3
    cm = confusion_matrix([s], {s.key: d}, 1, conf=0.25)
    assert cm.tolist() == [[2, 1], [0, 0]]  # 2 matched, 1 false positive (background column)


def test_predict_runs_the_deployment_path_with_any_backend(make_image, tmp_path):
    """A backend returning one fixed decoded box per image: predict() must un-letterbox it to original pixels."""
    make_image(tmp_path / "a.jpg", w=200, h=100)
    m = Manifest("t", ["drone"], [Source("s", str(tmp_path), "synth")],
                 [Sample("a.jpg", "0" * 64, 200, 100, (Box(0, 20, 10, 60, 50),), source="s", split="test")])

    class Fixed(Backend):
        names, imgsz = ["drone"], (64, 64)

        def run(self, batch: np.ndarray) -> list[np.ndarray]:
            assert batch.shape == (1, 64, 64, 3) and batch.dtype == np.uint8
            out = np.zeros((1, 5, 3), np.float32)
            out[0, :, 0] = [12.8, 25.6, 12.8, 12.8, 0.9]  # cx, cy, w, h (input px), score: (20,10)-(60,50) original
            return [out]

    speed = {}
    preds = predict(Fixed(), m, m.samples, speed=speed)
    d = preds["s:a.jpg"]
    assert len(d) == 1 and np.allclose(d.xyxy[0], [20, 10, 60, 50], atol=0.01)
    assert set(speed) >= {"preprocess", "inference", "postprocess"}
    assert evaluate(m.samples, preds, ["drone"])["mAP50"] == pytest.approx(1.0)
