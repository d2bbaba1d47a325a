"""Shared helpers of the dataset writers: where each image goes and how it gets there."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

from dsops.core.errors import UsageError

IMAGE_MODES = ("copy", "hardlink", "symlink")


def output_names(samples) -> dict[str, str]:
    """A flat file name for each sample (by Sample.key) in a written dataset: the image's base name, or, where two
    samples share one (two sources, or sub-folders), its source and path joined with "__"."""
    samples = list(samples)
    counts: dict[str, int] = {}
    for s in samples:
        base = s.image.rsplit("/", 1)[-1]
        counts[base] = counts.get(base, 0) + 1
    out = {}
    for s in samples:
        base = s.image.rsplit("/", 1)[-1]
        out[s.key] = base if counts[base] == 1 else f"{s.source}__{s.image}".replace("/", "__")
    return out


def place_image(src: Path, dst: Path, mode: str = "copy") -> None:
    if mode not in IMAGE_MODES:
        raise UsageError(f"unknown image mode {mode!r}", fix=f"use one of {', '.join(IMAGE_MODES)}")
    dst.parent.mkdir(parents=True, exist_ok=True)
    if dst.exists() or dst.is_symlink():
        dst.unlink()
    if mode == "symlink":
        os.symlink(os.path.abspath(src), dst)
        return
    if mode == "hardlink":
        try:
            os.link(src, dst)
            return
        except OSError:  # another file system: fall back to a copy, which is always correct
            pass
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def image_depth(path: Path) -> int:
    """Channels as LabelImg reports them: 1 for a grayscale image, else 3."""
    from PIL import Image

    with Image.open(path) as im:
        return 1 if im.mode in ("1", "L", "I;16", "I", "F") else 3


def write_per_image(manifest, out: Path, samples, images: str, annotate) -> dict:
    """Place every sample's image under ``out/images`` and call ``annotate(sample, flat_name, image_dst)`` for
    the ones that carry an annotation (background images without one stay unannotated, as in the source)."""
    samples = list(samples if samples is not None else manifest.samples)
    names = output_names(samples)
    n_box = 0
    for s in samples:
        rel = names[s.key]
        dst = out / "images" / rel
        place_image(manifest.image_path(s), dst, images)
        if s.annotation is not None or s.boxes:
            annotate(s, rel, dst)
        n_box += len(s.boxes)
    return {"images": len(samples), "boxes": n_box, "out": str(out)}
