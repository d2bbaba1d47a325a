"""Every stage of the quickstart pipeline, end to end, through `dsops run`: synth -> ingest -> validate -> split ->
curate -> train -> evaluate -> export (ONNX FP32, ORT INT8, RKNN INT8), with the INT8 gate on -> deploy_eval (the INT8
model flown past rendered drones).

The real pipelines/quickstart.yaml, shrunk so that it runs in a few minutes on 2 CPU cores: 160 frames of one drone
type at 320x240, ADG-YOLO at 160 px for 40 epochs (AdamW, no mosaic). The model it trains is weak but real, and the
gate judges its INT8 copies at the default limit (1 mAP50 point, failing only a loss whose bootstrap interval
excludes zero) with the default recipe."""
from __future__ import annotations

import json

import pytest
import yaml

from .pipeline_toys import HERE
from dsops.cli import main
from dsops.core.schema import validate

pytestmark = pytest.mark.slow

QUICKSTART = HERE.parents[1] / "pipelines" / "quickstart.yaml"
STAGES = ["synth", "ingest", "validate", "split", "curate", "train", "evaluate", "export", "deploy_eval"]


def small_quickstart(tmp_path, rknn_python):
    doc = yaml.safe_load(QUICKSTART.read_text())
    st = doc["stages"]
    assert list(st) == STAGES, "the quickstart's stages changed: update this test"
    st["synth"]["params"].update(num_images=160, image_size=[320, 240], classes=["drone1"], width_px=[24, 110],
                                 max_objects=2)
    st["ingest"]["params"]["class_map"] = {"classes": ["drone1"]}
    st["split"]["params"]["subsets"] = {"custom": {"test": 0.5, "val": 0.3}}   # 56 train, 24 val, 80 test
    st["train"]["params"].update(imgsz=160, epochs=40, batch=8, nbs=8, optimizer="AdamW", lr0=0.002, mosaic=0.0,
                                 close_mosaic=0, warmup_epochs=1, val_interval=1000, workers=0, plots=False)
    st["export"]["params"].update(imgsz=160, rknn={"python": str(rknn_python)})
    assert st["export"]["params"]["max_map50_drop"] == 1.0  # the quickstart's real gate, not a relaxed one
    st["deploy_eval"]["params"].update(axial_frames=20, crossing_frames=20, seeds=[0])
    path = tmp_path / "pipelines" / "quickstart.yaml"
    path.parent.mkdir()
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def test_every_stage_runs_and_the_int8_models_pass_the_real_gate(tmp_path, rknn_py, capsys):
    path = small_quickstart(tmp_path, rknn_py)
    work = tmp_path / "work"
    code = main(["run", str(path), "--workdir", str(work), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert [s["name"] for s in doc["stages"]] == STAGES
    assert code == 0, [(s["name"], s.get("error")) for s in doc["stages"] if s["status"] != "ran"]
    assert {s["status"] for s in doc["stages"]} == {"ran"}

    report = json.loads((work / "evaluate" / "report.json").read_text())
    assert report["mAP50"] > 0.5, "the short schedule no longer trains a usable model"

    exp = json.loads((work / "export" / "export.json").read_text())
    assert exp["gate"]["passed"] and exp["gate"]["rule"].startswith("an INT8 model fails")
    rows = {r["backend"].split()[0] + " " + r["backend"].split()[1]: r for r in exp["results"]}
    assert set(rows) == {"ONNX FP32", "ONNX INT8", "RKNN INT8"}
    for name in ("ONNX INT8", "RKNN INT8"):
        r = rows[name]
        low, high = r["d_mAP50_ci"]
        assert low <= r["d_mAP50"] <= high and high - low < 20
        assert -r["d_mAP50"] <= 1.0 or high >= 0, r
    assert exp["quantization"]["onnxruntime"]["float_part"]["convs"] == 6
    assert exp["quantization"]["rknn"]["keep_float"] == "head"
    card = (work / "export" / "MODEL_CARD.md").read_text()
    assert "95 % interval" in card and "Kept in float16" in card

    flights = json.loads((work / "deploy_eval" / "report.json").read_text())
    validate(flights, "deploy-eval")
    assert [f["frames"] for f in flights["flights"]] == [20, 20] and flights["model"] == "model-int8.onnx"
    assert (work / "deploy_eval" / "flights.png").stat().st_size > 0

    code = main(["run", str(path), "--workdir", str(work), "--json"])
    again = json.loads(capsys.readouterr().out)
    assert code == 0 and {s["status"] for s in again["stages"]} == {"skipped"}
