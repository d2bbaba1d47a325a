"""Test stage: reads a count and writes a report; ``mode`` makes it fail in the ways stages fail."""
import json

from dsops.core.errors import DataError

KIND = "toy_report"
INPUTS = ("count",)
OUTPUTS = ("report",)
PARAMS_SCHEMA = "stage-toy_report"


def run(params, inputs, outputs):
    count = json.loads(inputs["count"].read_text())["count"]
    mode = params.get("mode", "ok")
    if mode == "partial":
        return {"count": count}                         # forgets to write its output
    outputs["report"].write_text("half a rep")          # a partial write, then...
    if mode == "raise":
        raise DataError("the count is unacceptable", file=str(inputs["count"]), fix="count better")
    if mode == "interrupt":
        raise KeyboardInterrupt                         # Ctrl-C in the middle of the stage
    if mode == "bug":
        raise ZeroDivisionError("division by zero in toy_report")
    outputs["report"].write_text(f"count={count}\n")
    return {"count": count, "label": params.get("label", "")}
