"""Monocular ranging against exact truth (the paper's Table 9; benchmarks/ranging.py): rendered axial flights
through a model, each method's mean relative range error per flight and per range."""
from __future__ import annotations

from pathlib import Path

KIND = "range_eval"
INPUTS = ("model",)                # a run folder (its best.pt), a .pt, .onnx or .rknn model
OUTPUTS = {"report": "report.json", "plot": "ranging.png", "table": "table.txt"}
PARAMS_SCHEMA = "stage-range-eval"
DESCRIPTION = ("range rendered axial flights (0.5-5 m, 2-50 m behind 12-50 mm lenses) with a model: mean relative "
               "error of exact, simulated, whole-frame, refined and calibrated boxes; report + table + plot")


def check(params: dict, inputs: dict) -> None:
    from dsops.deploy.ranging_eval import RangingConfig

    RangingConfig.from_dict(params)      # a flight without a known width, d0 >= d1, ... fail at load


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.io import atomic_write_json, atomic_write_text
    from dsops.deploy.ranging_eval import RangingConfig, evaluate_ranging, plot_ranging, table_lines
    from dsops.inference import load_backend, model_file

    cfg = RangingConfig.from_dict(params)   # every default is RangingConfig's (tests/stages/test_params_defaults.py)
    model = model_file(inputs["model"])
    backend = load_backend(model, cfg.imgsz)
    report = evaluate_ranging(cfg, backend, model=model.name, progress=context.progress)
    lines = table_lines(report)
    atomic_write_json(outputs["report"], report)
    atomic_write_text(outputs["table"], "\n".join(lines) + "\n")
    plot_ranging(report, outputs["plot"])
    for note in report["notes"]:
        context.log.warning("%s", note)
    for line in lines:
        context.log.info("%s", line)
    return {"model": model.name, "flights": len(report["rows"]), "frames": sum(r["frames"] for r in report["rows"]),
            "mean_rel_error": {rng: {c: None if v is None else round(v, 5) for c, v in means.items()
                                     if c.startswith(("sim-ekf", "model", "zoom"))}
                               for rng, means in report["summary"].items()},
            "seconds": report["seconds"]}
