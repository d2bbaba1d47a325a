"""deploy_eval on rendered flights: the scores against truth (an oracle detector), the report schema, the stage."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dsops.core.errors import UsageError
from dsops.core.schema import validate
from dsops.deploy.flights import FLIGHTS, FlightsConfig, evaluate_flights, flight_frames, plot_flights
from dsops.inference import Backend
from dsops.deploy.simulate import with_second_boxes
from dsops.inference import Detections

NAMES = ["drone1", "drone2", "drone3", "drone"]


class FlightOracle(Backend):
    """The flights' true boxes (in the order evaluate_flights renders them) with 3 % noise, ``drop`` missed drones
    and, with chance ``second``, a second box on part of a drone: a detector whose errors are known."""
    kind = "oracle"

    def __init__(self, cfg: FlightsConfig, drop=0.1, second=0.3, seed=0):
        self.names, self.imgsz = NAMES, (320, 320)
        self.truth = [[o.box.xyxy for o in objs] for seed in cfg.seeds for name in FLIGHTS
                      for _, objs in flight_frames(cfg, name, seed, draw=False)]
        self.rng, self.drop, self.second, self.i = np.random.default_rng(seed), drop, second, 0

    def detect(self, rgb, conf=0.25, iou=0.7, max_det=300):
        boxes = []
        for x1, y1, x2, y2 in self.truth[self.i]:
            if self.rng.random() < self.drop:
                continue
            w, h = x2 - x1, y2 - y1
            cx, cy = (x1 + x2) / 2 + self.rng.normal(0, 0.03 * w), (y1 + y2) / 2 + self.rng.normal(0, 0.03 * w)
            nw, nh = w * (1 + self.rng.normal(0, 0.03)), h * (1 + self.rng.normal(0, 0.03))
            boxes.append(np.array([cx - nw / 2, cy - nh / 2, cx + nw / 2, cy + nh / 2]))
        self.i += 1
        boxes = [b for group in with_second_boxes(self.rng, boxes, self.second) for b in group]
        if not boxes:
            return Detections.empty()
        return Detections(np.array(boxes, np.float32), np.full(len(boxes), 0.9, np.float32),
                          np.zeros(len(boxes), np.int64))


def test_flights_scored_against_truth(tmp_path):
    cfg = FlightsConfig(axial_m=(4.0, 24.0), axial_frames=45, crossing_frames=60, seeds=(0,))
    rep = evaluate_flights(FlightOracle(cfg), cfg, model="oracle")
    validate(rep, "deploy-eval")
    axial, cross = rep["flights"]
    assert (axial["frames"], axial["drones"], cross["frames"], cross["drones"]) == (45, 1, 60, 2)
    assert axial["distance_m"] == pytest.approx([4.0, 24.0]) and cross["distance_m"] == pytest.approx([8.0, 11.0])
    # one track per drone, no extra object for the part boxes, no switch where the drones cross
    assert (axial["tracks"], cross["tracks"], cross["id_switches"]) == (1, 2, 0)
    assert rep["overall"]["extra_per_true"] == 0
    # found: every frame the oracle saw the drone, less the 2 frames before a track is confirmed (10 % missed)
    for f in (axial, cross):
        assert 0.8 <= f["detection_rate"] <= 0.93
        assert f["found"] + f["coasting"] - f["hidden"] <= f["true_objects"]   # coasting ones unreported, unscored
    # 3 % box noise -> a few % range error; bands by true distance
    r = rep["overall"]["range"]
    assert r["mean_rel_error"] < 0.04 and r["n"] == axial["found"] + cross["found"]
    assert [(b["from_m"], b["to_m"]) for b in r["bands"]] == [(0, 5), (5, 10), (10, 20), (20, 50)]
    assert sum(b["n"] for b in r["bands"]) == r["n"]
    assert {g["metric"]: g["met"] for g in rep["goals"]} == {"detection_rate": False, "extra_per_true": True,
                                                            "id_switches": True, "range_mean_rel_error": True}
    plot_flights(rep, tmp_path / "flights.png")
    assert (tmp_path / "flights.png").stat().st_size > 10_000


def test_each_seed_flies_both_flights_and_the_goals_pool_them(tmp_path):
    """seeds: one pair of flights per seed, each of its own conditions; overall and per kind pooled over them."""
    cfg = FlightsConfig(axial_m=(6.0, 20.0), axial_frames=20, crossing_frames=30, seeds=(0, 3))
    rep = evaluate_flights(FlightOracle(cfg), cfg, model="oracle")
    validate(rep, "deploy-eval")
    assert [(f["name"], f["seed"]) for f in rep["flights"]] == [("axial", 0), ("crossing", 0), ("axial", 3),
                                                                ("crossing", 3)]
    # another seed is another scene: the crossing's drones fly on another image row
    rows = [next(flight_frames(cfg, "crossing", s, draw=False))[1][0].box.xyxy[1] for s in (0, 3)]
    assert abs(rows[0] - rows[1]) > 1
    o, cross = rep["overall"], rep["pooled"]["crossing"]
    assert (o["flights"], cross["flights"], rep["pooled"]["axial"]["flights"]) == (4, 2, 2)
    assert o["true_objects"] == sum(f["true_objects"] for f in rep["flights"]) == 2 * 20 + 2 * 2 * 30
    assert o["detection_rate"] == pytest.approx(sum(f["found"] for f in rep["flights"]) / o["true_objects"])
    assert cross["id_switches"] == sum(f["id_switches"] for f in rep["flights"] if f["name"] == "crossing")
    assert o["range"]["n"] == sum(f["range"]["n"] for f in rep["flights"])
    goal = {g["metric"]: g["value"] for g in rep["goals"]}
    assert goal["id_switches"] == cross["id_switches"] and goal["detection_rate"] == o["detection_rate"]
    assert goal["range_mean_rel_error"] == o["range"]["mean_rel_error"]
    plot_flights(rep, tmp_path / "flights.png")
    for bad in ((), (1, 1)):
        with pytest.raises(UsageError, match="seeds"):
            FlightsConfig(seeds=bad)


def test_refinement_settings_reach_the_detect_loop(monkeypatch):
    """refine / refine_fill / refine_max_zoom of the flights are the detect loop's RefineConfig, every frame, with
    the tracker's predictions to search."""
    import dsops.deploy.detect as detect
    from dsops.deploy.flights import run_flight

    seen = []

    def spy(rgb, dets, backend, cfg, conf, iou, predicted):
        seen.append((cfg, len(predicted)))
        return dets

    monkeypatch.setattr(detect, "refine", spy)
    cfg = FlightsConfig(axial_m=(6.0, 20.0), axial_frames=12, refine=True, refine_fill=0.15, refine_max_zoom=1.5)
    run_flight(FlightOracle(cfg, drop=0.0, second=0.0), cfg, "axial", 0)
    assert len(seen) == 12
    assert {(c.enabled, c.fill, c.max_zoom) for c, _ in seen} == {(True, 0.15, 1.5)}
    assert [n for _, n in seen][:4] == [0, 0, 0, 1]     # the track is confirmed after 3 frames (n_init)
    seen.clear()
    run_flight(FlightOracle(cfg, drop=0.0, second=0.0), FlightsConfig(axial_m=(6.0, 20.0), axial_frames=12), "axial",
               0)
    assert seen == []
    with pytest.raises(UsageError, match="fill"):
        FlightsConfig(refine=True, refine_fill=0.01)


def test_deploy_eval_stage_with_an_exported_model(tmp_path):
    """The stage on an export folder (an untrained ADG-YOLO at 128 px, a few frames): the plumbing, not accuracy."""
    from dsops.deploy.flights import GOALS
    from dsops.models import build_model, export_onnx
    from dsops.pipeline.context import StageContext
    from dsops.pipeline.registry import load_kind

    export = tmp_path / "export"
    export.mkdir()
    export_onnx(build_model("adg-yolo", nc=4).eval(), export / "model-int8.onnx", imgsz=128, head="decoded",
                names=NAMES)
    kind = load_kind("deploy_eval")
    params = {"axial_frames": 6, "crossing_frames": 6, "conf": 0.0}
    validate(params, kind.params_schema)

    outputs = {"report": tmp_path / "out" / "report.json", "plot": tmp_path / "out" / "flights.png"}
    outputs["report"].parent.mkdir()
    context = StageContext("deploy_eval", tmp_path, outputs, show_progress=False)
    summary = kind.run(params, {"model": export}, outputs, context=context)
    rep = json.loads(outputs["report"].read_text())
    validate(rep, "deploy-eval")
    assert rep["model"] == summary["model"] == "model-int8.onnx" and rep["backend"] == "onnx"
    # the default: both flights for each of three seeds
    assert [(f["name"], f["seed"], f["frames"]) for f in rep["flights"]] == [
        (name, seed, 6) for seed in (0, 1, 2) for name in ("axial", "crossing")]
    assert summary["flights"] == 6 and summary["goals"] == len(GOALS)
    assert outputs["plot"].is_file()
