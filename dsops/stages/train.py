"""Train a detector on a split manifest; the output is a run folder (run.json, results.csv, last.pt, best.pt)."""
from __future__ import annotations

KIND = "train"
INPUTS = ("manifest",)
OPTIONAL_INPUTS = ("augment",)        # the augment stage's resolved pipeline YAML
OUTPUTS = {"run": "run"}
PARAMS_SCHEMA = "train-config"        # the same keys as a `dsops train --config` file
CODE = ("dsops.train", "dsops.data", "dsops.augment", "dsops.evaluate", "dsops.models", "dsops.inference",
        "dsops.prelabel.review", "torch", "albumentations")   # prelabel.review: exclude_unreviewed
DESCRIPTION = "train ADG-YOLO / YOLO11 / YOLOv8 (params: schemas/train-config.schema.json) into a run folder"


def run(params: dict, inputs: dict, outputs: dict, *, context) -> dict:
    from dsops.core.errors import UsageError
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    params = dict(params)
    if "augment" in inputs:
        if params.get("augment"):
            raise UsageError("the train stage got both an `augment` input and params.augment",
                             fix="keep one of them")
        params["augment"] = str(inputs["augment"])
    cfg = TrainConfig.from_dict(params)
    summary = train(cfg, inputs["manifest"], outputs["run"], progress=context.show_progress)
    summary.pop("run")
    return summary
