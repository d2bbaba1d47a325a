"""Detection networks: YOLO11, YOLOv8 and the ADG-YOLO family, their summaries, BN fusing and ONNX export.

    from dsops.models import build_model
    model = build_model("adg-yolo", nc=4)   # train mode: list of 3 raw maps; eval mode: [B, 4 + nc, A]

Imports torch: CLI command modules import this inside ``run()``.
"""
from dsops.models.builder import (available_models, build_model, build_model_from_config, model_config,
                                  reference_yaml, resolve)
from dsops.models.export_onnx import export_onnx
from dsops.models.model import DetectionModel, ModelConfig

__all__ = ["available_models", "build_model", "build_model_from_config", "model_config", "reference_yaml", "resolve",
           "export_onnx", "ModelConfig", "DetectionModel"]
