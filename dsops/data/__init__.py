"""Training data: a split manifest as a dataset (letterbox, 4-image mosaic, albumentations), and its loader."""
from dsops.data.dataset import DetectionDataset, collate
from dsops.data.loader import build_loader

__all__ = ["DetectionDataset", "build_loader", "collate"]
