"""Drone models for synthetic rendering: each type is a few convex 3D parts (boxes, cylinders, ellipsoids).

A part is a convex point cloud in the body frame (x right, y forward/away from the camera, z up), a colour and an
opacity. The projection of a convex solid is the convex hull of its projected vertices, so rendering a part is one
filled convex polygon, and the union of all vertices gives the rendered object's exact tight extent.

Every model is scaled so that its extent along x in the reference pose (yaw 0, roll 0: nose away from the camera,
level) is exactly its physical width W; a rotation about the image x axis (viewing elevation) keeps that extent, so
"fixed" poses give boxes exactly W * f / (D * s) px wide, while yawed/rolled poses record their true projected width.

Types (visually distinct stand-ins, not replicas):
- drone1 (DJI Matrice 3TD stand-in): dark charcoal X quadcopter, long body, gimbal ball, landing skids, 4 grey discs.
- drone2 (DJI NEO stand-in): compact white body with 4 ducted prop guards close to it.
- drone3 (DWI-S811 stand-in): orange hexacopter with a round red hub and 6 dark discs.
- drone (generic multirotor): 4/6/8 arms, random proportions, blue/green/yellow/purple/silver palette.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from dsops.optics.classes import CLASS_WIDTHS, GENERIC_WIDTH_RANGE


@dataclass(frozen=True)
class Part:
    points: np.ndarray          # (N, 3) float64, body frame, metres after scaling
    color: tuple[float, float, float]  # RGB in [0, 1]
    alpha: float = 1.0


@dataclass(frozen=True)
class DroneModel:
    cls: str
    width_m: float              # physical width = x extent in the reference pose
    parts: tuple[Part, ...]

    @cached_property
    def stacked(self) -> tuple[np.ndarray, tuple[tuple[int, int], ...]]:
        """All part vertices in one (N, 3) array and each part's [start, end) rows: one matmul per pose."""
        ends = np.cumsum([len(p.points) for p in self.parts])
        starts = np.concatenate([[0], ends[:-1]])
        return np.concatenate([p.points for p in self.parts]), tuple(zip(starts.tolist(), ends.tolist()))


# --- primitives ----------------------------------------------------------------------------------------------
def _box(c, size) -> np.ndarray:
    c = np.asarray(c, float)
    h = np.asarray(size, float) / 2
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return c + signs * h  # (8, 3)


def _cylinder(c, radius, height, n=20) -> np.ndarray:
    """Vertical (z axis) cylinder: two rings of n points."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([np.cos(a) * radius, np.sin(a) * radius, np.zeros(n)], 1)
    c = np.asarray(c, float)
    return np.concatenate([c + ring + [0, 0, height / 2], c + ring - [0, 0, height / 2]])  # (2n, 3)


def _ellipsoid(c, radii, n_lat=5, n_lon=12) -> np.ndarray:
    lat = np.linspace(-math.pi / 2, math.pi / 2, n_lat)
    lon = np.linspace(0, 2 * math.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon)
    pts = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1).reshape(-1, 3)
    return np.asarray(c, float) + pts * np.asarray(radii, float)


def _beam(p0, p1, thickness, depth=None) -> np.ndarray:
    """A square-section bar from p0 to p1 in the horizontal plane (arms, skids)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    d_xy = np.array([d[0], d[1], 0.0])
    side = np.array([-d_xy[1], d_xy[0], 0.0])
    side = side / (np.linalg.norm(side) or 1.0) * thickness / 2
    up = np.array([0.0, 0.0, (depth or thickness) / 2])
    return np.array([p + s + u for p in (p0, p1) for s in (side, -side) for u in (up, -up)])


def _normalized(cls: str, width_m: float, parts: list[Part]) -> DroneModel:
    """Scale the model so its reference-pose x extent is exactly width_m and centre its extent at the origin."""
    pts = np.concatenate([p.points for p in parts])
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    k = width_m / (hi[0] - lo[0])
    scaled = tuple(Part((p.points - centre) * k, p.color, p.alpha) for p in parts)
    return DroneModel(cls, width_m, scaled)


# --- models --------------------------------------------------------------------------------------------------
def _multirotor(n_arms, arm_r, disc_r, hub, arm_color, hub_color, disc_color, motor_color, *, start_deg=45.0,
                arm_t=0.025, disc_alpha=0.5, z_rotor=0.02) -> list[Part]:
    parts = [hub]
    for i in range(n_arms):
        a = math.radians(start_deg + 360.0 * i / n_arms)
        tip = np.array([math.cos(a) * arm_r, math.sin(a) * arm_r, 0.0])
        parts.append(Part(_beam([0, 0, 0], tip, arm_t), arm_color))
        parts.append(Part(_cylinder(tip + [0, 0, z_rotor / 2], arm_t * 0.8, z_rotor + arm_t, 10), motor_color))
        parts.append(Part(_cylinder(tip + [0, 0, z_rotor + arm_t / 2], disc_r, 0.004, 28), disc_color, disc_alpha))
    return parts


@lru_cache(maxsize=None)
def fixed_model(cls: str) -> DroneModel:
    """The model of a named type (drone1, drone2, drone3); cached: it never changes."""
    if cls == "drone1":
        charcoal, grey = (0.16, 0.17, 0.19), (0.70, 0.72, 0.75)
        hub = Part(_box([0, 0, 0], [0.12, 0.26, 0.08]), charcoal)
        parts = _multirotor(4, 0.23, 0.10, hub, charcoal, charcoal, grey, (0.05, 0.05, 0.05), arm_t=0.03,
                            disc_alpha=0.45)
        parts += [Part(_ellipsoid([0, 0.02, 0.05], [0.05, 0.11, 0.03]), (0.24, 0.25, 0.27)),
                  Part(_ellipsoid([0, -0.14, -0.05], [0.035, 0.035, 0.035]), (0.05, 0.05, 0.06)),
                  Part(_beam([-0.06, -0.08, -0.10], [-0.06, 0.08, -0.10], 0.015), charcoal),
                  Part(_beam([0.06, -0.08, -0.10], [0.06, 0.08, -0.10], 0.015), charcoal),
                  Part(_box([-0.06, 0, -0.06], [0.012, 0.012, 0.08]), charcoal),
                  Part(_box([0.06, 0, -0.06], [0.012, 0.012, 0.08]), charcoal)]
        return _normalized(cls, CLASS_WIDTHS[cls], parts)
    if cls == "drone2":
        white, guard, dark = (0.93, 0.93, 0.91), (0.82, 0.83, 0.84), (0.20, 0.20, 0.22)
        parts = [Part(_ellipsoid([0, 0, 0], [0.035, 0.05, 0.022]), white),
                 Part(_box([0, -0.045, -0.005], [0.02, 0.012, 0.02]), dark)]  # camera face
        for sx in (-1, 1):
            for sy in (-1, 1):
                c = np.array([sx * 0.045, sy * 0.045, 0.0])
                parts.append(Part(_cylinder(c, 0.033, 0.022, 28), guard, 0.95))
                parts.append(Part(_cylinder(c + [0, 0, 0.012], 0.028, 0.003, 24), dark, 0.55))
        return _normalized(cls, CLASS_WIDTHS[cls], parts)
    if cls == "drone3":
        orange, red, dark = (0.95, 0.45, 0.08), (0.75, 0.10, 0.08), (0.10, 0.10, 0.10)
        hub = Part(_cylinder([0, 0, 0], 0.06, 0.045, 24), red)
        parts = _multirotor(6, 0.17, 0.065, hub, orange, red, (0.15, 0.15, 0.15), dark, start_deg=0.0,
                            arm_t=0.022, disc_alpha=0.5)
        parts.append(Part(_ellipsoid([0, 0, 0.03], [0.04, 0.04, 0.025]), (0.98, 0.80, 0.20)))
        return _normalized(cls, CLASS_WIDTHS[cls], parts)
    raise KeyError(cls)


GENERIC_PALETTE = ((0.10, 0.30, 0.80), (0.10, 0.55, 0.25), (0.90, 0.80, 0.10), (0.50, 0.20, 0.65),
                   (0.62, 0.64, 0.68), (0.05, 0.55, 0.60))


def generic_model(rng: np.random.Generator) -> DroneModel:
    """A random multirotor of the generic class; its span is drawn from GENERIC_WIDTH_RANGE and recorded."""
    n_arms = int(rng.choice([4, 4, 6, 8]))
    color = GENERIC_PALETTE[int(rng.integers(len(GENERIC_PALETTE)))]
    accent = tuple(float(v) for v in np.clip(np.array(color) * rng.uniform(0.4, 0.8), 0, 1))
    arm_r = rng.uniform(0.16, 0.26)
    disc_r = arm_r * rng.uniform(0.3, 0.5) * (4 / n_arms) ** 0.5
    hub = Part(_cylinder([0, 0, 0], arm_r * rng.uniform(0.2, 0.35), arm_r * rng.uniform(0.15, 0.3), 20), color)
    parts = _multirotor(n_arms, arm_r, disc_r, hub, color, accent, (0.25, 0.25, 0.28), (0.08, 0.08, 0.08),
                        start_deg=float(rng.choice([0.0, 45.0, 180.0 / n_arms])), arm_t=arm_r * 0.1,
                        disc_alpha=float(rng.uniform(0.35, 0.6)))
    return _normalized("drone", float(rng.uniform(*GENERIC_WIDTH_RANGE)), parts)


def model_for(cls: str, rng: np.random.Generator) -> DroneModel:
    return generic_model(rng) if cls == "drone" else fixed_model(cls)


def rotation(yaw_deg: float, roll_deg: float, elevation_deg: float) -> np.ndarray:
    """Body-frame rotation: yaw about z (up), then roll about y (the viewing axis), then the viewing elevation about
    x. Positive elevation tips the underside towards the camera (a camera below the drone looking up)."""
    y, r, e = (math.radians(v) for v in (yaw_deg, roll_deg, elevation_deg))
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(r), 0, math.sin(r)], [0, 1, 0], [-math.sin(r), 0, math.cos(r)]])
    rx = np.array([[1, 0, 0], [0, math.cos(e), math.sin(e)], [0, -math.sin(e), math.cos(e)]])
    return rx @ ry @ rz
