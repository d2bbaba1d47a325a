"""`dsops model list|info|onnx` through the CLI entry point."""
from __future__ import annotations

import json

import onnx

from dsops.cli import main


def test_model_info_json(capsys):
    assert main(["model", "info", "adg-yolo", "--nc", "4", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["params"], doc["params_fused"], round(doc["gflops"], 2)) == (1_885_276, 1_878_860, 5.75)
    assert [r["module"] for r in doc["table"]][-1] == "Detect(v8)"


def test_model_list_and_errors(capsys):
    assert main(["model", "list"]) == 0
    out = capsys.readouterr().out
    assert "adg-yolo" in out and "1,885,276" in out and "0.91x" in out
    assert main(["model", "info", "adg-yolo-xyz"]) == 2
    assert "unknown model" in capsys.readouterr().err
    assert main(["model", "info", "adg-yolo", "--imgsz", "100"]) == 2


def test_model_onnx_random_weights(tmp_path, capsys):
    out = tmp_path / "m.onnx"
    assert main(["model", "onnx", "yolov8n", "--nc", "2", "--imgsz", "64", "--head", "decoded", "-o", str(out),
                 "--opset", "17"]) == 0
    proto = onnx.load(str(out))
    assert proto.opset_import[0].version == 17
    assert [d.dim_value for d in proto.graph.output[0].type.tensor_type.shape.dim] == [1, 6, 84]


def test_model_yaml_is_the_reference_form_of_the_same_network(tmp_path, capsys):
    """Only the reference's own keys (nc, scale, scales, backbone, head) and the layers dsops builds; with
    ultralytics installed, its model from this file has dsops' state_dict keys and shapes."""
    import importlib.util

    import yaml

    from dsops.models import build_model, model_config

    out = tmp_path / "adg-yolo.yaml"
    assert main(["model", "yaml", "adg-yolo", "--nc", "1", "-o", str(out)]) == 0
    doc = yaml.safe_load(out.read_text())
    cfg = model_config("adg-yolo", nc=1)
    assert set(doc) == {"nc", "scale", "scales", "backbone", "head"} and doc["nc"] == 1
    assert doc["scales"] == {"n": [cfg.depth, cfg.width, cfg.max_channels]}
    assert doc["backbone"] == cfg.backbone and doc["head"] == cfg.head
    if importlib.util.find_spec("ultralytics") is not None:
        from ultralytics.nn.tasks import DetectionModel

        ref = DetectionModel(str(out), nc=1, verbose=False).state_dict()
        ours = build_model("adg-yolo", nc=1).state_dict()
        assert [(k, v.shape) for k, v in ref.items()] == [(k, v.shape) for k, v in ours.items()]
