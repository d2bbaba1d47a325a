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
