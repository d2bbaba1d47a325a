"""The paired bootstrap of ΔmAP50: its mAP50 is COCO's, its interval covers a real difference and excludes zero
only when the difference is real."""
import numpy as np
import pytest

from dsops.core.types import Box, Sample
from dsops.evaluate.bootstrap import match_table, paired_delta_map50, weighted_map50
from dsops.evaluate.metrics import coco_map
from dsops.inference import Detections


def _scene(n_images: int, nc: int = 3, seed: int = 0):
    """Images with 0-4 boxes and noisy detections: jittered true boxes (some off, some missing) plus clutter."""
    rng = np.random.default_rng(seed)
    samples, preds = [], {}
    for i in range(n_images):
        boxes, xyxy, conf, cls = [], [], [], []
        for _ in range(int(rng.integers(0, 5))):
            x, y, s = rng.uniform(0, 500), rng.uniform(0, 400), rng.uniform(8, 120)
            c = int(rng.integers(0, nc))
            boxes.append(Box(c, x, y, x + s, y + s * 0.6))
            if rng.random() < 0.85:  # found, with a box error that sometimes drops IoU below 0.5
                j = rng.normal(0, s * rng.choice([0.05, 0.4]), 4)
                x1, x2 = sorted((x + j[0], x + s + j[2]))
                y1, y2 = sorted((y + j[1], y + s * 0.6 + j[3]))
                xyxy.append([x1, y1, x2 + 1, y2 + 1])  # a real detector's boxes have positive size
                conf.append(rng.uniform(0.2, 1.0))
                cls.append(c if rng.random() < 0.95 else (c + 1) % nc)
        for _ in range(int(rng.integers(0, 6))):  # clutter
            x, y = rng.uniform(0, 600), rng.uniform(0, 450)
            xyxy.append([x, y, x + 20, y + 15])
            conf.append(rng.uniform(0.001, 0.6))
            cls.append(int(rng.integers(0, nc)))
        samples.append(Sample(image=f"im{i}.jpg", sha256=f"{i:064x}", width=640, height=480, boxes=tuple(boxes),
                              source="t", annotation=None))
        preds[samples[-1].key] = Detections(np.array(xyxy, np.float32).reshape(-1, 4), np.array(conf, np.float32),
                                            np.array(cls, np.int64))
    return samples, preds


def _degrade(preds: dict, drop: float, seed: int) -> dict:
    """Drop a share of each image's detections (a model that misses more)."""
    rng = np.random.default_rng(seed)
    out = {}
    for k, d in preds.items():
        keep = rng.random(len(d)) >= drop
        out[k] = Detections(d.xyxy[keep], d.conf[keep], d.cls[keep])
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unweighted_map50_equals_faster_coco_eval(seed):
    samples, preds = _scene(60, seed=seed)
    ours = float(weighted_map50(match_table(samples, preds, 3), np.ones((1, 60)))[0])
    assert ours == pytest.approx(coco_map(samples, preds, ["a", "b", "c"])["mAP50"], abs=1e-9)


def test_a_drawn_twice_image_counts_twice():
    samples, preds = _scene(30, seed=3)
    w = np.ones(30)
    w[4] = 2
    doubled = samples + [samples[4]]
    ours = float(weighted_map50(match_table(samples, preds, 3), w[None])[0])
    # the duplicate needs its own key for COCO; same boxes and detections
    dup = Sample(image="dup.jpg", sha256="f" * 64, width=640, height=480, boxes=samples[4].boxes, source="t",
                 annotation=None)
    ref = coco_map(samples + [dup], {**preds, dup.key: preds[samples[4].key]}, ["a", "b", "c"])["mAP50"]
    assert len(doubled) == 31 and ours == pytest.approx(ref, abs=1e-9)


def test_identical_models_give_a_zero_interval():
    samples, preds = _scene(40, seed=4)
    r = paired_delta_map50(samples, preds, preds, 3, resamples=200)
    assert r["delta"] == 0 and r["low"] == 0 and r["high"] == 0


def test_a_real_loss_is_covered_and_excludes_zero_while_noise_does_not():
    samples, preds = _scene(300, seed=5)
    worse = _degrade(preds, 0.25, seed=6)   # misses a quarter of everything: a real loss
    r = paired_delta_map50(samples, preds, worse, 3, resamples=500)
    assert r["delta"] < -2 and r["low"] <= r["delta"] <= r["high"] < 0
    # one image's detections dropped: a loss carried by one image, which a third of the draws leave out, so the
    # interval reaches zero and the gate would not call it significant
    k = next(s.key for s in samples if s.boxes)
    nudged = {**preds, k: Detections.empty()}
    r = paired_delta_map50(samples, preds, nudged, 3, resamples=500)
    assert r["low"] < r["delta"] < 0 and r["high"] == 0


def test_the_interval_narrows_with_more_images():
    width = []
    for n in (60, 480):
        samples, preds = _scene(n, seed=7)
        r = paired_delta_map50(samples, preds, _degrade(preds, 0.05, seed=8), 3, resamples=400)
        width.append(r["high"] - r["low"])
    assert width[1] < 0.6 * width[0]
