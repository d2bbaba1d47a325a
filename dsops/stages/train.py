"""Train a detector on a split manifest; the output is a run folder (run.json, results.csv, last.pt, best.pt)."""
from __future__ import annotations

KIND = "train"
INPUTS = ("manifest",)
OPTIONAL_INPUTS = ("augment",)        # the augment stage's resolved pipeline YAML
OUTPUTS = {"run": "run"}
PARAMS_SCHEMA = "train-config"        # the same keys as a `dsops train --config` file
RESUMABLE = True                      # a killed run continues from its staged last.pt (`dsops train --resume`)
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
    if context.resume is not None:
        context.log.info("train: resuming the interrupted run after %s (%s)", context.resume, outputs["run"])
    # the runner hands back the staged run folder only when params, code and inputs are the interrupted run's,
    # so the config last.pt carries (which `resume` trains on) is this one
    summary = train(cfg, inputs["manifest"], outputs["run"], resume=context.resume is not None,
                    progress=context.show_progress,
                    on_checkpoint=lambda epoch, epochs: context.checkpoint(epoch + 1, epochs, "epoch"))
    summary.pop("run")
    return summary
