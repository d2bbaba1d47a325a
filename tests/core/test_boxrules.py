"""The box rules ingest and validate share (dsops.core.boxrules): degenerate, outside, clipped within the
tolerance, repeated; corners keep their type (the manifest's version depends on the bytes written)."""
from __future__ import annotations

from dsops.core.boxrules import check_box
from dsops.core.types import Box


def test_degenerate_and_outside_drop_the_box():
    assert check_box(0, 0, (10, 10, 10, 20), 100, 50).drop == "box-degenerate"
    c = check_box(1, 0, (90, 10, 104, 20), 100, 50, tol_x=2.0, tol_y=2.0)
    assert c.drop == "box-outside-image" and [code for code, _ in c.findings] == ["box-outside-image"]
    assert "by 4 px (tolerance 2.0x2.0 px)" in c.findings[0][1]


def test_a_hair_outside_is_clipped_with_a_warning_and_no_tolerance_means_outside():
    c = check_box(0, 0, (-0.5, 10, 100.5, 20), 100, 50, tol_x=1.0, tol_y=1.0)
    assert c.drop is None and c.clipped and c.xyxy == (0.0, 10, 100.0, 20)
    assert [code for code, _ in c.findings] == ["box-clipped"]
    assert check_box(0, 0, (-0.5, 10, 100.5, 20), 100, 50).drop == "box-outside-image"   # validate's rule


def test_a_repeat_of_a_kept_box_is_dropped_after_clipping():
    kept = [Box(0, 0.0, 10, 100.0, 20)]
    c = check_box(1, 0, (-0.5, 10, 100.5, 20), 100, 50, tol_x=1.0, tol_y=1.0, kept=kept, label="drone1")
    assert c.drop == "box-duplicate" and [code for code, _ in c.findings] == ["box-clipped", "box-duplicate"]
    assert "of class 'drone1'" in c.findings[1][1]
    assert check_box(1, 1, (-0.5, 10, 100.5, 20), 100, 50, tol_x=1.0, tol_y=1.0, kept=kept).drop is None


def test_corners_inside_are_returned_as_given():
    c = check_box(0, 0, (1, 2, 30, 40), 100, 50)
    assert c == check_box(0, 0, (1, 2, 30, 40), 100, 50) and c.xyxy == (1, 2, 30, 40) and not c.findings
    assert all(type(v) is int for v in c.xyxy)
