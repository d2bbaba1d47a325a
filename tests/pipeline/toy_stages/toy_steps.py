"""Test stage that resumes: writes step files one at a time, with a checkpoint after each. The environment
variable TOY_STEPS_STOP=K:HOW stops it before step K, or after the last checkpoint when K is n (HOW: interrupt =
Ctrl+C, fail = an error); it is no param, so stopping changes nothing the runner compares."""
import os

from dsops.core.errors import DataError

KIND = "toy_steps"
INPUTS = ()
OPTIONAL_INPUTS = ("seed_file",)
OUTPUTS = ("steps",)
PARAMS_SCHEMA = "stage-toy_steps"
RESUMABLE = True


def run(params, inputs, outputs, *, context):
    out = outputs["steps"]
    out.mkdir(exist_ok=True)
    start = context.resume.done if context.resume else 0
    assert sorted(p.name for p in out.iterdir()) == [f"step{i}.txt" for i in range(start)], "kept outputs differ"
    stop, _, how = os.environ.get("TOY_STEPS_STOP", "-1:").partition(":")
    for i in range(start, params["n"] + 1):
        if i == int(stop):
            if how == "interrupt":
                raise KeyboardInterrupt
            raise DataError(f"told to fail at step {i}")
        if i == params["n"]:  # all steps written (train: its final validation would run here)
            break
        (out / f"step{i}.txt").write_text(f"{params.get('text', 'step')} {i}\n")
        context.checkpoint(i + 1, params["n"], "step")
    return {"started_at": start}
