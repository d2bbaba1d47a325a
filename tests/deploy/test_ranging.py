"""Similar-triangle ranging on exact synthetic boxes, unknown widths, undistortion and calibration."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dsops.core.errors import DataError
from dsops.optics.camera import PROFILES, get_camera, save_camera
from dsops.deploy.ranging import Measurement, Ranger, calibrate
from dsops.synth import Pose
from dsops.synth.drones import fixed_model
from dsops.synth.render import project

CAM = PROFILES["synth"]
NAMES = ["drone1", "drone2", "drone3", "drone"]


@pytest.mark.parametrize("focal", [12, 16, 25, 35, 50])
def test_true_boxes_give_exact_distance(focal):
    cam = CAM.with_lens(focal)
    r = Ranger(cam, NAMES)
    for cls, d in (("drone1", 30.0), ("drone2", 3.0), ("drone3", 12.5)):
        box = project(fixed_model(cls), Pose(0, 0, 15), cam, (0.0, 0.0, d)).box
        res = r.measure(box, NAMES.index(cls))
        assert res.distance_m == pytest.approx(d, rel=1e-9) and res.reason is None


def test_no_distance_without_a_width_and_says_why():
    r = Ranger(CAM, NAMES)
    res = r.measure([10, 10, 50, 30], 3)
    assert res.distance_m is None and "no known physical width" in res.reason and "--width drone=" in res.reason
    assert "not in the width table" in r.measure([10, 10, 50, 30], 7).reason
    # an override gives the generic class a width
    assert Ranger(CAM, NAMES, {"drone": 0.5}).measure([0, 0, 40, 20], 3).distance_m == pytest.approx(
        0.5 * CAM.focal_px / 40)


def test_undistortion_recovers_the_pinhole_width():
    import cv2

    wide = CAM.with_lens(4.0)
    f = wide.focal_px
    K = ((f, 0, 959.5), (0, f, 539.5), (0, 0, 1))
    dist = (-0.25, 0.08, 0.0, 0.0, 0.0)
    cam = replace(wide, K=K, dist=dist)
    # an ideal box at the edge of the view, distorted through the lens model
    ideal = np.array([1500.0, 700.0, 1700.0, 780.0])
    cx, cy = (ideal[0] + ideal[2]) / 2, (ideal[1] + ideal[3]) / 2
    corners = np.array([[ideal[0], cy], [ideal[2], cy], [cx, ideal[1]], [cx, ideal[3]]])  # edge midpoints
    norm = (corners - 0.5 - [959.5, 539.5]) / f
    obj = np.concatenate([norm, np.ones((4, 1))], 1)
    img, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), np.asarray(K, float), np.asarray(dist))
    img = img.reshape(-1, 2) + 0.5
    distorted = [img[0, 0], img[2, 1], img[1, 0], img[3, 1]]
    r = Ranger(cam, NAMES)
    assert abs((distorted[2] - distorted[0]) - 200) > 5  # the lens really changes the width
    assert r.width_px(distorted) == pytest.approx(200, rel=0.002)  # cv2 undistorts iteratively


def test_calibration_recovers_a_wrong_focal_length(tmp_path):
    wrong = CAM.with_lens(14.0)        # the data sheet says 14 mm, the lens is really 12 mm
    true_f = CAM.focal_px
    rng = np.random.default_rng(0)
    ms = []
    for d in (3.0, 5.0, 8.0, 12.0, 20.0):
        p = 0.62 * true_f / d * (1 + rng.normal(0, 0.005))
        ms.append(Measurement("drone1", p, d))
    ms.append(Measurement("drone", 50.0, 10.0))  # unknown width: skipped
    cam, rep = calibrate(ms, wrong)
    assert cam.calibrated_focal_px == pytest.approx(true_f, rel=0.01)
    assert rep["mean_rel_error_before"] > 0.1 and rep["mean_rel_error_after"] < 0.01 and rep["skipped"] == 1
    path = tmp_path / "cam.yaml"
    save_camera(cam, path)
    assert get_camera(path).focal_px == pytest.approx(cam.calibrated_focal_px)
    with pytest.raises(DataError, match="at least 2"):
        calibrate(ms[-2:], wrong)


def test_calibration_with_offset_recovers_boxes_drawn_too_tight(tmp_path):
    true_f = CAM.focal_px
    wrong = CAM.with_lens(13.0)
    # a detector whose boxes are 3 px too narrow at every size: f/s alone cannot absorb it over 5-50 m
    ms = [Measurement("drone1", 0.62 * true_f / d - 3.0, d) for d in (5.0, 10.0, 20.0, 35.0, 50.0)]
    plain, rep_plain = calibrate(ms, wrong)
    cam, rep = calibrate(ms, wrong, offset=True)
    assert cam.calibrated_focal_px == pytest.approx(true_f, rel=1e-9)
    assert cam.width_offset_px == pytest.approx(3.0, abs=1e-9) == rep["width_offset_px"]
    assert rep["mean_rel_error_after"] < 1e-9 and rep_plain["mean_rel_error_after"] > 0.015
    # the ranger applies it; a resized stream scales it; it survives the profile file
    assert Ranger(cam, NAMES).measure([0, 0, 0.62 * true_f / 40.0 - 3.0, 10], 0).distance_m == pytest.approx(40.0)
    assert cam.scaled_to(960, 540).width_offset_px == pytest.approx(1.5)
    path = tmp_path / "cam.yaml"
    save_camera(cam, path)
    assert get_camera(path).width_offset_px == pytest.approx(3.0)
    assert "width_offset_px" not in plain.to_dict()   # files of profiles without one do not change
    with pytest.raises(DataError, match="near and far"):
        calibrate(ms[-2:] + [Measurement("drone1", 0.62 * true_f / 45.0, 45.0)], wrong, offset=True)


def test_per_class_correction():
    f = CAM.focal_px
    # drone2's true width is 0.16 m, not the table's 0.15 m: a per-class correction absorbs it
    ms = [Measurement("drone1", 0.62 * f / d, d) for d in (4.0, 9.0)] + \
         [Measurement("drone2", 0.16 * f / d, d) for d in (1.0, 2.0)]
    cam, rep = calibrate(ms, CAM, per_class=True)
    assert rep["mean_rel_error_after"] < 1e-9
    assert cam.class_correction["drone2"] / cam.class_correction["drone1"] == pytest.approx(16 / 15)


def test_camera_scaled_to_a_resized_stream():
    cam = replace(CAM, K=((CAM.focal_px, 0, 959.5), (0, CAM.focal_px, 539.5), (0, 0, 1)), calibrated_focal_px=4000.0)
    half = cam.scaled_to(960, 540)
    assert half.focal_px == pytest.approx(2000.0) and half.nominal_focal_px == pytest.approx(CAM.nominal_focal_px / 2)
    assert half.principal_point == pytest.approx((480.0, 270.0))
    # the same drone measured on the resized frame gets the same distance
    assert Ranger(half, NAMES).measure([0, 0, 50, 10], 0).distance_m == pytest.approx(
        Ranger(cam, NAMES).measure([0, 0, 100, 20], 0).distance_m)
    from dsops.core.errors import UsageError
    with pytest.raises(UsageError, match="uniform scaling"):
        cam.scaled_to(960, 720)
