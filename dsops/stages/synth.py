"""Render a synthetic drone dataset with exact truth (LabelImg VOC/YOLO + truth.json) into one folder."""
from __future__ import annotations

import os

KIND = "synth"
INPUTS = ()
OUTPUTS = {"dataset": "dataset"}
PARAMS_SCHEMA = "synth"   # the same keys as a `dsops synth` config file
DESCRIPTION = "render synthetic drone images: images/, annotations/ (VOC), labels/ (YOLO), truth.json"


def run(params: dict, inputs: dict, outputs: dict, *, context) -> dict:
    from dsops.synth import SynthConfig, render_dataset

    config = SynthConfig.from_dict(params)
    # Every image is a pure function of (config, index), so the worker count changes speed, never bytes: it is
    # not a param and not hashed.
    workers = max(1, min(os.cpu_count() or 1, 8))
    truth = render_dataset(outputs["dataset"], config, workers=workers, progress=context.show_progress)
    n_images = sum(1 for _ in (outputs["dataset"] / "images").iterdir())
    return {"images": n_images, "classes": list(config.classes), "truth": truth.name,
            "image_size": [config.camera.width, config.camera.height]}
