"""Pinhole camera profiles: focal length (mm), pixel pitch (µm), resolution; optional OpenCV intrinsics/distortion.

A profile is the single description of a camera shared by synthetic rendering (which projects through it) and by
ranging (which inverts it): a target of physical width W (m) at depth D (m) is W * f / (D * s) pixels wide, with
f in mm and s in mm per pixel (µm * 1e-3). ``focal_px`` = f / s is the only product ranging needs; calibration
(``dsops range calibrate``) may replace it with a fitted value (``calibrated_focal_px``).

Built-in profiles:
- ``synth``: 1920 x 1080, 2.9 µm pitch (Sony IMX290/IMX462 class 1/2.8" sensor), 12 mm lens (the shortest of the
  lenses in the paper's Table 9). The ranging benchmark swaps the lens (12/16/25/35/50 mm) on this sensor.
- ``synth-vga``: 640 x 480, 2.9 µm, 4 mm: the default for synthetic training data; drones 0.15-0.62 m wide at
  1.4-85 m come out 10-150 px wide.
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from dsops.core.errors import UsageError


@dataclass(frozen=True)
class Camera:
    name: str = "synth-vga"
    focal_mm: float = 4.0
    pixel_um: float = 2.9
    width: int = 640
    height: int = 480
    # Optional OpenCV model (3x3 row-major K and distortion k1,k2,p1,p2[,k3...]); when given, box corners are
    # undistorted before measuring widths.
    K: tuple[tuple[float, ...], ...] | None = None
    dist: tuple[float, ...] | None = None
    # Set by `dsops range calibrate`: the fitted effective f/s in pixels (replaces focal_mm / pixel pitch).
    calibrated_focal_px: float | None = None
    class_correction: dict[str, float] = field(default_factory=dict)  # per-class multiplicative distance fix
    # Set by `dsops range calibrate --offset`: pixels added to every measured box width before ranging, for a
    # detector that draws boxes a constant few pixels too tight (> 0) or too loose (< 0) at this resolution.
    width_offset_px: float = 0.0

    def __post_init__(self):
        if self.focal_mm <= 0 or self.pixel_um <= 0 or self.width <= 0 or self.height <= 0:
            raise UsageError(f"camera {self.name!r}: focal_mm, pixel_um, width and height must be positive",
                             fix="check the camera profile values")

    @property
    def nominal_focal_px(self) -> float:
        """f / s in pixels from the lens and sensor data sheet values."""
        return self.focal_mm * 1000.0 / self.pixel_um

    @property
    def focal_px(self) -> float:
        return self.calibrated_focal_px if self.calibrated_focal_px else self.nominal_focal_px

    @property
    def principal_point(self) -> tuple[float, float]:
        """Continuous pixel coordinates of the optical axis (image centre unless K says otherwise)."""
        if self.K is not None:
            return float(self.K[0][2]) + 0.5, float(self.K[1][2]) + 0.5  # OpenCV's K is in pixel-centre coords
        return self.width / 2.0, self.height / 2.0

    def with_lens(self, focal_mm: float) -> "Camera":
        return replace(self, focal_mm=float(focal_mm), name=f"{self.name}-{focal_mm:g}mm", calibrated_focal_px=None,
                       width_offset_px=0.0)

    def with_size(self, width: int, height: int) -> "Camera":
        return replace(self, width=int(width), height=int(height))

    def scaled_to(self, width: int, height: int) -> "Camera":
        """The same camera delivering frames resized to width x height (e.g. a 1920x1080 sensor streamed at
        960x540): the pixel pitch, K and any calibrated focal length scale with the frame."""
        sx, sy = width / self.width, height / self.height
        if abs(sx - sy) > 0.01 * sx:
            raise UsageError(f"frames of {width}x{height} are not a uniform scaling of camera {self.name!r} "
                             f"({self.width}x{self.height})", fix="use a camera profile made for this resolution")
        K = None
        if self.K is not None:  # pixel-centre coordinates: c' = (c + 0.5) * s - 0.5
            (fx, _, cx), (_, fy, cy), _ = self.K
            K = ((fx * sx, 0.0, (cx + 0.5) * sx - 0.5), (0.0, fy * sy, (cy + 0.5) * sy - 0.5), (0.0, 0.0, 1.0))
        return replace(self, width=int(width), height=int(height), pixel_um=self.pixel_um / sx, K=K,
                       calibrated_focal_px=self.calibrated_focal_px * sx if self.calibrated_focal_px else None,
                       width_offset_px=self.width_offset_px * sx)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["K"] = [list(r) for r in self.K] if self.K is not None else None
        d["dist"] = list(self.dist) if self.dist is not None else None
        if not d["width_offset_px"]:
            del d["width_offset_px"]
        return {k: v for k, v in d.items() if v is not None and v != {}}

    @classmethod
    def from_dict(cls, d: dict) -> "Camera":
        d = dict(d)
        if d.get("K") is not None:
            d["K"] = tuple(tuple(float(v) for v in row) for row in d["K"])
        if d.get("dist") is not None:
            d["dist"] = tuple(float(v) for v in d["dist"])
        d["class_correction"] = dict(d.get("class_correction") or {})
        return cls(**d)


PROFILES: dict[str, Camera] = {
    "synth": Camera("synth", focal_mm=12.0, pixel_um=2.9, width=1920, height=1080),
    "synth-vga": Camera("synth-vga", focal_mm=4.0, pixel_um=2.9, width=640, height=480),
}


def get_camera(spec: "str | os.PathLike | dict | Camera") -> Camera:
    """A built-in profile name, a camera YAML file (schemas/camera.schema.json), a dict, or a Camera."""
    if isinstance(spec, Camera):
        return spec
    if isinstance(spec, dict):
        from dsops.core.schema import validate

        validate(spec, "camera")
        return Camera.from_dict(spec)
    if str(spec) in PROFILES:
        return PROFILES[str(spec)]
    path = Path(spec)
    if not path.is_file():
        raise UsageError(f"unknown camera {str(spec)!r}",
                         fix=f"use a built-in profile ({', '.join(PROFILES)}) or the path of a camera YAML file")
    from dsops.core.schema import load_config

    return Camera.from_dict(load_config(path, "camera"))


def save_camera(camera: Camera, path: str | os.PathLike) -> None:
    import yaml

    from dsops.core.io import atomic_write_text

    atomic_write_text(path, yaml.safe_dump(camera.to_dict(), sort_keys=False))
