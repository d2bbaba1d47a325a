"""Geometric check of near-duplicate candidates: ORB keypoints, cross-checked matches, RANSAC similarity fit.

Why: perceptual hashes of plain-sky photos sit close together whatever the drone, and DroneNet's shared
``shutterstock.com`` strip makes every image look alike at 8x8 frequencies; hash distance alone at a radius wide
enough for cropped copies glued 423 of DroneNet's 2664 images into one cluster. A true copy (resized, recompressed,
cropped) keeps its keypoints in one similarity transform: 47+ inliers (median ~150) on planted copies, while
different photos of a drone on sky get 5-20 (most of them on the watermark text). Both images are scaled to the same
longer side first, so a half-size copy is matched at the original's scale.

Photos with almost no texture (an overcast sky, a blurred field) give too few keypoints to count on; for those the
check falls back on the mean absolute grey difference of aligned 32x32 thumbnails (MAX_MAD grey levels).

The fitted transform (copy pixels -> original pixels) also lets label conflicts be checked in one frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SIDE = 256              # both images resized to this longer side before keypoints
FEATURES = 300
RANSAC_PX = 3.0         # reprojection tolerance at SIDE scale
FEATURELESS = 40        # fewer keypoints than this in either image: decide by the thumbnail difference
MIN_RATIO = 0.5         # ... or by the share of keypoints that are inliers (with at least RATIO_INLIERS of them)
RATIO_INLIERS = 12
MAX_MAD = 4.0           # grey levels (of 255) between aligned thumbnails of two featureless copies
THUMB = 32
BASE = 64               # whole-image grey kept per image, windows cut from it for the thumbnail difference
VERIFY_VERSION = f"orb{FEATURES}-side{SIDE}-sim-ransac{RANSAC_PX}-thumb{THUMB}-base{BASE}-v3"


@dataclass(frozen=True)
class Check:
    """The measurements of one candidate pair (cached); ``confirmed`` turns them into a decision."""

    inliers: int
    keypoints: int                           # the smaller keypoint count of the two images
    mad: float                               # mean absolute difference of the aligned thumbnails
    transform: tuple[float, ...] | None      # 2x3 row-major, first image's pixels -> second's

    def to_list(self) -> list:
        return [self.inliers, self.keypoints, round(self.mad, 4), None if self.transform is None else list(self.transform)]

    @classmethod
    def from_list(cls, v: list) -> "Check":
        return cls(int(v[0]), int(v[1]), float(v[2]), None if v[3] is None else tuple(float(x) for x in v[3]))

    def confirmed(self, min_inliers: int) -> bool:
        if self.keypoints < FEATURELESS:
            return self.mad <= MAX_MAD
        return self.inliers >= min_inliers or (
            self.inliers >= RATIO_INLIERS and self.inliers >= MIN_RATIO * self.keypoints)


@dataclass(frozen=True)
class Features:
    scale: float            # SIDE / longer side of the original image
    points: np.ndarray      # (K, 2) float32 at SIDE scale
    descriptors: np.ndarray | None  # (K, 32) uint8
    base: np.ndarray        # (BASE, BASE) uint8 grey, the whole image squeezed (as phash does); 4 KB per image


def features(gray: np.ndarray) -> Features:
    import cv2

    base = cv2.resize(gray, (BASE, BASE), interpolation=cv2.INTER_AREA)
    h, w = gray.shape[:2]
    scale = SIDE / max(h, w)
    small = cv2.resize(gray, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    # Smaller FAST threshold and patch than the defaults: 256-px images of smooth sky have few corners.
    orb = cv2.ORB_create(FEATURES, fastThreshold=10, edgeThreshold=15, patchSize=15)
    kps, desc = orb.detectAndCompute(small, None)
    pts = np.array([k.pt for k in kps], dtype=np.float32).reshape(-1, 2)
    return Features(scale, pts, desc, base)


def thumbnail_difference(a: Features, b: Features, window: tuple[float, float, float, float], window_of_b: bool
                         ) -> float:
    """Mean |a - b| of 32x32 thumbnails, one image whole and the other cut to the hash-matched ``window``."""
    import cv2

    def cut(f: Features) -> np.ndarray:
        x0, y0, x1, y1 = (round(v * BASE) for v in window)
        return f.base[y0:y1, x0:x1]

    ta = a.base if window_of_b else cut(a)
    tb = cut(b) if window_of_b else b.base
    small = [cv2.resize(t, (THUMB, THUMB), interpolation=cv2.INTER_AREA).astype(np.float32) for t in (ta, tb)]
    return float(np.abs(small[0] - small[1]).mean())


def check(a: Features, b: Features, window: tuple[float, float, float, float], window_of_b: bool) -> Check:
    inliers, m = match(a, b)
    return Check(inliers, min(len(a.points), len(b.points)), thumbnail_difference(a, b, window, window_of_b),
                 None if m is None else tuple(float(x) for x in m.reshape(-1)))


def match(a: Features, b: Features) -> tuple[int, np.ndarray | None]:
    """(inliers, 2x3 matrix mapping a's pixels to b's pixels) of the best similarity transform; (0, None) if none."""
    import cv2

    if a.descriptors is None or b.descriptors is None or len(a.points) < 4 or len(b.points) < 4:
        return 0, None
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(a.descriptors, b.descriptors)
    if len(matches) < 4:
        return 0, None
    pa = a.points[[m.queryIdx for m in matches]]
    pb = b.points[[m.trainIdx for m in matches]]
    # A fixed RNG seed keeps RANSAC, and so the split, byte-for-byte reproducible.
    cv2.setRNGSeed(0)
    m, inl = cv2.estimateAffinePartial2D(pa, pb, method=cv2.RANSAC, ransacReprojThreshold=RANSAC_PX,
                                         maxIters=1000, confidence=0.995)
    if m is None or inl is None:
        return 0, None
    # pixels_b = (M @ [pixels_a * sa, 1]) / sb
    pix = m.astype(np.float64).copy()
    pix[:, :2] *= a.scale
    pix /= b.scale
    return int(inl.sum()), pix
