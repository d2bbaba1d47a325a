"""Project a drone model through a pinhole camera and composite it, antialiased, onto an image.

Projection is weak perspective about the object's centre depth Z (the optical-axis distance): every vertex maps
to u = cx + f_px * (X + x) / Z, v = cy + f_px * (Y - z) / Z. That is exactly the similar-triangle model ranging
inverts (D = W * f / (p * s)); drones are < 1 m across at >= 0.5 m, where true perspective differs by < 1 % of the
width but would make the "truth" depend on pose. Parts are drawn far to near at SUPERSAMPLE x resolution into a
premultiplied colour + coverage layer over the object's bounding pixels, then area-downsampled and composited,
so edges are antialiased with sub-pixel accuracy and the tight box (the hull of the projected vertices) is the
rendered object's true extent.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from dsops.optics.camera import Camera
from dsops.synth.drones import DroneModel, rotation

SUPERSAMPLE = 4
_SHIFT = 3  # fixed-point fraction bits for cv2 polygon vertices (1/8 of a supersampled pixel)


@dataclass(frozen=True)
class Pose:
    yaw_deg: float = 0.0
    roll_deg: float = 0.0
    elevation_deg: float = 15.0


@dataclass(frozen=True)
class Projection:
    polygons: tuple[np.ndarray, ...]   # per part (K, 2) hull in continuous pixel coords, far to near
    colors: tuple[tuple[float, float, float], ...]
    alphas: tuple[float, ...]
    box: tuple[float, float, float, float]  # tight extent x1, y1, x2, y2 (continuous pixels)

    def shifted(self, du: float, dv: float) -> "Projection":
        """The same object moved by (du, dv) px: under weak perspective a lateral move is a pure translation."""
        d = np.array([du, dv])
        x1, y1, x2, y2 = self.box
        return Projection(tuple(p + d for p in self.polygons), self.colors, self.alphas,
                          (x1 + du, y1 + dv, x2 + du, y2 + dv))


def project(model: DroneModel, pose: Pose, camera: Camera, position: tuple[float, float, float],
            light: float = 1.0) -> Projection:
    """``position`` is the object centre in camera coordinates (X right, Y down, Z forward), metres."""
    X, Y, Z = position
    if Z <= 0:
        raise ValueError(f"object depth must be positive, got {Z}")
    R = rotation(pose.yaw_deg, pose.roll_deg, pose.elevation_deg)
    k = camera.focal_px / Z
    cx, cy = camera.principal_point
    pts, bounds = model.stacked
    P = pts @ R.T                                    # (N, 3) all vertices after pose
    uv = np.empty((len(P), 2))
    uv[:, 0] = cx + k * (X + P[:, 0])
    uv[:, 1] = cy + k * (Y - P[:, 2])
    uv32 = uv.astype(np.float32)
    cos_e = math.cos(math.radians(pose.elevation_deg))
    items = []
    for part, (a, b) in zip(model.parts, bounds):
        hull = cv2.convexHull(uv32[a:b]).reshape(-1, 2).astype(np.float64)
        # Lighting: parts whose top faces the sky are lit, the underside is darker (elevation shows it).
        shade = light * (0.85 + 0.25 * cos_e * (1 if P[a:b, 2].mean() > 0 else -0.4))
        color = tuple(float(min(1.0, c * shade)) for c in part.color)
        items.append((float(P[a:b, 1].mean()), hull, color, part.alpha))
    items.sort(key=lambda t: -t[0])                  # far first
    lo, hi = uv.min(0), uv.max(0)
    box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    return Projection(tuple(t[1] for t in items), tuple(t[2] for t in items), tuple(t[3] for t in items), box)


def composite(img: np.ndarray, proj: Projection, haze: float = 0.0, haze_color=None) -> None:
    """Draw ``proj`` onto float32 RGB ``img`` in place. ``haze`` in [0, 1) blends the object towards ``haze_color``
    (atmospheric perspective for far targets)."""
    h, w = img.shape[:2]
    x1, y1, x2, y2 = proj.box
    rx0, ry0 = max(0, int(math.floor(x1)) - 1), max(0, int(math.floor(y1)) - 1)
    rx1, ry1 = min(w, int(math.ceil(x2)) + 1), min(h, int(math.ceil(y2)) + 1)
    if rx1 <= rx0 or ry1 <= ry0:
        return
    S = SUPERSAMPLE
    sw, sh = (rx1 - rx0) * S, (ry1 - ry0) * S
    col = np.zeros((sh, sw, 3), np.float32)      # premultiplied colour
    cov = np.zeros((sh, sw), np.float32)         # coverage (alpha)
    mask = np.zeros((sh, sw), np.uint8)
    scale = float(S << _SHIFT)
    for poly, color, alpha in zip(proj.polygons, proj.colors, proj.alphas):
        # continuous coord c -> supersampled pixel-centre coord (c - r0) * S - 0.5
        pts = np.empty_like(poly)
        pts[:, 0] = (poly[:, 0] - rx0) * scale - (0.5 * (1 << _SHIFT))
        pts[:, 1] = (poly[:, 1] - ry0) * scale - (0.5 * (1 << _SHIFT))
        ipts = np.round(pts).astype(np.int32)
        if alpha >= 1.0:
            cv2.fillConvexPoly(col, ipts, color, cv2.LINE_8, _SHIFT)
            cv2.fillConvexPoly(cov, ipts, 1.0, cv2.LINE_8, _SHIFT)
            continue
        # translucent part (rotor discs): blend inside its own bounding rectangle only
        bx0, by0 = np.maximum(ipts.min(0) >> _SHIFT, 0)
        bx1, by1 = np.minimum((ipts.max(0) >> _SHIFT) + 2, (sw, sh))
        if bx1 <= bx0 or by1 <= by0:
            continue
        m = mask[by0:by1, bx0:bx1]
        m[:] = 0
        cv2.fillConvexPoly(m, ipts - (np.array([bx0, by0]) << _SHIFT), 1, cv2.LINE_8, _SHIFT)
        a = m.astype(np.float32)[..., None] * alpha
        c = col[by0:by1, bx0:bx1]
        c += (np.asarray(color, np.float32) - c) * a
        v = cov[by0:by1, bx0:bx1]
        v += (1 - v) * a[..., 0]
    size = (rx1 - rx0, ry1 - ry0)
    col = cv2.resize(col, size, interpolation=cv2.INTER_AREA)
    cov = cv2.resize(cov, size, interpolation=cv2.INTER_AREA)[..., None]
    if haze > 0:
        hc = np.asarray(haze_color if haze_color is not None else (0.8, 0.85, 0.9), np.float32)
        col = col * (1 - haze) + hc * haze * cov
    roi = img[ry0:ry1, rx0:rx1]
    roi *= 1 - cov
    roi += col


def finish(img: np.ndarray, rng: np.random.Generator, *, blur_max: float, noise_max: float,
           motion_blur_p: float = 0.1) -> np.ndarray:
    """Camera effects on the whole frame: defocus/motion blur, sensor noise; returns uint8 RGB."""
    if blur_max > 0 and rng.random() < 0.5:
        s = float(rng.uniform(0.3, blur_max))
        img = cv2.GaussianBlur(img, (0, 0), s)
    if motion_blur_p > 0 and rng.random() < motion_blur_p:
        n = int(rng.integers(3, 6))
        k = np.zeros((n, n), np.float32)
        cv2.line(k, (0, int(rng.integers(n))), (n - 1, int(rng.integers(n))), 1.0, 1)
        img = cv2.filter2D(img, -1, k / k.sum())
    if noise_max > 0:
        sigma = float(rng.uniform(0, noise_max))
        if sigma > 0.2:
            # one saturating pass: 255 * img + sigma * noise + 0.5 -> uint8 (clipped at 0 and 255)
            return cv2.addWeighted(img, 255.0, _noise_window(rng, img.shape), sigma, 0.0, dtype=cv2.CV_8U)
    return cv2.convertScaleAbs(img, alpha=255.0)


_NOISE_BANK: dict[tuple[int, ...], np.ndarray] = {}


def _noise_window(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Unit Gaussian noise for one frame: a random window of a fixed, seeded bank 64 px larger than the frame.
    Drawing fresh normals costs ~20 ms per VGA frame; a window costs nothing and stays deterministic."""
    h, w, c = shape
    bank = _NOISE_BANK.get(shape)
    if bank is None:
        bank = np.random.default_rng(12345).standard_normal((h + 64, w + 64, c), dtype=np.float32)
        _NOISE_BANK[shape] = bank
    y, x = int(rng.integers(64)), int(rng.integers(64))
    return bank[y:y + h, x:x + w]
