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


IMGSZ = 160  # boxes of 15-115 px at the network input


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory) -> tuple[Path, Path, int]:
    """(run folder, split manifest, imgsz): ADG-YOLO trained with `dsops.train` for 60 epochs (240 AdamW steps) at 160 px on 64 synthetic
    frames with one class (32 train, 24 val, 8 test). Weak, but trained: its score maps are far from the prior, so
    INT8 cosines mean something (a random-weights model gives meaningless ones)."""
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import CLASSES, SynthConfig, render_dataset
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    root = tmp_path_factory.mktemp("export-e2e")
    data = root / "synth64"
    render_dataset(data, SynthConfig(num_images=64, camera=SynthConfig().camera.with_size(320, 240),
                                     classes=(CLASSES[0],), max_objects=2, width_px=(30.0, 230.0),
                                     background_fraction=0.05, seed=1), progress=False)
    manifest, _ = ingest([SourceSpec(path=str(data / "annotations"), format="voc", subset="custom",
                                     images=str(data / "images"))], name="synth64",
                         class_map=ClassMap.from_dict({"classes": [CLASSES[0]]}), progress=False)
    split = ["train"] * 32 + ["val"] * 24 + ["test"] * 8
    samples = sorted(manifest.samples, key=lambda s: s.key)
    path = root / "synth64.jsonl"
    manifest.with_samples([s.replace(split=split[i]) for i, s in enumerate(samples)]).write(path)
    # nbs = batch: an optimizer step every batch (the default nbs 64 would give 7 steps in this whole run)
    # one thread: with other jobs on the cores, torch's thread pool oversubscribes them (40x slower here)
    cfg = TrainConfig(model="adg-yolo", imgsz=IMGSZ, epochs=60, batch=8, nbs=8, optimizer="AdamW", lr0=0.002,
                      mosaic=0.0, close_mosaic=0, warmup_epochs=1.0, workers=0, device="cpu", precision="fp32",
                      plots=False, val_interval=1000, threads=1)
    train(cfg, path, root / "run")
    return root / "run", path, IMGSZ
