"""The training configs shipped in pipelines/train/ stay valid against schemas/train-config.schema.json."""
from __future__ import annotations

from pathlib import Path

import pytest

from dsops.train.config import TrainConfig

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "pipelines" / "train").glob("*.yaml"))


def test_there_are_shipped_configs():
    assert len(CONFIGS) >= 4


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_training_config_is_valid(path):
    cfg = TrainConfig.from_yaml(path)
    assert cfg.model in ("adg-yolo", "yolo11n") and cfg.imgsz % 32 == 0
