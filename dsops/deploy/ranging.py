"""Similar-triangle monocular ranging, D = W * f / (p * s), and its calibration from frames at known distances.

W is the class's physical width (dsops.optics.classes, per-class overrides), f / s the camera's focal length in
pixels (Camera.focal_px: focal_mm / pixel pitch, or the calibrated value), p the box width in pixels, measured
from the (filtered) box after undistorting its edge midpoints when the camera profile has OpenCV intrinsics. A class
without a known width gets no distance, and the result says why.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dsops.core.errors import DataError
from dsops.optics.camera import Camera
from dsops.optics.classes import CLASS_WIDTHS


@dataclass(frozen=True)
class RangeResult:
    distance_m: float | None
    width_px: float             # the width used (after undistortion)
    reason: str | None = None   # why there is no distance


def class_widths(overrides: dict[str, float | None] | None = None) -> dict[str, float | None]:
    return {**CLASS_WIDTHS, **(overrides or {})}


class Ranger:
    def __init__(self, camera: Camera, names: list[str] | tuple[str, ...],
                 widths: dict[str, float | None] | None = None):
        self.camera = camera
        self.names = list(names)
        self.widths = class_widths(widths)

    def width_px(self, xyxy) -> float:
        x1, y1, x2, y2 = (float(v) for v in xyxy)
        cam = self.camera
        if cam.K is None or not cam.dist or not any(cam.dist):
            return x2 - x1
        import cv2

        K = np.asarray(cam.K, np.float64)
        # A drone's widest points are its rotor tips at about mid-height, so undistort the midpoints of the
        # box's left and right edges (continuous pixel coords -> OpenCV pixel-centre coords and back).
        cy = (y1 + y2) / 2
        pts = np.array([[[x1, cy]], [[x2, cy]]], np.float64) - 0.5
        und = cv2.undistortPoints(pts, K, np.asarray(cam.dist, np.float64), P=K).reshape(-1, 2) + 0.5
        return float(und[1, 0] - und[0, 0])

    def measure(self, xyxy, cls: int | str) -> RangeResult:
        name = cls if isinstance(cls, str) else (self.names[cls] if 0 <= cls < len(self.names) else f"class{cls}")
        p = self.width_px(xyxy) + self.camera.width_offset_px
        W = self.widths.get(name)
        if W is None:
            why = (f"class {name!r} has no known physical width" if name in self.widths
                   else f"class {name!r} is not in the width table")
            return RangeResult(None, p, why + f" (give one with --width {name}=METRES)")
        if p <= 0:
            return RangeResult(None, p, "box has no width")
        return RangeResult(float(_distance(W, p, self.camera, name)), p)


@dataclass(frozen=True)
class Measurement:
    cls: str
    width_px: float
    distance_m: float           # tape-measured truth


def fit_focal_px(ms: list[Measurement], widths: dict[str, float | None], offset_px: float = 0.0) -> float:
    """Least squares on the relative error: minimise sum((W f / (p D) - 1)^2) over f -> f = sum(a) / sum(a^2)
    with a = W / (p D) (p the measured width plus ``offset_px``)."""
    a = np.array([widths[m.cls] / ((m.width_px + offset_px) * m.distance_m) for m in ms])
    return float(a.sum() / np.square(a).sum())


def fit_focal_and_offset(ms: list[Measurement], widths: dict[str, float | None]) -> tuple[float, float]:
    """f and o in p + o = f W / D, the measured width p plus a constant offset being the true one: linear least
    squares on the relative width residual, (f u - o - p) / p with u = W / D."""
    p = np.array([m.width_px for m in ms])
    u = np.array([widths[m.cls] / m.distance_m for m in ms])
    if len(ms) < 3 or p.max() < 1.5 * p.min():
        raise DataError(f"a width offset needs at least 3 frames whose box widths differ by 1.5x or more, got "
                        f"{len(ms)} frames of {p.min():.1f}-{p.max():.1f} px",
                        fix="measure the drone near and far (e.g. 5, 10, 20 m), or calibrate without --offset")
    A = np.stack([u / p, -1.0 / p], 1)
    (f, o), *_ = np.linalg.lstsq(A, np.ones(len(p)), rcond=None)
    return float(f), float(o)


def calibrate(ms: list[Measurement], camera: Camera, widths: dict[str, float | None] | None = None, *,
              per_class: bool = False, offset: bool = False) -> tuple[Camera, dict]:
    """Fit the effective f/s (with ``offset``, also a constant pixel offset of the box width; with ``per_class``,
    a multiplicative correction per class on top) from frames at known distances. Returns the updated camera and
    a report (errors before and after)."""
    widths = class_widths(widths)
    usable = [m for m in ms if widths.get(m.cls) is not None and m.width_px > 0 and m.distance_m > 0]
    skipped = len(ms) - len(usable)
    if len(usable) < 2:
        raise DataError(f"calibration needs at least 2 measurements of classes with a known width, got {len(usable)}"
                        f" ({skipped} skipped: unknown width or non-positive values)",
                        fix="measure a few frames of drone1/drone2/drone3 at tape-measured distances")
    before = _errors(usable, widths, camera)
    f, o = fit_focal_and_offset(usable, widths) if offset else (fit_focal_px(usable, widths), 0.0)
    new = replace(camera, calibrated_focal_px=f, class_correction={}, width_offset_px=o)
    if per_class:
        corr = {}
        for c in sorted({m.cls for m in usable}):
            sub = [m for m in usable if m.cls == c]
            corr[c] = fit_focal_px(sub, widths, o) / f
        new = replace(new, class_correction=corr)
    after = _errors(usable, widths, new)
    report = {"measurements": len(usable), "skipped": skipped, "nominal_focal_px": camera.nominal_focal_px,
              "calibrated_focal_px": f, "width_offset_px": o, "class_correction": dict(new.class_correction),
              "mean_rel_error_before": before, "mean_rel_error_after": after}
    return new, report


def _distance(W: float, p: float, camera: Camera, name: str) -> float:
    """D = W f / (p s) for a box width p already corrected by the camera's width offset."""
    return W * camera.focal_px / p * camera.class_correction.get(name, 1.0)


def _errors(ms: list[Measurement], widths, camera: Camera) -> float:
    d = [_distance(widths[m.cls], m.width_px + camera.width_offset_px, camera, m.cls) for m in ms]
    return float(np.mean([abs(x - m.distance_m) / m.distance_m for x, m in zip(d, ms)]))
