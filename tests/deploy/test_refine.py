"""Zoom refinement: crops sized and placed as documented, and finer boxes from a detector whose error is set by
its input resolution."""
from __future__ import annotations

import numpy as np
import pytest

from dsops.core.errors import UsageError
from dsops.deploy.refine import RefineConfig, crop_window, refine
from dsops.inference import Backend

FRAME = (1920, 1080)


class ThresholdBackend(Backend):
    """A detector limited by its input resolution, like a network: it thresholds the letterboxed input and reports
    the bounding box of the bright pixels in whole input pixels, through the shared letterbox and post-processing."""
    kind = "threshold"

    def __init__(self, side=640):
        self.names, self.imgsz = ["drone1"], (side, side)

    def mask(self, img_lb):
        """The input pixels that belong to the target."""
        return img_lb[..., 0] > 128

    def raw(self, img_lb):
        ys, xs = np.nonzero(self.mask(img_lb))
        if not len(xs):
            return np.zeros((1, 5, 0), np.float32)
        x1, x2, y1, y2 = xs.min(), xs.max() + 1.0, ys.min(), ys.max() + 1.0
        return np.array([[[(x1 + x2) / 2], [(y1 + y2) / 2], [x2 - x1], [y2 - y1], [0.9]]], np.float32)


def frame_with_box(x1, y1, x2, y2):
    """A dark frame with a bright box whose edges fall between pixels (area-weighted edge pixels)."""
    W, H = FRAME
    xs, ys = np.arange(W) + 0.5, np.arange(H) + 0.5
    cover_x = np.clip(np.minimum(xs + 0.5, x2) - np.maximum(xs - 0.5, x1), 0, 1)
    cover_y = np.clip(np.minimum(ys + 0.5, y2) - np.maximum(ys - 0.5, y1), 0, 1)
    v = 40 + 200 * cover_y[:, None] * cover_x[None, :]
    return np.repeat(v[..., None], 3, axis=2).astype(np.uint8)


def test_crop_window_sizes_and_keeps_inside_the_frame():
    cfg = RefineConfig(enabled=True, fill=0.3, max_zoom=2.0)
    # a 51 px box: 51 / 0.3 = 170 px, raised to 640 / 2 = 320 so the crop is upsampled at most 2x
    assert crop_window((1000, 500, 1051, 530), FRAME, 640, cfg) == (866, 355, 320)
    # near the corner the window shifts to stay inside
    x0, y0, side = crop_window((2, 3, 40, 30), FRAME, 640, cfg)
    assert (x0, y0, side) == (0, 0, 320)
    # 300 px wide: a 1000 px crop, 1.9x finer than the whole frame's letterbox
    assert crop_window((600, 300, 900, 400), FRAME, 640, cfg) == (250, 0, 1000)
    # 700 px wide: the crop stops at the frame height (1080) and the box would fill 65 % of it -> not refined
    assert crop_window((600, 300, 1300, 600), FRAME, 640, cfg) is None
    # a 640x640 stream reaches a 640 network unscaled: a 150 px box's 500 px crop is only 1.28x finer -> not refined
    assert crop_window((100, 100, 151, 130), (640, 640), 640, cfg) == (0, 0, 320)
    assert crop_window((100, 100, 250, 160), (640, 640), 640, cfg) is None
    with pytest.raises(UsageError):
        RefineConfig(fill=1.5)


def test_refined_boxes_are_finer_than_full_frame_boxes():
    backend = ThresholdBackend()
    cfg = RefineConfig(enabled=True)
    rng = np.random.default_rng(0)
    raw_err, ref_err, centre_err = [], [], []
    for _ in range(12):
        w = rng.uniform(30, 90)
        x1, y1 = rng.uniform(100, 1700), rng.uniform(100, 900)
        truth = np.array([x1, y1, x1 + w, y1 + 0.4 * w])
        rgb = frame_with_box(*truth)
        dets = backend.detect(rgb)
        assert len(dets) == 1
        out = refine(rgb, dets, backend, cfg)
        raw_err.append(abs((dets.xyxy[0, 2] - dets.xyxy[0, 0]) - w))
        ref_err.append(abs((out.xyxy[0, 2] - out.xyxy[0, 0]) - w))
        centre_err.append(np.abs((out.xyxy[0, :2] + out.xyxy[0, 2:]) / 2 - (truth[:2] + truth[2:]) / 2).max())
    # the full frame reaches the network 3x smaller, the crops 2x larger: a 6x finer grid
    assert np.mean(ref_err) < 0.35 * np.mean(raw_err), (np.mean(ref_err), np.mean(raw_err))
    assert np.mean(ref_err) < 1.0
    assert max(centre_err) < 1.0   # the crop offset is added back


def test_refine_off_or_unmatched_keeps_the_detections():
    backend = ThresholdBackend()
    rgb = frame_with_box(1000, 500, 1051, 530)
    dets = backend.detect(rgb)
    same = refine(rgb, dets, backend, RefineConfig(enabled=False))
    assert same is dets

    class Blind(ThresholdBackend):
        def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
            return super().detect(rgb, conf, iou, max_det) if rgb.shape[:2] == (1080, 1920) else \
                super().detect(np.zeros_like(rgb), conf, iou, max_det)

    kept = refine(rgb, dets, Blind(), RefineConfig(enabled=True))
    np.testing.assert_array_equal(kept.xyxy, dets.xyxy)


def test_detect_stream_with_refine_ranges_a_far_target_better():
    from dsops.optics.camera import PROFILES
    from dsops.deploy.detect import DetectConfig, Frame, detect_stream
    from dsops.deploy.metrics import mean_relative_error

    cam = PROFILES["synth"]                      # 1920x1080, f/s = 4138 px; drone1 is 0.62 m wide
    real = np.linspace(30.0, 50.0, 12)
    widths = 0.62 * cam.focal_px / real          # 86 -> 51 px
    x = 900.3 + 7.37 * np.arange(len(real))     # the box drifts across pixel phases
    frames = [Frame(i, i / 30, f"f{i}", frame_with_box(x[i], 500.7, x[i] + w, 500.7 + 0.4 * w))
              for i, w in enumerate(widths)]
    backend = ThresholdBackend()
    errors = {}
    for on in (False, True):
        cfg = DetectConfig(camera=cam, track=False, refine=RefineConfig(enabled=on))
        recs = list(detect_stream(iter(frames), backend, cfg))
        errors[on] = mean_relative_error(real, [r.objects[0].distance_m for r in recs])
    assert errors[True] < 0.5 * errors[False], errors


def test_tracked_target_lost_by_the_full_frame_is_found_on_its_predicted_crop():
    from dsops.optics.camera import PROFILES
    from dsops.deploy.detect import DetectConfig, Frame, detect_stream
    from dsops.deploy.tracker import TrackerConfig

    class SmallBlind(ThresholdBackend):
        """Misses anything under 20 input pixels wide, as a network misses targets below its smallest stride."""
        def raw(self, img_lb):
            out = super().raw(img_lb)
            return out if out.shape[2] and out[0, 2, 0] >= 20 else np.zeros((1, 5, 0), np.float32)

    widths = np.linspace(90.0, 40.0, 20)         # 30 -> 13 px in the 3x-shrunk full frame
    x = 800.0 + 4.0 * np.arange(len(widths))      # drifting right at 120 px/s
    frames = [Frame(i, i / 30, f"f{i}", frame_with_box(x[i], 500.0, x[i] + w, 500.0 + 0.4 * w))
              for i, w in enumerate(widths)]
    matched = {}
    for on in (False, True):
        cfg = DetectConfig(camera=PROFILES["synth"], tracker=TrackerConfig(n_init=1, max_misses=30),
                           refine=RefineConfig(enabled=on))
        recs = list(detect_stream(iter(frames), SmallBlind(), cfg))
        matched[on] = [any(o.matched for o in r.objects) for r in recs]
        if on:   # one track all along, and the late, small boxes are measured, not coasted
            assert {o.track_id for r in recs for o in r.objects} == {1}
            last = recs[-1].objects[0]
            # the filtered width lags a shrinking target a little (constant-size model)
            assert last.xyxy[2] - last.xyxy[0] == pytest.approx(widths[-1], rel=0.06)
    assert sum(matched[False]) <= 12   # the whole frame loses it below 60 px (frame 12 on)
    assert all(matched[True])
