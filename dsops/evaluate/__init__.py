"""Evaluation: predictions through the deployment path, scored with the COCO protocol (faster-coco-eval)."""
from dsops.evaluate.metrics import evaluate, fitness

__all__ = ["evaluate", "fitness"]
