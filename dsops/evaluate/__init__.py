"""Evaluation: predictions through the deployment path, scored with the COCO protocol (faster-coco-eval)."""
from dsops.evaluate.metrics import evaluate, fitness
from dsops.evaluate.predict import TorchBackend, predict

__all__ = ["evaluate", "fitness", "predict", "TorchBackend"]
