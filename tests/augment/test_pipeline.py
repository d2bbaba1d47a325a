"""Augmentation pipelines from YAML: schema errors that name the key, bbox-aware transforms with clipping."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.augment import DEFAULT_PIPELINE, AugmentPipeline, build_compose, load_pipeline
from dsops.core.errors import UsageError


def test_default_pipeline_loads_and_keeps_boxes_consistent():
    p = load_pipeline(None)
    assert p.source == str(DEFAULT_PIPELINE)
    names = [t["name"] for t in p.transforms]
    assert names == ["HueSaturationValue", "HorizontalFlip", "Affine", "Blur", "GaussNoise"]
    compose = build_compose(p, seed=0)
    img = np.full((128, 128, 3), 114, np.uint8)
    img[40:80, 30:90] = 255
    r = compose(image=img, bboxes=np.array([[30, 40, 90, 80]], np.float32), cls=np.array([2]))
    assert r["image"].shape == (128, 128, 3)
    for (x1, y1, x2, y2), c in zip(r["bboxes"], r["cls"]):
        assert 0 <= x1 < x2 <= 128 and 0 <= y1 < y2 <= 128 and int(c) == 2


def test_boxes_a_hair_outside_the_image_are_clipped_not_rejected():
    compose = build_compose(AugmentPipeline([{"name": "HorizontalFlip", "p": 1.0}]), seed=0)
    r = compose(image=np.zeros((100, 100, 3), np.uint8), bboxes=np.array([[-0.4, 10, 50, 100.3]], np.float32),
                cls=np.array([0]))
    assert np.allclose(r["bboxes"], [[50, 10, 100, 100]], atol=1e-4)


def test_same_seed_same_result():
    p = load_pipeline(None)
    img = np.random.default_rng(0).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    box = np.array([[10, 10, 40, 40]], np.float32)
    a, b = build_compose(p, seed=5), build_compose(p, seed=5)
    ra, rb = a(image=img, bboxes=box, cls=np.array([0])), b(image=img, bboxes=box, cls=np.array([0]))
    assert np.array_equal(ra["image"], rb["image"]) and np.allclose(ra["bboxes"], rb["bboxes"])


def test_unknown_transform_gets_a_did_you_mean(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("version: 1\ntransforms:\n  - name: HorizontalFlipp\n    p: 0.5\n")
    with pytest.raises(UsageError, match="HorizontalFlip'") as e:
        build_compose(load_pipeline(f))
    assert str(f) in str(e.value)


def test_schema_errors_name_the_file_key_and_line(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("version: 1\ntransforms:\n  - name: Blur\n    parmas: {blur_limit: 3}\n")
    with pytest.raises(UsageError, match="transforms.0") as e:
        load_pipeline(f)
    assert f"{f}:3" in str(e.value) or f"{f}:4" in str(e.value)
    assert "did you mean 'params'" in str(e.value)


def test_bad_transform_argument_is_a_usage_error():
    with pytest.raises(UsageError, match="Blur"):
        build_compose(AugmentPipeline([{"name": "Blur", "params": {"blur_lim": 3}}]))
