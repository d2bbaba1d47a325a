"""`dsops eval` as a function: weights + manifest split -> metrics, speed, model size; JSON, Markdown, predictions."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import torch

from dsops.core.errors import UsageError
from dsops.core.io import atomic_open, atomic_write_json, atomic_write_text
from dsops.core.manifest import Manifest
from dsops.core.types import default_eval_split
from dsops.evaluate.metrics import evaluate
from dsops.evaluate.report import markdown
from dsops.inference import TorchBackend, predict, resolve_weights


def manifest_of_run(weights_meta: dict, run_dir: Path) -> Path:
    record = run_dir / "run.json"
    if record.is_file():
        m = json.loads(record.read_text(encoding="utf-8"))["manifest"]
        path = Path(m["path"])
        if not path.is_file() and m.get("relative_path"):  # run folder and manifest moved (or cloned) together
            moved = run_dir / m["relative_path"]
            if moved.is_file():
                return moved
        if not path.is_file():
            raise UsageError(f"the manifest this run trained on ({m.get('name')} {m.get('version')}) is not at "
                             f"{path}" + (f" nor at {run_dir / m['relative_path']}" if m.get("relative_path") else ""),
                             file=str(record), fix="pass --manifest MANIFEST.jsonl (where it is now)")
        return path
    raise UsageError("no manifest given and the run record is missing", file=str(record),
                     fix="pass --manifest MANIFEST.jsonl")


def evaluate_weights(target: str | os.PathLike, *, manifest: str | os.PathLike | None = None, split: str | None = None,
                     subset: str | None = None, imgsz: int | None = None, conf: float = 0.001, iou: float = 0.7,
                     batch: int = 16, device: str = "auto", precision: str = "fp32", out_dir="run",
                     progress: bool = True, paths: dict | None = None) -> dict:
    """Evaluate RUN (its best.pt) or a checkpoint on ``split`` (None: test, else val where the manifest has no test:
    a train/ + val/ layout). ``out_dir``: "run" = the run folder, None = write nothing;
    ``paths`` ({"json", "markdown", "predictions"}) names the three files explicitly instead."""
    from dsops.core.device import resolve_device, resolve_precision
    from dsops.models.flops import gflops, n_params

    ref = resolve_weights(target)
    weights = ref.weights
    out_dir = ref.out_dir if out_dir == "run" else out_dir
    dev = resolve_device(device)
    prec = resolve_precision(precision, dev)
    backend = TorchBackend.load(weights, imgsz, device=dev, precision=prec)
    model, meta = backend.model, backend.meta
    manifest_path = Path(manifest) if manifest else manifest_of_run(meta, ref.out_dir)
    m = Manifest.read(manifest_path)
    if list(m.classes) != list(meta["names"]):
        raise UsageError(f"manifest classes {m.classes} differ from the model's {meta['names']}",
                         file=str(manifest_path), fix="evaluate on a manifest with the training classes")
    if split is None:
        split = default_eval_split({s.split for s in m.samples})
    samples = m.select(split=split, subset=subset)
    if not samples:
        raise UsageError(f"manifest has no samples in split {split!r}", file=str(manifest_path),
                         fix="choose --split train|val|test, or split the manifest first")
    imgsz = backend.imgsz[0]
    predict(backend, m, samples[: min(2, len(samples))], conf=conf, iou=iou, batch=1)  # warm-up
    speed: dict = {}
    t0 = time.time()
    preds = predict(backend, m, samples, conf=conf, iou=iou, batch=batch, speed=speed, progress=progress)
    metrics = evaluate(samples, preds, m.classes, subsets=True)
    report = {
        "kind": "dsops.eval", "schema_version": 1, "weights": str(weights), "model": meta["model_config"]["name"],
        "epoch": meta["epoch"], "manifest": {"path": str(manifest_path), "version": m.version}, "split": split,
        "subset": subset, "imgsz": imgsz, "nms": {"conf": conf, "iou": iou}, "device": str(dev), "numerics": prec,
        "threads": torch.get_num_threads(), "params": n_params(model), "gflops": gflops(model, imgsz),
        "speed_ms": speed, "wall_s": time.time() - t0, **metrics,
    }
    if paths is None and out_dir is not None:
        stem = f"eval-{split}" + (f"-{subset}" if subset else "")
        out_dir = Path(out_dir)
        paths = {"json": out_dir / f"{stem}.json", "markdown": out_dir / f"{stem}.md",
                 "predictions": out_dir / "predictions.jsonl"}
    if paths is not None:
        report["files"] = write_eval(report, preds, samples, m, meta, paths)
    return report


def write_eval(report: dict, preds: dict, samples, manifest: Manifest, meta: dict, paths: dict) -> dict:
    """Write the JSON report, its Markdown table and predictions.jsonl to ``paths`` (json, markdown, predictions)."""
    atomic_write_json(paths["json"], _clean(report))
    atomic_write_text(paths["markdown"], markdown(report))
    write_predictions(paths["predictions"], preds, samples, manifest, meta, report["split"], report["nms"]["conf"],
                      report["nms"]["iou"])
    return {k: str(v) for k, v in paths.items()}


def write_predictions(path: Path, preds: dict, samples, manifest: Manifest, meta: dict, split: str | None,
                      conf: float, iou: float) -> None:
    """RUN/predictions.jsonl (schemas/predictions.schema.json): original-image pixels, one line per sample."""
    header = {"kind": "dsops.predictions", "schema_version": 1, "manifest_version": manifest.version,
              "classes": list(manifest.classes), "model": meta.get("path") or meta["model_config"]["name"],
              "split": split, "conf_threshold": conf, "iou_threshold": iou}
    with atomic_open(path, "w", encoding="utf-8", newline="\n") as f:
        f.write(json.dumps(header) + "\n")
        for s in samples:
            d = preds[s.key]
            boxes = [{"cls": int(c), "xyxy": [round(float(v), 3) for v in b], "conf": round(float(p), 5)}
                     for b, p, c in zip(d.xyxy.tolist(), d.conf.tolist(), d.cls.tolist())]
            f.write(json.dumps({"key": s.key, "boxes": boxes}) + "\n")


def _clean(x):
    """NaN -> None (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, float) and x != x:
        return None
    return x
