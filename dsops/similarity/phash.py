"""Perceptual hashes: a 64-bit DCT hash (pHash) of the whole image and of a few crop windows, cached by sha256.

pHash (Zauner 2010, as in the imagehash library): grey, resize to 32x32 (area), 2-D DCT, keep the 8x8 lowest
frequencies, one bit per coefficient above their median. It survives resizing and recompression (distance <= 4 of 64
on DroneNet) but not cropping: a 5 % crop moves every frequency and costs 15-30 bits. So each image also gets hashes
of WINDOWS, sub-rectangles a cropped copy is likely to equal (centre crops, and crops from one side or one corner).
Two images are near duplicates when either one's full-image hash is close to any window hash of the other.

The cache is a JSON sidecar {sha256: [16-hex-digit hash per window]}, keyed by the image bytes' sha256 so renamed or
moved images are not re-hashed, and stamped with HASH_VERSION so a change of the recipe invalidates it. The same
file keeps the geometric checks of candidate pairs (verify.py), keyed by both images' sha256.
"""
from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from dsops.core.cpus import usable_cores
from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json
from dsops.similarity.verify import VERIFY_VERSION

# (x0, y0, x1, y1) as fractions of width / height. Index 0 must be the full image.
WINDOWS: tuple[tuple[float, float, float, float], ...] = (
    (0.0, 0.0, 1.0, 1.0),
    (0.04, 0.04, 0.96, 0.96), (0.08, 0.08, 0.92, 0.92),                              # centre crops
    (0.05, 0.0, 1.0, 1.0), (0.0, 0.0, 0.95, 1.0), (0.0, 0.05, 1.0, 1.0), (0.0, 0.0, 1.0, 0.95),  # one side
    (0.05, 0.05, 1.0, 1.0), (0.0, 0.05, 0.95, 1.0), (0.05, 0.0, 1.0, 0.95), (0.0, 0.0, 0.95, 0.95),  # corners
)
HASH_VERSION = "phash-dct8-base128-w11-v1"
CACHE_KIND = "dsops.dedupe-cache"


def phash64(gray: np.ndarray) -> int:
    """pHash of a 2-D uint8 image as an unsigned 64-bit integer (bit 63 = lowest frequency)."""
    import cv2

    small = cv2.resize(gray, (32, 32), interpolation=cv2.INTER_AREA).astype(np.float32)
    low = cv2.dct(small)[:8, :8]
    bits = (low > np.median(low)).reshape(-1)
    return int(np.packbits(bits).view(">u8")[0])


BASE = 128  # every image is first area-resized to BASE x BASE; windows are cut from that (1 resize, not 11)


def image_hashes(gray: np.ndarray) -> np.ndarray:
    """(len(WINDOWS),) uint64: pHash of every window of ``gray`` (H, W)."""
    import cv2

    base = cv2.resize(gray, (BASE, BASE), interpolation=cv2.INTER_AREA)
    out = np.empty(len(WINDOWS), dtype=np.uint64)
    for k, (x0, y0, x1, y1) in enumerate(WINDOWS):
        crop = base[round(y0 * BASE):round(y1 * BASE), round(x0 * BASE):round(x1 * BASE)]
        out[k] = phash64(crop)
    return out


def hash_file(path: str | os.PathLike) -> np.ndarray:
    from dsops.core.image import read_image

    return image_hashes(read_image(path, "gray"))


class DedupeCache:
    """Per-image hashes (by sha256) and per-pair geometric checks (by the two sha256), in one JSON sidecar.

    Each part is stamped with its recipe version; a part whose version differs is dropped, not trusted.
    """

    def __init__(self, path: str | os.PathLike | None):
        self.path = Path(path) if path else None
        self.verify_version = VERIFY_VERSION
        self.hashes: dict[str, np.ndarray] = {}
        self.pairs: dict[str, list] = {}     # "shaA|shaB" (sorted) -> [inliers, 2x3 matrix A->B or None]
        self.dirty = False
        if self.path and self.path.is_file():
            try:
                doc = json.loads(self.path.read_text(encoding="utf-8"))
            except json.JSONDecodeError as e:
                raise DataError(f"dedupe cache is not JSON: {e.msg}", file=str(self.path),
                                fix="delete the file; it is rebuilt on the next run") from None
            if doc.get("kind") != CACHE_KIND:
                raise DataError(f"not a dsops dedupe cache (kind={doc.get('kind')!r})", file=str(self.path),
                                fix="point the cache option at a file of its own")
            if doc.get("hash_version") == HASH_VERSION:
                self.hashes = {k: np.array([int(x, 16) for x in v], dtype=np.uint64)
                               for k, v in doc.get("hashes", {}).items()}
            if doc.get("verify_version") == VERIFY_VERSION:
                self.pairs = dict(doc.get("pairs", {}))

    @staticmethod
    def pair_key(sha_a: str, sha_b: str) -> str:
        return "|".join(sorted((sha_a, sha_b)))

    def get(self, sha256: str) -> np.ndarray | None:
        return self.hashes.get(sha256)

    def put(self, sha256: str, hashes: np.ndarray) -> None:
        self.hashes[sha256] = hashes
        self.dirty = True

    def put_pair(self, key: str, value: list) -> None:
        self.pairs[key] = value
        self.dirty = True

    def save(self) -> None:
        if not (self.path and self.dirty):
            return
        doc = {"kind": CACHE_KIND, "hash_version": HASH_VERSION, "verify_version": self.verify_version,
               "windows": [list(w) for w in WINDOWS],
               "hashes": {k: [f"{int(x):016x}" for x in v] for k, v in sorted(self.hashes.items())},
               "pairs": dict(sorted(self.pairs.items()))}
        atomic_write_json(self.path, doc, indent=None)
        self.dirty = False


def hash_images(items: Sequence[tuple[str, Path]], cache: DedupeCache | None = None,
                progress: Callable[[Iterable], Iterable] | None = None) -> np.ndarray:
    """(N, len(WINDOWS)) uint64 for ``items`` = [(sha256, path)]; each distinct sha256 is hashed once."""
    cache = cache or DedupeCache(None)
    out = np.empty((len(items), len(WINDOWS)), dtype=np.uint64)
    todo: dict[str, list[int]] = {}
    for i, (sha, path) in enumerate(items):
        hit = cache.get(sha)
        if hit is not None:
            out[i] = hit
        else:
            todo.setdefault(sha, []).append(i)
    jobs = list(todo.items())
    # OpenCV releases the GIL while decoding and resizing, so threads use every core (and need no fork).
    with ThreadPoolExecutor(max_workers=usable_cores()) as pool:
        results = pool.map(lambda job: hash_file(items[job[1][0]][1]), jobs)
        for (sha, rows), h in zip(jobs, progress(results, total=len(jobs), desc="perceptual hashes")
                                  if progress else results):
            cache.put(sha, h)
            out[rows] = h
    return out
