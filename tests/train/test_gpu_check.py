"""benchmarks/gpu_train.py, the GPU check, as a dry run on the CPU: prepare (manifest -> compact Ultralytics-layout
copy + re-pointed manifest), run both sides for a few seconds at 64 px, report. Without ultralytics installed (as
here and in CI) its side is skipped with a message."""
from __future__ import annotations

import json

import pytest

from tests.conftest import load_benchmark


@pytest.fixture(scope="module")
def gpu_check():
    return load_benchmark("gpu_train")


def test_dry_run_on_the_cpu(gpu_check, synth_manifest, tmp_path, capsys):
    data, out = tmp_path / "gpu", tmp_path / "run"
    assert gpu_check.main(["prepare", "--manifest", str(synth_manifest), "--out", str(data), "--no-wheels"]) == 0
    data = data.rename(tmp_path / "carried")  # the GPU machine sees the copy somewhere else
    prepared = json.loads((data / "prepared.json").read_text())
    assert prepared["jpeg_quality"] is None and prepared["carry_mb"] < gpu_check.CARRY_LIMIT_MB
    manifest, _ = gpu_check.load_prepared(data)
    assert len(manifest.select(split="train")) == 16 and len(manifest.select(split="test")) == 4
    assert all(manifest.image_path(s).is_file() for s in manifest.samples)

    assert gpu_check.main(["run", "--data", str(data), "--out", str(out), "--device", "cpu", "--budget-s", "3",
                           "--imgsz", "64", "--batch", "4", "--workers", "0"]) == 0
    dsops = json.loads((out / "dsops.json").read_text())
    assert dsops["epochs"] >= 1 and dsops["img_s"] > 0 and 0 <= dsops["mAP50"] <= 1 and dsops["test_images"] == 4
    text = capsys.readouterr().out
    assert "| test mAP50-95 (dsops evaluator) |" in text
    if gpu_check.preflight("ultralytics"):  # not installed: skipped, and said so
        assert "skipped" in json.loads((out / "ultralytics.json").read_text())
        assert "ultralytics side skipped" in text
    else:
        assert json.loads((out / "ultralytics.json").read_text())["mAP50"] is not None
