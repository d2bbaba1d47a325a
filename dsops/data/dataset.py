"""A split of a manifest as a training / validation dataset.

Each item is fully determined by ``(seed, epoch, index)``: the mosaic partners, the mosaic centre and every
albumentations draw come from a generator seeded with those three numbers. So a batch does not depend on how many
loader workers or DDP ranks produced it, and a resumed run sees exactly the data an uninterrupted run would have.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import torch
from torch.utils.data import Dataset

from dsops.core.cpus import usable_cores
from dsops.core.errors import DataError
from dsops.core.image import read_image
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.core.types import Sample
from dsops.data.letterbox import fit_long_side, pad_to_square, resize_to
from dsops.data.mosaic import mosaic4


def item_seed(seed: int, epoch: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, epoch, index]).generate_state(1)[0])


def jpeg_reduction(width: int, height: int, imgsz: int) -> int:
    """The largest DCT scale (1, 2, 4, 8) that still decodes a width x height JPEG to >= imgsz on its long side.

    A 1920x1080 frame trained at 640 decodes at 960x540 in about a third of the time of a full decode, and the
    resize that follows still only shrinks.
    """
    k = 8
    while k > 1 and -(-max(width, height) // k) < imgsz:
        k //= 2
    return k


def decoded_bytes(samples: list[Sample], imgsz: int) -> int:
    """What ``fill_cache`` would hold for these samples: each image RGB uint8 at its resized size (read from the
    manifest's sizes; no image is opened)."""
    return sum(w * h * 3 for w, h, _ in (fit_long_side(s.width, s.height, imgsz) for s in samples))


class DetectionDataset(Dataset):
    """Items: ``(image uint8 CHW tensor, targets (N, 5) float [cls, x1, y1, x2, y2] pixels, index)``."""

    def __init__(self, manifest: Manifest, samples: list[Sample], imgsz: int, *, augment: bool = False,
                 pipeline=None, mosaic: float = 1.0, seed: int = 0, cache: bool = False):
        self.manifest, self.samples, self.imgsz = manifest, list(samples), int(imgsz)
        self.augment, self.pipeline, self.mosaic_p, self.seed = augment, pipeline, float(mosaic), int(seed)
        self.paths = [manifest.image_path(s) for s in self.samples]
        self.epoch = 0
        self.mosaic_on = augment and self.mosaic_p > 0
        self._cache: list | None = [None] * len(self.samples) if cache else None
        if not self.samples:
            raise DataError(f"no samples to load from manifest {manifest.name!r}",
                            fix="check the split name, or run `dsops split` first")

    def set_epoch(self, epoch: int, mosaic_on: bool | None = None) -> None:
        """Called before each epoch (before the loader's workers start, so they see it)."""
        self.epoch = int(epoch)
        if mosaic_on is not None:
            self.mosaic_on = self.augment and self.mosaic_p > 0 and mosaic_on

    @property
    def cached(self) -> bool:
        return self._cache is not None

    def __len__(self) -> int:
        return len(self.samples)

    def load(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Image resized to long side imgsz, and its boxes ``(N, 5)`` [cls, x1, y1, x2, y2] in that frame."""
        if self._cache is not None and self._cache[i] is not None:
            return self._cache[i]
        s, path = self.samples[i], self.paths[i]
        k = jpeg_reduction(s.width, s.height, self.imgsz) if path.suffix.lower() in (".jpg", ".jpeg") else 1
        img = read_image(path, "rgb", k)  # the one reader: stored pixels (EXIF ignored), DCT-scaled for JPEG
        if img.shape[:2] != (-(-s.height // k), -(-s.width // k)):
            raise DataError(f"image is {img.shape[1]}x{img.shape[0]} (decoded at 1/{k}), the manifest says "
                            f"{s.width}x{s.height}", file=str(path), fix="re-ingest: the file changed since")
        w, h, r = fit_long_side(s.width, s.height, self.imgsz)
        img = resize_to(img, w, h)
        b = np.array([[bx.cls, bx.x1, bx.y1, bx.x2, bx.y2] for bx in s.boxes], np.float32).reshape(-1, 5)
        b[:, 1:] *= r
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, w)  # DroneNet boxes stick out by a hair; clip once here
        b[:, [2, 4]] = b[:, [2, 4]].clip(0, h)
        out = (img, b)
        if self._cache is not None:
            self._cache[i] = out
        return out

    def fill_cache(self, progress: bool = True) -> int:
        """Decode every image once (threads: OpenCV releases the GIL) before loader workers fork, so they share
        one copy instead of each filling its own; returns the bytes held."""
        if self._cache is None:
            return 0
        todo = [i for i, c in enumerate(self._cache) if c is None]
        with ThreadPoolExecutor(max_workers=usable_cores()) as pool:
            for _ in progress_bar(pool.map(self.load, todo), total=len(todo), desc="caching images", unit="img",
                                  enabled=progress):
                pass
        return sum(c[0].nbytes for c in self._cache)

    def __getitem__(self, i: int):
        rng = np.random.default_rng(item_seed(self.seed, self.epoch, i))
        use_mosaic = self.mosaic_on and rng.random() < self.mosaic_p
        if use_mosaic:
            idx = [i, *rng.integers(0, len(self), size=3).tolist()]
            parts = [self.load(j) for j in idx]
            img, xyxy, cls = mosaic4([p[0] for p in parts], [p[1] for p in parts], self.imgsz, rng)
        else:
            img, b = self.load(i)
            img, xyxy = pad_to_square(img, b[:, 1:], self.imgsz)
            cls = b[:, 0].astype(np.int64)
        if self.augment and self.pipeline is not None:
            self.pipeline.set_random_seed(int(rng.integers(2 ** 31)))
            r = self.pipeline(image=img, bboxes=xyxy, cls=cls)
            img = r["image"]
            xyxy = np.asarray(r["bboxes"], np.float32).reshape(-1, 4)
            cls = np.asarray(r["cls"]).astype(np.int64).reshape(-1)
        targets = np.concatenate([cls[:, None].astype(np.float32), xyxy], 1) if len(cls) else np.zeros((0, 5), np.float32)
        image = torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))
        return image, torch.from_numpy(targets), i


def collate(batch):
    """-> images (B, 3, S, S) uint8, targets (M, 6) [batch_idx, cls, x1, y1, x2, y2], indices (B,)."""
    images, targets, idx = zip(*batch)
    t = [torch.cat([torch.full((len(x), 1), float(k)), x], 1) for k, x in enumerate(targets)]
    return torch.stack(images), torch.cat(t, 0), torch.tensor(idx)
