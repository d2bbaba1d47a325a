"""Fixtures for the export tests: a split manifest of small real images, and the RKNN environment (or a skip)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dsops.core.io import sha256_file
from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample, Source


@pytest.fixture(scope="module")
def split_manifest(tmp_path_factory) -> Path:
    """60 images (96x72, gray levels from dark to bright), 3 classes, boxes of three sizes; 10 train, 30 val,
    20 test. Every tenth image is background."""
    import cv2

    root = tmp_path_factory.mktemp("calib-data")
    rng = np.random.default_rng(0)
    samples = []
    for i in range(60):
        w, h = 96, 72
        level = int(20 + 215 * (i % 7) / 6)
        img = np.clip(rng.normal(level, 10, (h, w, 3)), 0, 255).astype(np.uint8)
        name = f"img_{i:03d}.png"
        cv2.imwrite(str(root / name), img)
        side = (4, 20, 60)[i % 3]  # small / medium / large at the network input when imgsz is 320
        boxes = () if i % 10 == 9 else (Box((i // 3) % 3, 5.0, 5.0, 5.0 + side * 0.75, 5.0 + side * 0.75),)
        split = "train" if i < 10 else "val" if i < 40 else "test"
        samples.append(Sample(image=name, sha256=sha256_file(root / name), width=w, height=h, boxes=boxes,
                              source="toy", annotation=None if not boxes else f"{name}.xml", split=split))
    path = root / "manifest.jsonl"
    Manifest("toy", ["a", "b", "c"], [Source("toy", str(root), "yolo")], samples).write(path)
    return path
