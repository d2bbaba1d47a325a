"""Test stage: writes a folder of ``n`` small text files."""
KIND = "toy_make"
INPUTS = ()
OUTPUTS = {"items": "items"}
PARAMS_SCHEMA = "stage-toy_make"


def run(params, inputs, outputs, *, context):
    folder = outputs["items"]
    folder.mkdir()
    for i in context.progress(range(params["n"]), total=params["n"], desc="writing"):
        (folder / f"item{i}.txt").write_text(params.get("text", "x") * (i + 1))
    return {"files": params["n"], "final": str(context.final_outputs["items"])}
