"""Training augmentation: albumentations pipelines declared in YAML (``pipelines/augment/*.yaml``)."""
from dsops.augment.pipeline import DEFAULT_PIPELINE, AugmentPipeline, build_compose, load_pipeline

__all__ = ["DEFAULT_PIPELINE", "AugmentPipeline", "build_compose", "load_pipeline"]
