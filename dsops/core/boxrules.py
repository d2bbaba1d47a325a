"""The box rules, once: when a box is degenerate, outside its image, clipped, or a repeat of an earlier box.

Ingest applies them to boxes as annotated, with a hair's tolerance at the border (a corner out by at most
``tol_x`` / ``tol_y`` pixels is clipped with a warning, further out is an error); validate applies them to a
manifest's boxes, which ingest already clipped, with no tolerance. Boxes are ``x1 y1 x2 y2`` in continuous pixel
coordinates of a ``width`` x ``height`` image (dsops/core/types.py). The codes are in dsops/core/codes.py.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class BoxCheck:
    drop: str | None                            # the code that drops the box; None: the box is kept
    xyxy: tuple                                 # its corners, clipped to the image when ``clipped``
    clipped: bool = False
    findings: list[tuple[str, str]] = field(default_factory=list)   # (code, message) to file, in order


def check_box(i: int, cls: int, xyxy, width: int, height: int, *, tol_x: float = 0.0, tol_y: float = 0.0,
              kept=(), label: str | None = None) -> BoxCheck:
    """Box number ``i`` (class id ``cls``, named ``label`` in messages) against its image and the boxes ``kept``
    before it (``(cls, xyxy)`` pairs, or objects with ``cls`` and ``xyxy``)."""
    x1, y1, x2, y2 = xyxy    # kept as given (ints stay ints: the manifest's bytes, and so its version, depend on it)
    if x2 <= x1 or y2 <= y1:
        return BoxCheck("box-degenerate", (x1, y1, x2, y2),
                        findings=[("box-degenerate", f"box {i} has width {x2 - x1:g} and height {y2 - y1:g} px")])
    out_x = max(0.0, -x1, x2 - width)
    out_y = max(0.0, -y1, y2 - height)
    found: list[tuple[str, str]] = []
    clipped = False
    if out_x > 0 or out_y > 0:
        if out_x > tol_x or out_y > tol_y:
            return BoxCheck("box-outside-image", (x1, y1, x2, y2), findings=[(
                "box-outside-image", f"box {i} ({x1:.1f}, {y1:.1f}, {x2:.1f}, {y2:.1f}) lies outside the "
                f"{width}x{height} image by {max(out_x, out_y):.3g} px (tolerance {tol_x:.1f}x{tol_y:.1f} px)")])
        x1, y1, x2, y2 = max(x1, 0.0), max(y1, 0.0), min(x2, float(width)), min(y2, float(height))
        found.append(("box-clipped", f"box {i} stuck out of the {width}x{height} image by "
                                     f"{max(out_x, out_y):.3g} px; clipped"))
        clipped = True
    box = (x1, y1, x2, y2)
    for k in kept:
        k_cls, k_xyxy = (k.cls, k.xyxy) if hasattr(k, "xyxy") else k
        if k_cls == cls and tuple(k_xyxy) == box:
            name = f" of class {label!r}" if label is not None else ""
            found.append(("box-duplicate", f"box {i} repeats an earlier box{name}; the copy is dropped"))
            return BoxCheck("box-duplicate", box, clipped, found)
    return BoxCheck(None, box, clipped, found)
