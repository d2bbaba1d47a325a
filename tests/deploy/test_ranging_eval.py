"""The ranging evaluation (dsops/deploy/ranging_eval.py; benchmarks/ranging.py, the range_eval stage) at small
scale: the mechanism behind the README's ranging table, the report, the stage."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from dsops.core.schema import validate
from dsops.deploy.metrics import range_error_stats
from dsops.deploy.ranging_eval import FLIGHTS, Flight, RangingConfig, evaluate_ranging, plot_ranging, table_lines
from dsops.inference.letterbox import PAD_VALUE

from .test_refine import ThresholdBackend

# drone1 (0.62 m) behind the 12 mm lens from 30 to 50 m: 86 -> 51 px in the 1920x1080 frame, 29 -> 17 px after the
# 3x letterbox at 640 (the far end of the README's 2-50 m flights). Seed 5 renders it on a clear sky.
FAR = Flight("2-50 m", "drone1", 12.0, 30.0, 50.0, 5.0, 5)


class ContrastBackend(ThresholdBackend):
    """A detector whose box error is set by its input resolution, as a network's is, on rendered frames: it marks
    the input pixels that differ from the local background (a 101 px median of the picture, letterbox padding
    excluded) by more than ``threshold`` grey levels (summed over RGB) and reports their bounding box in whole
    input pixels, through the shared letterbox and post-processing. It needs a smooth background (sky)."""
    kind = "contrast"

    def __init__(self, side=640, threshold=30.0):
        super().__init__(side)
        self.threshold = threshold

    def mask(self, img_lb):
        rows = np.flatnonzero(~np.all(img_lb == PAD_VALUE, axis=(1, 2)))
        cols = np.flatnonzero(~np.all(img_lb == PAD_VALUE, axis=(0, 2)))
        out = np.zeros(img_lb.shape[:2], bool)
        pic = np.ascontiguousarray(img_lb[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1])
        diff = np.abs(pic.astype(np.float32) - cv2.medianBlur(pic, 101)).sum(axis=2)
        out[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1] = diff > self.threshold
        return out


def test_refinement_ranges_a_rendered_far_approach_better_than_whole_frame_boxes():
    """The README's claim in small: on rendered frames, boxes re-detected on a zoomed crop (zoom-*) range a far
    drone better than the same detector's whole-frame boxes (model-*), raw and through the EKF, because the whole
    frame reaches the detector 3x smaller (1 input px = 3 frame px = 3.5-6 % of the width here) and the crop 2x
    larger.

    The detector is a resolution-limited stand-in, not a small trained model: a model trained in a test's minute
    on 2 CPU cores does not find 17-29 px drones reliably, and its box noise would swamp the 2-4 % effect being
    measured (the README's detector trains 88 min). The stand-in keeps what the mechanism depends on (whole input
    pixels through the real letterbox, post-processing, refinement crops, tracker and ranger) and nothing else.
    """
    cfg = RangingConfig(flights=(FAR,), fps=6.0, refine=True)    # 25 frames, 0.8 m apart
    report = evaluate_ranging(cfg, ContrastBackend(), model="contrast")
    validate(report, "range-eval")
    row, = report["rows"]
    assert row["background"] == "sky", "the stand-in needs a plain sky: pick a FAR seed that renders one"
    assert (row["frames"], row["d0"], row["d1"]) == (25, 30.0, 50.0)
    assert row["model-hits"] == row["zoom-hits"] == row["frames"]      # same frames ranged by both
    assert row["truth"] < 1e-9                                         # the pinhole chain is exact
    # whole-frame boxes: a few % (their edges are quantized to 3 frame px); refined ones: under 1 %
    assert 0.01 < row["model-raw"] < 0.06 and row["zoom-raw"] < 0.01, row
    assert row["zoom-raw"] < 0.5 * row["model-raw"], (row["zoom-raw"], row["model-raw"])
    assert row["zoom-ekf-sv"] < 0.6 * row["model-ekf-sv"], (row["zoom-ekf-sv"], row["model-ekf-sv"])
    # per distance band too, and the RMS box-width error with it. The whole frame's error here is quantization:
    # no mean bias, but alike in neighbouring frames, so the EKF removes little of it (measured 2026-12-17: model-raw
    # 2.19 %, model-ekf-sv 1.98 %; zoom-raw 0.71 %, zoom-ekf-sv 0.67 %; RMS width error 2.60 % -> 0.85 %)
    bands = {m: {(b["from_m"], b["to_m"]): b["mean_rel_error"] for b in report["bands"][m]}
             for m in ("model-raw", "zoom-raw")}
    assert list(bands["zoom-raw"]) == [(20.0, 50.0)] and bands["zoom-raw"].keys() == bands["model-raw"].keys()
    bias, = report["width_bias"]
    assert bias["zoom"]["rms_rel"] < 0.5 * bias["model"]["rms_rel"], bias
    assert report["summary"]["2-50 m"]["zoom-raw"] == row["zoom-raw"]
    lines = table_lines(report)
    assert lines[1].split()[:4] == ["range", "lens", "covered", "truth"] and "zoom-ekf-sv" in lines[1]
    assert lines[2].startswith("2-50 m     12mm 30.00-50") and lines[2].rstrip().endswith("2.40%")


def test_without_a_model_only_the_truth_and_simulated_columns():
    cfg = RangingConfig(flights=(FLIGHTS[0],), speed_scale=10.0)
    report = evaluate_ranging(cfg)
    validate(report, "range-eval")
    assert report["columns"] == ["truth", "labelimg", "yaw", "sim-raw", "sim-ekf", "sim-ekf-sv"]
    row, = report["rows"]
    assert row["truth"] < 1e-9 and 0 < row["labelimg"] < row["yaw"]
    assert report["paper"] == {"0.5-5 m": 0.0418} and report["backend"] is None
    assert json.loads(json.dumps(report, allow_nan=False)) == report    # strict JSON


def test_a_class_the_model_lacks_and_a_failed_calibration_are_notes_not_numbers():
    class Drone2Only(ContrastBackend):
        def __init__(self):
            super().__init__()
            self.names = ["drone2"]

    class Blind(ContrastBackend):
        def mask(self, img_lb):
            return np.zeros(img_lb.shape[:2], bool)

    cfg = RangingConfig(flights=(FAR,), fps=1.0, refine=True, calibrate=2)
    lacking = evaluate_ranging(cfg, Drone2Only())
    assert lacking["rows"][0]["model-raw"] is None and "no class 'drone1'" in lacking["notes"][0]
    blind = evaluate_ranging(cfg, Blind())
    validate(blind, "range-eval")
    assert blind["rows"][0]["model-hits"] == 0 and blind["summary"]["2-50 m"]["zoom-cal"] is None
    assert [n.split(" at ")[0] for n in blind["notes"]] == ["no model-cal", "no model-calo", "no zoom-cal",
                                                           "no zoom-calo"]
    assert any("nan%" in line for line in table_lines(blind))


def test_config_refuses_what_cannot_be_flown():
    from dsops.core.errors import UsageError

    with pytest.raises(UsageError, match="has no known width"):
        Flight("x", "drone", 12.0, 1.0, 5.0, 1.0, 0)
    with pytest.raises(UsageError, match="0 < d0 < d1"):
        RangingConfig.from_dict({"flights": [{**FAR.__dict__, "d0": 60.0}]})
    with pytest.raises(UsageError, match="calibrate"):
        RangingConfig(calibrate=1)
    assert RangingConfig.from_dict(RangingConfig().to_dict()) == RangingConfig()


def test_range_error_stats_bands_include_the_top_edge():
    pairs = [(0.5, 0.1), (1.0, 0.2), (4.9, 0.3), (5.0, 0.5)]
    out = range_error_stats(pairs, [0.0, 1.0, 5.0])
    assert out["n"] == 4 and out["mean_rel_error"] == pytest.approx(0.275)
    assert [(b["from_m"], b["to_m"], b["n"]) for b in out["bands"]] == [(0.0, 1.0, 1), (1.0, 5.0, 3)]
    assert range_error_stats([], [0.0, 1.0]) == {"n": 0, "mean_rel_error": None, "p95_rel_error": None, "bands": []}


def test_range_eval_stage_with_a_model_file(tmp_path):
    """The stage on an untrained ADG-YOLO exported to ONNX at 128 px, one flight at 1 fps: the plumbing (load,
    report, table, plot, summary), not accuracy."""
    from dsops.models import build_model, export_onnx
    from dsops.pipeline.context import StageContext
    from dsops.pipeline.registry import load_kind

    model = tmp_path / "m.onnx"
    export_onnx(build_model("adg-yolo", nc=4).eval(), model, imgsz=128, head="decoded",
                names=["drone1", "drone2", "drone3", "drone"])
    kind = load_kind("range_eval")
    params = {"flights": [dict(FAR.__dict__)], "fps": 1.0, "refine": True, "calibrate": 2}
    validate(params, kind.params_schema)
    kind.check(params, {"model": model})
    outputs = {"report": tmp_path / "out" / "report.json", "plot": tmp_path / "out" / "ranging.png",
               "table": tmp_path / "out" / "table.txt"}
    outputs["report"].parent.mkdir()
    context = StageContext("range_eval", tmp_path, outputs, show_progress=False)
    summary = kind.run(params, {"model": model}, outputs, context=context)
    report = json.loads(outputs["report"].read_text())
    validate(report, "range-eval")
    assert report["backend"] == "onnx" and report["model"] == "m.onnx" and report["rows"][0]["frames"] == 5
    assert outputs["table"].read_text().splitlines() == table_lines(report)
    assert outputs["plot"].stat().st_size > 10_000
    assert summary["frames"] == 5 and set(summary["mean_rel_error"]["2-50 m"]) >= {"model-raw", "zoom-ekf-sv"}
    json.dumps(summary, allow_nan=False)


def test_plot_with_refined_and_calibrated_columns(tmp_path):
    cfg = RangingConfig(flights=(FAR,), fps=2.0, refine=True, calibrate=3)
    report = evaluate_ranging(cfg, ContrastBackend())
    plot_ranging(report, tmp_path / "r.png")
    assert (tmp_path / "r.png").stat().st_size > 10_000
