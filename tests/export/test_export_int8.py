"""End to end on a trained tiny model: `dsops export int8` writes FP32 ONNX, ORT INT8 and RKNN INT8, the RKNN
simulator agrees with FP32 per output, and the calibration list is 20 validation images reproducible from the seed."""
import json

import numpy as np
import pytest

from dsops.cli import main
from dsops.core.io import sha256_file
from dsops.core.manifest import Manifest
from dsops.core.schema import validate
from dsops.core.types import Source
from dsops.export import calibration
from dsops.export.config import CalibConfig

pytestmark = pytest.mark.slow


def test_all_three_models_are_written_and_described(exported):
    rc, out, _, _ = exported
    assert rc == 0
    doc = json.loads((out / "export.json").read_text())
    validate(doc, "export-manifest")
    for key, name in (("fp32_onnx", "model-fp32.onnx"), ("ort_int8", "model-int8.onnx"),
                      ("rknn", "model-rk3588-int8.rknn")):
        assert doc["artefacts"][key]["path"] == name and (out / name).stat().st_size == doc["artefacts"][key]["bytes"]
    assert [r["backend"].split()[0:2] for r in doc["results"]] == [["ONNX", "FP32"], ["ONNX", "INT8"],
                                                                    ["RKNN", "INT8"]]
    assert doc["config"]["imgsz"] == 160 and doc["evaluation"]["split"] == "test"  # the run's size: 160 px
    assert doc["quantization"]["rknn"]["target_platform"] == "rk3588"
    assert doc["quantization"]["rknn"]["mean_values"] == [[0, 0, 0]]
    assert doc["quantization"]["rknn"]["std_values"] == [[255, 255, 255]]
    assert doc["toolkits"]["rknn_env"]["numpy"].startswith("1.26")
    card = (out / "MODEL_CARD.md").read_text()
    assert doc["artefacts"]["rknn"]["sha256"] in card and doc["calibration"]["images"][0]["sha256"] in card


def test_simulator_cosine_per_output_is_at_least_099(exported):
    _, out, _, _ = exported
    doc = json.loads((out / "export.json").read_text())
    cos = doc["cosine"]["rknn"]
    assert len(cos) == 9
    # the check is not vacuous: every box output and the stride-8 score maps carry signal on these images (this
    # briefly trained model puts every detection on stride 8; its coarser score maps stay below 1/255: silent)
    live = {k for k, v in cos.items() if not v["silent"]}
    assert live >= {"box_s8", "box_s16", "box_s32", "cls_s8", "score_sum_s8"}, cos
    low = {k: v for k, v in cos.items() if k in live and v["cosine"] < 0.99}
    assert not low, f"RKNN simulator vs ORT FP32 below 0.99: {low}"
    assert all(v["cosine"] >= 0.99 for v in doc["cosine"]["onnxruntime"].values() if not v["silent"])
    assert set(doc["evaluation"]["cosine_images"]).isdisjoint(c["key"] for c in doc["calibration"]["images"])


def test_calibration_list_is_20_validation_images_reproducible_from_the_seed(exported):
    _, out, manifest_path, imgsz = exported
    doc = json.loads((out / "export.json").read_text())
    cal = doc["calibration"]
    assert cal["count"] == 20 and len(cal["images"]) == 20 and cal["seed"] == 7 and cal["split"] == "val"
    m = Manifest.read(manifest_path)
    val = {s.key: s for s in m.select(split="val")}
    assert all(c["key"] in val and val[c["key"]].sha256 == c["sha256"] for c in cal["images"])
    redraw = calibration.select(m, CalibConfig(seed=7), imgsz=imgsz)
    assert [s.key for s in redraw] == [c["key"] for c in cal["images"]]


def test_the_gate_and_interval_are_in_the_table_the_json_and_the_card(exported):
    rc, out, _, _ = exported
    doc = json.loads((out / "export.json").read_text())
    assert doc["gate"]["passed"] and doc["gate"]["max_map50_drop"] == 1.0 and "interval" in doc["gate"]["rule"]
    for r in doc["results"][1:]:
        low, high = r["d_mAP50_ci"]
        assert low <= r["d_mAP50"] <= high
    card = (out / "MODEL_CARD.md").read_text()
    assert "| 95 % interval |" in card and "Rule: an INT8 model fails" in card
    assert "Kept in float32" in card and "Kept in float16" in card


def test_a_calibration_that_crushes_the_scores_fails_the_gate(trained_run, rknn_py, tmp_path):
    """Calibrated on frames of the letterbox's own gray (114) with the head quantized too (--*-keep-float none),
    every activation's range is that of a constant map, with no edge anywhere (black frames still have one, at the
    letterbox border): real images clip in every layer and the scores collapse. The gate must fail the export.

    Measured on this fixture (2-core AMD EPYC, 2026-12-24): ORT INT8 lost 91 of 91 mAP50 points, RKNN INT8 56.
    Black frames, used before, crushed ORT by 38 points on one trained fixture and by 5 (inside the interval: the
    gate passed) on the next, once a change of gradient layout moved training's rounding: too close to call."""
    import cv2

    run, manifest_path, imgsz = trained_run
    m = Manifest.read(manifest_path)
    gray = tmp_path / "gray"
    gray.mkdir()
    samples = []
    for i, s in enumerate(m.samples):
        if s.split != "val":
            samples.append(s)
            continue
        name = f"gray_{i:03d}.png"
        cv2.imwrite(str(gray / name), np.full((s.height, s.width, 3), 114, np.uint8))
        samples.append(s.replace(image=name, source="gray", sha256=sha256_file(gray / name), annotation=None))
    crushed = tmp_path / "crushed.jsonl"
    Manifest(m.name, m.classes, [*m.sources, Source("gray", str(gray), "yolo")], samples).write(crushed)
    out = tmp_path / "exp"
    rc = main(["export", "int8", str(run), "--manifest", str(crushed), "-o", str(out), "--imgsz", str(imgsz),
               "--rknn-python", str(rknn_py), "--ort-keep-float", "none", "--rknn-keep-float", "none"])
    doc = json.loads((out / "export.json").read_text())
    assert rc == 1 and not doc["gate"]["passed"], doc["results"]
    assert any(f.startswith("ONNX INT8") for f in doc["gate"]["failures"])
    assert all(f.startswith(("ONNX INT8", "RKNN INT8")) for f in doc["gate"]["failures"])
    ort = next(r for r in doc["results"] if r["backend"].startswith("ONNX INT8"))
    assert ort["d_mAP50"] < -10 and ort["d_mAP50_ci"][1] < 0


def test_a_train_val_layout_exports_and_evaluates_on_val_without_its_calibration_images(trained_run, tmp_path,
                                                                                        capsys):
    """Ultralytics-style train/ + val/ folders have no test split: the export says so and judges the models on
    the val images it did not calibrate on."""
    run, manifest, _ = trained_run
    m = Manifest.read(manifest)
    no_test = tmp_path / "train-val.jsonl"
    m.with_samples([s.replace(split="train") if s.split == "test" else s for s in m.samples]).write(no_test)
    out = tmp_path / "exp"
    assert main(["export", "int8", str(run), "--manifest", str(no_test), "-o", str(out), "--no-rknn",
                 "--bootstrap", "0", "--max-map50-drop", "100"]) == 0
    assert "no test split: evaluating on val, without its calibration images" in capsys.readouterr().out
    doc = json.loads((out / "export.json").read_text())
    assert doc["evaluation"]["split"] == "val" and doc["evaluation"]["images"] == 24 - 20
    calib = {c["key"] for c in doc["calibration"]["images"]}
    assert len(calib) == 20 and set(doc["evaluation"]["cosine_images"]).isdisjoint(calib)
    # dsops eval, given no split either, scores the val images too
    assert main(["eval", str(run), "--manifest", str(no_test), "--out", str(tmp_path / "eval"), "--json"]) == 0
    assert json.loads((tmp_path / "eval" / "eval-val.json").read_text())["images"] == 24
