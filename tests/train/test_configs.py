"""The training configs shipped in pipelines/train/ stay valid against schemas/train-config.schema.json."""
from __future__ import annotations

from pathlib import Path

import pytest

from dsops.train.config import TrainConfig

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "pipelines" / "train").glob("*.yaml"))


def test_the_documented_configs_are_shipped():
    # the README and the benchmarks point at these; the glob above must find them
    assert {"dronenet-cpu320.yaml", "ranging-synth640.yaml", "synth-cpu160.yaml"} <= {p.name for p in CONFIGS}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_training_config_is_valid(path):
    cfg = TrainConfig.from_yaml(path)
    assert cfg.model in ("adg-yolo", "yolo11n") and cfg.imgsz % 32 == 0
