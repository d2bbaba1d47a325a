"""Test stage: counts the files of a folder (times ``scale``) into a JSON file."""
import json

from dsops.core.io import atomic_write_text

KIND = "toy_count"
INPUTS = ("items",)
OPTIONAL_INPUTS = ("extra",)
OUTPUTS = {"count": "count.json"}
PARAMS_SCHEMA = "stage-toy_count"


def run(params, inputs, outputs):
    n = sum(1 for p in inputs["items"].iterdir()) * params.get("scale", 1)
    if "extra" in inputs:
        n += len(inputs["extra"].read_text().split())
    atomic_write_text(outputs["count"], json.dumps({"count": n}))
    return {"count": n}
