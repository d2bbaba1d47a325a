"""Evaluate a trained run on a split: COCO mAP, P/R, per class and subset, speed; report + predictions."""
from __future__ import annotations

KIND = "evaluate"
INPUTS = ("run", "manifest")
OUTPUTS = {"report": "report.json", "markdown": "report.md", "predictions": "predictions.jsonl"}
PARAMS_SCHEMA = "stage-evaluate"
DESCRIPTION = "score a run's best.pt on a split (COCO mAP50 / mAP50-95, P, R per class and subset, speed)"


def run(params: dict, inputs: dict, outputs: dict) -> dict:
    from dsops.evaluate.run import evaluate_weights

    # each setting's default is evaluate_weights' own (tests/stages/test_params_defaults.py)
    given = {k: params[k] for k in ("split", "subset", "imgsz", "conf", "iou", "batch", "precision") if k in params}
    r = evaluate_weights(inputs["run"], manifest=inputs["manifest"], progress=False, **given,
                         paths={"json": outputs["report"], "markdown": outputs["markdown"],
                                "predictions": outputs["predictions"]})
    out = {k: r[k] for k in ("split", "images", "instances", "mAP50", "mAP50_95", "precision", "recall")}
    out["per_subset"] = {k: {"mAP50": v["mAP50"], "mAP50_95": v["mAP50_95"]} for k, v in r["per_subset"].items()}
    return out
