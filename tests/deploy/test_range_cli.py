"""`dsops range calibrate / estimate / classes` and the torch checkpoint backend."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dsops.cli import main
from dsops.optics.camera import PROFILES, get_camera, save_camera


def test_calibrate_from_csv_widths_and_from_synth_images(tmp_path, capsys):
    cam_path = tmp_path / "cam.yaml"
    save_camera(PROFILES["synth"].with_lens(13.0), cam_path)  # data sheet 13 mm, the truth is 12 mm
    f = PROFILES["synth"].focal_px
    rows = ["cls,distance_m,width_px"] + [f"drone1,{d},{0.62 * f / d:.3f}" for d in (3, 6, 12, 24)] + \
           ["drone,5,80"]
    (tmp_path / "tape.csv").write_text("\n".join(rows) + "\n")
    assert main(["range", "calibrate", "--camera", str(cam_path), "--measurements", str(tmp_path / "tape.csv"),
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["skipped"] == 1 and rep["mean_rel_error_after"] < 1e-3 < 0.05 < rep["mean_rel_error_before"]
    assert get_camera(cam_path).focal_px == pytest.approx(f, rel=1e-3)  # written in place
    # --offset fits the boxes' constant under-sizing too
    rows = ["cls,distance_m,width_px"] + [f"drone1,{d},{0.62 * f / d - 2.0:.4f}" for d in (3, 6, 12, 24)]
    (tmp_path / "tight.csv").write_text("\n".join(rows) + "\n")
    assert main(["range", "calibrate", "--camera", str(cam_path), "--measurements", str(tmp_path / "tight.csv"),
                 "--offset", "--out", str(tmp_path / "tight.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["width_offset_px"] == pytest.approx(2.0, abs=1e-3)
    assert get_camera(tmp_path / "tight.yaml").width_offset_px == pytest.approx(2.0, abs=1e-3)
    # a built-in profile is never overwritten
    assert main(["range", "calibrate", "--camera", "synth", "--measurements", str(tmp_path / "tape.csv")]) == 2
    # a bad row names the file and line
    (tmp_path / "bad.csv").write_text("cls,distance_m,width_px\ndrone1,far,10\n")
    assert main(["range", "calibrate", "--camera", str(cam_path), "--measurements", str(tmp_path / "bad.csv")]) == 1
    assert "bad.csv:2" in capsys.readouterr().err


def test_calibrate_yaml_schema_error(tmp_path, capsys):
    (tmp_path / "m.yaml").write_text("- {cls: drone1, distance: 3, width_px: 100}\n")
    assert main(["range", "calibrate", "--camera", "synth", "--out", str(tmp_path / "c.yaml"),
                 "--measurements", str(tmp_path / "m.yaml")]) == 2
    assert "distance_m" in capsys.readouterr().err


def test_estimate_and_classes(capsys):
    assert main(["range", "estimate", "--camera", "synth", "--cls", "drone2", "--width-px", "124.14", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["distance_m"] == pytest.approx(5.0, rel=1e-3)
    assert main(["range", "estimate", "--camera", "synth", "--cls", "drone", "--width-px", "50"]) == 1
    assert main(["range", "estimate", "--camera", "synth", "--cls", "drone", "--width-px", "50",
                 "--width", "drone=0.5"]) == 0
    capsys.readouterr()
    assert main(["range", "classes", "--json"]) == 0
    table = {r["name"]: r["width_m"] for r in json.loads(capsys.readouterr().out)["classes"]}
    assert table == {"drone1": 0.62, "drone2": 0.15, "drone3": 0.32, "drone": None}


def test_torch_checkpoint_backend(tmp_path):
    from dsops.inference import load_backend
    from dsops.models import build_model
    from dsops.models.checkpoint import save_checkpoint

    model = build_model("adg-yolo", nc=4).eval()
    path = tmp_path / "m.pt"
    save_checkpoint(path, {"model_config": model.config.to_dict(), "model": model.state_dict(),
                           "train_model": model.state_dict(), "names": ["drone1", "drone2", "drone3", "drone"],
                           "epoch": 0, "train_config": {"imgsz": 96}})
    b = load_backend(path)
    assert b.kind == "torch" and b.imgsz == (96, 96) and b.names[0] == "drone1"
    dets = b.detect(np.zeros((120, 160, 3), np.uint8), conf=0.0, max_det=5)
    assert len(dets) == 5 and dets.xyxy.shape == (5, 4)
    assert (dets.xyxy[:, [0, 2]] <= 160).all() and (dets.xyxy[:, [1, 3]] <= 120).all()


def test_rknn_model_off_the_board_says_where_it_runs(tmp_path):
    from dsops.core.errors import UsageError
    from dsops.inference import load_backend

    try:
        import rknnlite  # noqa: F401
        pytest.skip("rknn-toolkit-lite2 is installed: this is a board")
    except ImportError:
        pass
    (tmp_path / "m.rknn").write_bytes(b"RKNN")
    with pytest.raises(UsageError, match="only on the Rockchip board"):
        load_backend(tmp_path / "m.rknn")
    with pytest.raises(UsageError, match="model not found"):
        load_backend(tmp_path / "missing.onnx")
