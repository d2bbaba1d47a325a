"""Procedural backgrounds: sky gradients, fractal clouds, ground textures with a horizon. numpy + cv2 only.

All functions return float32 RGB images in [0, 1], shape (H, W, 3), and draw randomness only from ``rng``.
"""
from __future__ import annotations

import cv2
import numpy as np

KINDS = ("sky", "clouds", "ground", "horizon")


def fractal_noise(rng: np.random.Generator, h: int, w: int, base: int = 3, octaves: int = 5,
                  persistence: float = 0.55) -> np.ndarray:
    """Sum of upsampled random grids (value noise), normalised to [0, 1]. (H, W) float32."""
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    aspect = w / h
    for o in range(octaves):
        gh = base * 2 ** o
        gw = max(2, int(round(gh * aspect)))
        grid = rng.random((gh + 1, gw + 1), dtype=np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= persistence
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _sky(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    mood = rng.random()
    if mood < 0.6:      # clear blue
        zenith = np.array([0.20, 0.42, 0.78]) * rng.uniform(0.8, 1.1)
        horizon = np.array([0.72, 0.82, 0.93]) * rng.uniform(0.9, 1.05)
    elif mood < 0.85:   # overcast
        g = rng.uniform(0.55, 0.85)
        zenith = np.array([g, g, g + 0.03]) * rng.uniform(0.85, 1.0)
        horizon = np.array([g + 0.08, g + 0.08, g + 0.1])
    else:               # dusk
        zenith = np.array([0.25, 0.30, 0.55])
        horizon = np.array([0.95, 0.62, 0.38]) * rng.uniform(0.85, 1.05)
    t = np.linspace(0, 1, h, dtype=np.float32)[:, None, None] ** rng.uniform(0.6, 1.6)
    img = zenith[None, None, :] * (1 - t) + horizon[None, None, :] * t
    return np.broadcast_to(img, (h, w, 3)).astype(np.float32)


def _clouds(rng: np.random.Generator, img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    n = fractal_noise(rng, h, w, base=int(rng.integers(2, 5)), octaves=5)
    cover = rng.uniform(0.3, 0.75)
    a = np.clip((n - cover) / rng.uniform(0.08, 0.3), 0, 1)[..., None]
    shade = rng.uniform(0.75, 1.0)
    cloud = np.array([shade, shade, shade * 1.01], np.float32) * (0.85 + 0.15 * n[..., None])
    return img + (cloud - img) * a


def _ground_texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    palettes = (((0.22, 0.35, 0.14), (0.42, 0.50, 0.22)),    # grass / fields
                ((0.40, 0.33, 0.24), (0.60, 0.52, 0.40)),    # soil / dry
                ((0.33, 0.34, 0.35), (0.58, 0.58, 0.57)),    # concrete / urban
                ((0.12, 0.22, 0.12), (0.25, 0.36, 0.18)))    # forest
    a, b = (np.array(c, np.float32) for c in palettes[int(rng.integers(len(palettes)))])
    n1 = fractal_noise(rng, h, w, base=int(rng.integers(3, 8)), octaves=6, persistence=0.6)[..., None]
    img = a + (b - a) * n1
    if rng.random() < 0.5:  # field stripes / roads: a few straight bands
        for _ in range(int(rng.integers(1, 4))):
            p0 = (int(rng.integers(-w, 2 * w)), -10)
            p1 = (int(rng.integers(-w, 2 * w)), h + 10)
            col = tuple(float(v) for v in (b * rng.uniform(0.8, 1.3)).clip(0, 1))
            cv2.line(img, p0, p1, col, int(rng.integers(2, max(3, w // 30))), cv2.LINE_AA)
    return img


def background(rng: np.random.Generator, h: int, w: int, kind: str) -> np.ndarray:
    """A (h, w, 3) float32 background of ``kind``. It is synthesised at half resolution and upsampled once:
    detail finer than 2 px is lost (sensor noise and blur hide that), the cost drops about 4x."""
    return background_and_skyline(rng, h, w, kind)[0]


def background_and_skyline(rng: np.random.Generator, h: int, w: int,
                           kind: str) -> tuple[np.ndarray, np.ndarray | None]:
    """``background`` and, for a horizon, the row of the sky's lower edge in each column ((w,) float32; None for
    the other kinds). The same draws from ``rng`` as ``background``."""
    hh, hw = (h + 1) // 2, (w + 1) // 2
    half, skyline = _background(rng, hh, hw, kind)
    if skyline is not None:
        # the edge is half-way up the 1 px ramp (+0.5); the upsampling's pixel centres: row (y + 0.5) * 2 - 0.5
        skyline = cv2.resize((skyline[None, :] + 1.0) * (h / hh) - 0.5, (w, 1), interpolation=cv2.INTER_LINEAR)[0]
    return cv2.resize(half, (w, h), interpolation=cv2.INTER_LINEAR), skyline


def _background(rng: np.random.Generator, h: int, w: int, kind: str) -> tuple[np.ndarray, np.ndarray | None]:
    skyline = None
    if kind == "sky":
        img = _sky(rng, h, w).copy()
    elif kind == "clouds":
        img = _clouds(rng, _sky(rng, h, w))
    elif kind == "ground":
        img = _ground_texture(rng, h, w)
    elif kind == "horizon":
        sky = _sky(rng, h, w)
        if rng.random() < 0.5:
            sky = _clouds(rng, sky)
        ground = _ground_texture(rng, h, w)
        # horizon line with a jagged tree/building line (1-D fractal profile)
        y0 = rng.uniform(0.45, 0.95) * h
        prof = fractal_noise(rng, 1, w, base=4, octaves=5)[0] * rng.uniform(0.02, 0.12) * h
        skyline = (y0 - prof).astype(np.float32)
        yy = np.arange(h, dtype=np.float32)[:, None]
        m = np.clip(yy - skyline[None, :], 0, 1)[..., None]  # 1 px soft edge
        treeline = ground * rng.uniform(0.5, 0.8)
        band = np.clip((yy - skyline[None, :]) / max(2.0, 0.03 * h), 0, 1)[..., None]
        img = sky * (1 - m) + (treeline * (1 - band) + ground * band) * m
    else:
        raise ValueError(f"unknown background kind {kind!r}; known: {', '.join(KINDS)}")
    # global illumination: gain and a slight colour cast
    gain = rng.uniform(0.75, 1.15)
    cast = 1 + rng.uniform(-0.05, 0.05, 3)
    # (values above 1 saturate when the frame is quantised to uint8)
    img = np.ascontiguousarray(img, dtype=np.float32)
    img *= (gain * cast).astype(np.float32)
    return img, skyline
