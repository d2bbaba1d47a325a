"""INT8 export for ONNX Runtime and the RK3588S NPU, evaluated against FP32 and gated on mAP50."""
from __future__ import annotations

from pathlib import Path

from dsops.core.errors import DataError

KIND = "export"
INPUTS = ("run", "manifest")
OUTPUTS = {"export": "export"}
PARAMS_SCHEMA = "stage-export"
DESCRIPTION = "FP32 ONNX -> ORT INT8 + RKNN INT8 (rk3588), one accuracy table, export.json and MODEL_CARD.md; " \
              "fails when INT8 loses more than max_map50_drop mAP50 points"


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.export.config import ExportConfig
    from dsops.export.int8 import export_int8

    cfg = ExportConfig.from_dict(params)
    report = export_int8(inputs["run"], inputs["manifest"], outputs["export"], cfg, log=context.log.info)
    context.log.info("%s", report.table)
    for w in report.manifest["warnings"]:
        context.log.warning("%s", w)
    if report.failures:
        # the gate fails the stage, so its outputs are not kept: the message carries the table
        raise DataError("accuracy gate failed: " + "; ".join(report.failures) + "\n" + report.table,
                        file=str(inputs["run"]),
                        fix="set rknn.accuracy_analysis: true for the toolkit's per-layer accuracy_analysis, then try "
                            "rknn.algorithm mmse, rknn.hybrid auto, another calib.seed or ort.calibration "
                            "percentile (or raise max_map50_drop knowingly)")
    return {"gate": "passed", "eval_images": report.manifest["evaluation"]["images"],
            "results": {r["backend"]: {"mAP50": round(r["mAP50"], 2), "d_mAP50": r["d_mAP50"]}
                        for r in report.manifest["results"]}}
