"""The class table: physical widths used by synthetic rendering and by monocular ranging (one place for both).

``width_m`` is the span the camera sees across the box's width in the reference pose (level, nose away from the
camera): the outer extent from rotor tip to rotor tip. Ranging uses D = W * f / (p * s) with this W.

Sources:
- drone1 "DJI 3TD" (DJI Matrice 3TD): 0.62 m, the value the ADG-YOLO paper (Drones 2025, 9, 707) uses.
- drone2 DJI NEO: 0.15 m, the paper's value (DJI lists 130 x 157 x 48.5 mm, L x W x H).
- drone3 DWI-S811: ASSUMED 0.32 m. No specification for this consumer folding quadcopter was found offline; 0.32 m
  is a typical unfolded rotor-tip span for its size class. Override it per class (``--width drone3=0.30`` or a
  ranging config) once the real figure is measured.
- drone (generic multirotor): no known width, so no distance is reported for it (synthetic renders vary its span
  between 0.30 and 1.00 m and record the true value per object).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ClassInfo:
    name: str
    width_m: float | None     # None: unknown, ranging reports no distance and says why
    source: str


CLASS_TABLE: tuple[ClassInfo, ...] = (
    ClassInfo("drone1", 0.62, "DJI Matrice 3TD span, as in the ADG-YOLO paper"),
    ClassInfo("drone2", 0.15, "DJI NEO width, as in the ADG-YOLO paper"),
    ClassInfo("drone3", 0.32, "DWI-S811: ASSUMED (no specification found); override when measured"),
    ClassInfo("drone", None, "generic multirotor: width varies, no distance"),
)

CLASSES: tuple[str, ...] = tuple(c.name for c in CLASS_TABLE)
CLASS_WIDTHS: dict[str, float | None] = {c.name: c.width_m for c in CLASS_TABLE}

# Span range (m) of the generic multirotor in synthetic renders.
GENERIC_WIDTH_RANGE = (0.30, 1.00)
