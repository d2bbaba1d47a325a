"""Resolve and check an augmentation pipeline: the YAML the train stage uses, validated and buildable."""
from __future__ import annotations

KIND = "augment"
INPUTS = ()
OPTIONAL_INPUTS = ("pipeline",)       # a pipelines/augment/*.yaml file; absent: params.transforms or the default
OUTPUTS = {"pipeline": "augment.yaml"}
PARAMS_SCHEMA = "stage-augment"
DESCRIPTION = "validate an albumentations pipeline (pipelines/augment/*.yaml) and write the resolved one"


def run(params: dict, inputs: dict, outputs: dict) -> dict:
    import albumentations as A
    import yaml

    from dsops.augment import AugmentPipeline, build_compose, load_pipeline
    from dsops.core.io import atomic_write_text

    if "transforms" in params:
        pipeline = AugmentPipeline.from_dict({"version": 1, **params}, source="stage augment params")
    else:
        pipeline = load_pipeline(inputs.get("pipeline"))
    build_compose(pipeline, seed=0)  # fails here, not in training, when a transform or argument is wrong
    atomic_write_text(outputs["pipeline"], yaml.safe_dump(pipeline.to_dict(), sort_keys=False))
    return {"transforms": [t["name"] for t in pipeline.transforms], "albumentations": A.__version__}
