"""Plant known near-duplicate copies into a dataset, to measure what the dedupe finds on *your* images.

Each copy is a resized, recompressed or slightly cropped version of a chosen image, written beside the others
with its boxes carried through the same transform, so the true pairs are known. Images with next to no structure
(fewer than verify.FEATURELESS keypoints, e.g. an empty overcast sky) are not chosen: their perceptual hash is
mostly noise, so whether a copy is found is luck, and a leaked copy of an empty sky teaches a detector nothing. `dsops dedupe --plant N` and
benchmarks/dedupe.py report the recall on them and the clusters they would otherwise form.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsops.core.image import read_image
from dsops.core.io import sha256_file
from dsops.core.manifest import Manifest
from dsops.core.types import Box, Sample, Source
from dsops.similarity import verify
from dsops.similarity.groups import build_groups

# name -> (left, top, right, bottom) crop fractions, scale, JPEG quality
TRANSFORMS: dict[str, tuple[tuple[float, float, float, float], float, int]] = {
    "resize50": ((0, 0, 0, 0), 0.5, 95),
    "resize150": ((0, 0, 0, 0), 1.5, 95),
    "jpeg20": ((0, 0, 0, 0), 1.0, 20),
    "crop4": ((0.04, 0.04, 0.04, 0.04), 1.0, 90),
    "crop5-left": ((0.05, 0, 0, 0), 1.0, 90),
    "crop5-bottom": ((0, 0, 0, 0.05), 1.0, 90),
    "crop3-corner": ((0.03, 0.03, 0, 0), 1.0, 90),
    "crop-random": ((-1, -1, -1, -1), 1.0, 90),   # each side uniform in [0, 5 %]
    "crop3-resize70-jpeg40": ((0.03, 0.03, 0.03, 0.03), 0.7, 40),
}


@dataclass(frozen=True)
class Planted:
    original: str    # sample key
    copy: str        # sample key
    transform: str


def transform_image(img: np.ndarray, boxes: tuple[Box, ...], name: str, rng: np.random.Generator
                    ) -> tuple[np.ndarray, tuple[Box, ...], int]:
    """(copy, its boxes, JPEG quality) for transform ``name`` of ``img`` (H, W, 3)."""
    import cv2

    (l, t, r, b), scale, quality = TRANSFORMS[name]
    if l < 0:
        l, t, r, b = (float(x) for x in rng.uniform(0, 0.05, 4))
    h, w = img.shape[:2]
    x0, y0, x1, y1 = round(l * w), round(t * h), w - round(r * w), h - round(b * h)
    out = img[y0:y1, x0:x1]
    if scale != 1.0:
        out = cv2.resize(out, (max(1, round(out.shape[1] * scale)), max(1, round(out.shape[0] * scale))),
                         interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    sx, sy = out.shape[1] / (x1 - x0), out.shape[0] / (y1 - y0)
    moved = []
    for bx in boxes:
        nb = Box(bx.cls, (bx.x1 - x0) * sx, (bx.y1 - y0) * sy, (bx.x2 - x0) * sx, (bx.y2 - y0) * sy,
                 bx.difficult, bx.truncated).clipped(out.shape[1], out.shape[0])
        if nb.width > 1 and nb.height > 1:
            moved.append(nb)
    return out, tuple(moved), quality


def plant(manifest: Manifest, out_dir: str | os.PathLike, count: int, *, seed: int = 0,
          transforms: tuple[str, ...] = tuple(TRANSFORMS)) -> tuple[Manifest, list[Planted]]:
    """Write ``count`` copies (transforms in turn, of distinct images chosen with ``seed``) into ``out_dir``;
    return the manifest with a source ``planted`` added and the list of true pairs."""
    import cv2

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = {src.name for src in manifest.sources}
    source_name = next(n for n in ("planted", *(f"planted{k}" for k in range(2, 10_000))) if n not in names)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(manifest.samples))
    added, pairs = [], []
    for idx in order:
        if len(added) == count:
            break
        s = manifest.samples[int(idx)]
        img = read_image(manifest.image_path(s), "bgr")
        if len(verify.features(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)).points) < verify.FEATURELESS:
            continue
        name = transforms[len(added) % len(transforms)]
        copy, boxes, quality = transform_image(img, s.boxes, name, rng)
        path = out_dir / f"{Path(s.image).stem}.{name}.jpg"
        cv2.imwrite(str(path), copy, [cv2.IMWRITE_JPEG_QUALITY, quality])
        sample = Sample(path.name, sha256_file(path), copy.shape[1], copy.shape[0], boxes, source_name, None,
                        s.subset, None, None, ("planted",))
        added.append(sample)
        pairs.append(Planted(s.key, sample.key, name))
    source = Source(source_name, str(out_dir), "manifest",
                    manifest.source(manifest.samples[0].source).subset if manifest.samples else None)
    planted = Manifest(manifest.name, list(manifest.classes), list(manifest.sources) + [source],
                       list(manifest.samples) + added, dict(manifest.meta))
    return planted, pairs


def recall(result_links, manifest: Manifest, pairs: list[Planted]) -> dict:
    """Share of planted pairs the dedupe linked (directly or through its cluster), per transform."""
    index = {s.key: i for i, s in enumerate(manifest.samples)}
    comp = {}
    for c in build_groups(len(manifest.samples), result_links):
        for i in c:
            comp[i] = c[0]
    per: dict[str, list[int]] = {}
    missed = []
    for p in pairs:
        hit = comp[index[p.original]] == comp[index[p.copy]]
        per.setdefault(p.transform, [0, 0])
        per[p.transform][0] += hit
        per[p.transform][1] += 1
        if not hit:
            missed.append({"original": p.original, "copy": p.copy, "transform": p.transform})
    found = sum(v[0] for v in per.values())
    return {"planted": len(pairs), "found": found, "recall": found / len(pairs) if pairs else 1.0,
            "by_transform": {k: {"found": v[0], "planted": v[1]} for k, v in sorted(per.items())},
            "missed": missed}
