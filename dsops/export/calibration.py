"""Choosing the INT8 calibration images from the validation split (20, as the paper): a stratified draw that covers
classes, box sizes and brightness (the default: it kept every measured model's INT8 loss within 0.5 mAP50 point,
where a random draw once missed), or a seeded random draw, as the paper did.

The choice depends only on the manifest's samples, the count, the seed and the strategy (and, for ``stratified``,
the image pixels), so the same inputs always give the same list; the list (paths and sha256) is recorded in the
export manifest and model card.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.core.types import Sample
from dsops.export.config import CalibConfig

# COCO's object-size bins (area in pixels at the network input), which mAP_small/medium/large use as well
SIZE_BINS = (32 ** 2, 96 ** 2)


def calibration_pool(manifest: Manifest, split: str) -> list[Sample]:
    """The split's samples in a fixed order (by key), so a draw does not depend on the manifest's line order."""
    pool = sorted(manifest.select(split=split), key=lambda s: s.key)
    if not pool:
        splits = Counter(s.split for s in manifest.samples)
        raise DataError(f"the manifest has no {split!r} images to calibrate on (splits: {dict(splits)})",
                        fix="split it again: `dsops split MANIFEST -o SPLIT.jsonl` carves a val split "
                            "by default (with --keep too, when the kept split has none); or calibrate on another "
                            "split with --calib-split")
    return pool


def select(manifest: Manifest, cfg: CalibConfig, imgsz: int) -> list[Sample]:
    pool = calibration_pool(manifest, cfg.split)
    if cfg.count > len(pool):
        raise DataError(f"asked for {cfg.count} calibration images but the {cfg.split!r} split has {len(pool)}",
                        fix=f"use --calib-count {len(pool)} or fewer")
    if cfg.strategy == "random":
        return select_random(pool, cfg.count, cfg.seed)
    return select_stratified(manifest, pool, cfg.count, cfg.seed, imgsz)


def select_random(pool: list[Sample], count: int, seed: int) -> list[Sample]:
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(pool), size=count, replace=False)
    return [pool[i] for i in idx]


def stratum(sample: Sample, brightness_bin: int, imgsz: int) -> tuple[str, str, int]:
    """(dominant class, size bin of the median box at the network input, brightness tercile)."""
    if not sample.boxes:
        return ("background", "none", brightness_bin)
    cls = Counter(b.cls for b in sample.boxes).most_common(1)[0][0]
    ratio = imgsz / max(sample.width, sample.height)
    area = float(np.median([b.area for b in sample.boxes])) * ratio ** 2
    size = "small" if area < SIZE_BINS[0] else "medium" if area < SIZE_BINS[1] else "large"
    return (str(cls), size, brightness_bin)


def mean_brightness(path: Path) -> float:
    from dsops.core.image import read_image

    return float(read_image(path, "gray", 4).mean())  # a quarter-size decode is plenty for a mean


def select_stratified(manifest: Manifest, pool: list[Sample], count: int, seed: int, imgsz: int) -> list[Sample]:
    """Greedy coverage: each pick is the image whose class, box size and brightness tercile are the least
    represented so far (ties: a seeded random order), so rare values get in before common ones repeat."""
    bright = np.array([mean_brightness(manifest.image_path(s))
                       for s in progress_bar(pool, desc="calibration: brightness", unit="img")])
    edges = np.quantile(bright, [1 / 3, 2 / 3])
    strata = [stratum(s, int(np.searchsorted(edges, b)), imgsz) for s, b in zip(pool, bright)]
    order = list(np.random.default_rng(seed).permutation(len(pool)))
    seen: list[Counter] = [Counter(), Counter(), Counter()]
    chosen: list[Sample] = []
    while len(chosen) < count:
        best = min(order, key=lambda i: sum(seen[d][strata[i][d]] for d in range(3)))  # first minimum wins
        order.remove(best)
        for d in range(3):
            seen[d][strata[best][d]] += 1
        chosen.append(pool[best])
    return chosen


def describe(samples: list[Sample], manifest: Manifest, imgsz: int) -> dict:
    """Coverage of a calibration list: how many images per class, box size and brightness (for the model card)."""
    classes = Counter()
    sizes = Counter()
    for s in samples:
        cls, size, _ = stratum(s, 0, imgsz)
        classes[manifest.classes[int(cls)] if cls.isdigit() else cls] += 1
        sizes[size] += 1
    return {"classes": dict(classes), "box_sizes": dict(sizes)}
