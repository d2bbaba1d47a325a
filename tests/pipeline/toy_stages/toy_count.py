"""Test stage: counts the files of a folder (times ``scale``) into a JSON file."""
import json

KIND = "toy_count"
INPUTS = ("items",)
OPTIONAL_INPUTS = ("extra",)
OUTPUTS = {"count": "count.json"}
PARAMS_SCHEMA = "stage-toy_count"
CODE = ("dsops.core.io",)


def run(params, inputs, outputs):
    n = sum(1 for p in inputs["items"].iterdir()) * params.get("scale", 1)
    if "extra" in inputs:
        n += len(inputs["extra"].read_text().split())
    outputs["count"].write_text(json.dumps({"count": n}))
    return {"count": n}
