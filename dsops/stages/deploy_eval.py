"""The deployed system on rendered flights with exact truth: detect + track + range with an exported model."""
from __future__ import annotations

from pathlib import Path

KIND = "deploy_eval"
INPUTS = ("model",)                # a model file (.onnx, .pt, .rknn) or an export folder (export.export)
OUTPUTS = {"report": "report.json", "plot": "flights.png"}
PARAMS_SCHEMA = "stage-deploy-eval"
DESCRIPTION = ("fly rendered drones past a model (an axial approach, a two-drone crossing, once per seed): detection "
               "rate, extra objects, ID switches, range error per distance band, FPS; report + plot")


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.io import atomic_write_json
    from dsops.deploy.flights import FlightsConfig, evaluate_flights, plot_flights
    from dsops.inference import load_backend

    model = _model_file(inputs["model"], params.get("model_file", "model-int8.onnx"))
    # every other setting's default is FlightsConfig's own (tests/stages/test_params_defaults.py)
    cfg = FlightsConfig.from_dict({k: v for k, v in params.items() if k != "model_file"})
    backend = load_backend(model, cfg.imgsz)
    report = evaluate_flights(backend, cfg, model=model.name)
    atomic_write_json(outputs["report"], report)
    plot_flights(report, outputs["plot"])
    o = report["overall"]
    for f in report["flights"]:
        context.log.info("%s, seed %d: %d frames, %d-%d px (%.1f-%.1f m); found %.1f %%, %.3f extra per true, %d "
                         "tracks, %d ID switches, mean range error %s", f["name"], f["seed"], f["frames"],
                         *f["width_px"], *f["distance_m"], 100 * f["detection_rate"], f["extra_per_true"], f["tracks"],
                         f["id_switches"], _pct(f["range"]["mean_rel_error"]))
    missed = [f"{g['metric']} ({g['flight']}) {g['value']} not {g['target']}" for g in report["goals"] if not g["met"]]
    if missed:
        context.log.warning("goals not met: %s", "; ".join(missed))
    return {"model": model.name, "flights": o["flights"], "detection_rate": round(o["detection_rate"], 4),
            "extra_per_true": round(o["extra_per_true"], 4), "id_switches": o["id_switches"],
            "range_mean_rel_error": o["range"]["mean_rel_error"], "fps": round(o["fps"], 2),
            "goals_met": sum(g["met"] for g in report["goals"]), "goals": len(report["goals"])}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f} %"


def _model_file(path: Path, name: str) -> Path:
    from dsops.core.errors import UsageError

    if path.is_file():
        return path
    if (path / name).is_file():
        return path / name
    raise UsageError(f"no {name} in the model folder", file=str(path),
                     fix="bind model to an export folder holding it, to a model file, or set model_file")
