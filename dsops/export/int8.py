"""`dsops export int8`: FP32 ONNX -> ORT INT8 and RKNN INT8 (RK3588S), evaluated side by side, gated on mAP50.

Steps (each a function elsewhere in dsops.export; this module only orders them and writes the artefacts):
  1. FP32 ONNX with the rknn head (dsops.models.export_onnx), static 1x3xIMGSZxIMGSZ.
  2. Calibration list from the validation split (calibration.py), letterboxed as at inference (inputs.py).
  3. Evaluation images (test split, or a seeded subset) through ORT FP32 and ORT INT8 (dsops.inference.OnnxBackend)
     and the RKNN simulator (inside the toolkit's environment); every raw output goes through the same rknn-head
     post-processing (Backend.postprocess) and dsops.evaluate.evaluate.
  4. Per-output cosine vs FP32 on held-out images (never calibration images), latency, sizes.
  5. export.json (schemas/export-manifest.schema.json) and MODEL_CARD.md; the gate decides the exit status.
"""
from __future__ import annotations

import shutil
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json, atomic_write_text, sha256_file, sha256_json
from dsops.core.manifest import Manifest
from dsops.core.schema import validate
from dsops.export import calibration, ort_int8
from dsops.export.accuracy import (GATE_RULE, CosineAccumulator, Row, checked, format_table, gate, min_cosine,
                                   rows_with_deltas)
from dsops.export.config import ExportConfig, resolve_for
from dsops.export.inputs import PreparedImage, prepare

KIND = "dsops.export"
SCHEMA_VERSION = 1
FP32_NAME, ORT_NAME, RKNN_NAME = "model-fp32.onnx", "model-int8.onnx", "model-rk3588-int8.rknn"


@dataclass
class ExportReport:
    manifest: dict           # what export.json holds
    table: str               # the printed table
    failures: list[str]      # gate failures (empty: passed)
    out: Path

    @property
    def passed(self) -> bool:
        return not self.failures


def eval_samples(manifest: Manifest, cfg: ExportConfig, calib_keys: set[str]) -> list:
    """The evaluation images: ``cfg.eval_split`` without the calibration images (when both come from one split, a
    model is not judged on the images its ranges were fitted to), or a seeded subset of them."""
    pool = sorted((s for s in manifest.select(split=cfg.eval_split) if s.key not in calib_keys), key=lambda s: s.key)
    if not pool:
        splits = dict(Counter(s.split for s in manifest.samples))
        raise DataError(f"the manifest has no {cfg.eval_split!r} images to evaluate on (splits: {splits})",
                        fix="split it with a test share: `dsops split MANIFEST -o SPLIT.jsonl` (test "
                            "and val by default), or pass --eval-split with a split it has")
    if cfg.eval_limit and cfg.eval_limit < len(pool):
        return calibration.select_random(pool, cfg.eval_limit, cfg.calib.seed)
    return pool


def export_int8(run_or_weights: Path, manifest_path: Path, out: Path, cfg: ExportConfig, *, log=print,
                work_dir: Path | None = None) -> ExportReport:
    from dsops.evaluate import evaluate
    from dsops.inference import OnnxBackend, resolve_weights
    from dsops.models import export_onnx
    from dsops.models.checkpoint import load_model

    ref_weights = resolve_weights(run_or_weights)
    weights, run_dir = ref_weights.weights, ref_weights.run_dir
    manifest = Manifest.read(manifest_path)
    model, meta = load_model(weights)
    cfg, notes = resolve_for(cfg, meta.get("train_config"), {s.split for s in manifest.samples})
    for note in notes:
        log(f"export: {note}")
    if model.nc != len(manifest.classes):
        raise DataError(f"the model has {model.nc} classes, the manifest {len(manifest.classes)} "
                        f"({', '.join(manifest.classes)})", file=str(manifest_path),
                        fix="export with the manifest the model was trained on")
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()

    fp32 = export_onnx(model, out / FP32_NAME, cfg.imgsz, head="rknn", opset=cfg.ort.opset, names=manifest.classes)
    fp32_backend = OnnxBackend(fp32)
    names = fp32_backend.output_names
    log(f"export: FP32 ONNX {fp32} ({fp32.stat().st_size / 1e6:.2f} MB, {len(names)} outputs)")

    calib_samples = calibration.select(manifest, cfg.calib, cfg.imgsz)
    calib_keys = {s.key for s in calib_samples}
    evals = eval_samples(manifest, cfg, calib_keys)
    classes = manifest.classes
    post = dict(conf=cfg.conf, iou=cfg.iou, max_det=cfg.max_det)

    tmp_owner = None if work_dir else tempfile.TemporaryDirectory(prefix="dsops-export-")
    work = Path(work_dir) if work_dir else Path(tmp_owner.name)
    try:
        calib = prepare(manifest, calib_samples, cfg.imgsz, work / "calib", verify_sha256=True)
        evalp = prepare(manifest, evals, cfg.imgsz, work / "eval")
        held = list(range(min(cfg.cosine_images, len(evalp))))  # evaluation images are never calibration images
        log(f"export: calibration {len(calib)} {cfg.calib.split} images ({cfg.calib.strategy}, seed "
            f"{cfg.calib.seed}); evaluation {len(evalp)} {cfg.eval_split} images; cosine on {len(held)} held out")

        # FP32 reference
        ref: dict[int, list] = {}
        dets = {}
        for i, (im, outs) in enumerate(_run(fp32_backend, evalp)):
            dets[im.key] = fp32_backend.postprocess(outs, 0, im.lb, **post)
            if i in held:
                ref[i] = outs
        m = evaluate(evals, dets, classes, subsets=False)
        rows_fp32 = Row("ONNX FP32 (ORT)", FP32_NAME, 100 * m["mAP50"], 100 * m["mAP50_95"],
                        size_mb=_mb(fp32), latency_ms=_latency(fp32, evalp[held[0]], cfg.ort.latency_runs),
                        latency_note="(host CPU, 1 thread)")
        quantization: dict = {}
        float_part = _float_part(fp32)
        cosine: dict = {}
        others: list[Row] = []
        artefacts = {"fp32_onnx": _artefact(fp32, out)}

        if cfg.ort.enabled:
            int8 = out / ORT_NAME
            t = time.monotonic()
            quantization["onnxruntime"] = ort_int8.quantize(fp32, int8, calib, cfg.ort)
            if cfg.ort.keep_float == "head":
                quantization["onnxruntime"]["float_part"] = float_part
            log(f"export: ORT INT8 {int8} ({_mb(int8):.2f} MB, {time.monotonic() - t:.1f} s)")
            m, cosine["onnxruntime"], int8_dets = _score(_run(OnnxBackend(int8), evalp), fp32_backend, evals,
                                                         classes, post, ref, names)
            others.append(Row("ONNX INT8 (ORT QDQ)", ORT_NAME, 100 * m["mAP50"], 100 * m["mAP50_95"],
                              size_mb=_mb(int8),
                              latency_ms=_latency(int8, evalp[held[0]], cfg.ort.latency_runs),
                              latency_note="(host CPU, 1 thread)",
                              min_cosine=min_cosine(cosine["onnxruntime"]),
                              d_mAP50_ci=_interval(evals, dets, int8_dets, classes, cfg)))
            artefacts["ort_int8"] = _artefact(int8, out)

        toolkit = {}
        if cfg.rknn.enabled:
            from dsops.export import rknn_convert, rknn_env

            python = rknn_env.resolve_python(cfg.rknn.env, cfg.rknn.python)
            toolkit = rknn_env.probe(python)
            rk = out / RKNN_NAME
            t = time.monotonic()
            res = rknn_convert.convert(cfg.rknn, python, fp32, rk, [c.array for c in calib], work / "rknn",
                                       [e.array for e in evalp],
                                       [evalp[held[0]].array] if cfg.rknn.accuracy_analysis else [])
            log(f"export: RKNN INT8 {rk} ({_mb(rk):.2f} MB, toolkit {res.toolkit_version}, "
                f"{time.monotonic() - t:.1f} s with simulation)")
            (out / "rknn").mkdir(exist_ok=True)
            shutil.copyfile(res.log, out / "rknn" / "convert.log")
            if res.analysis_dir and (res.analysis_dir / "error_analysis.txt").is_file():
                shutil.copyfile(res.analysis_dir / "error_analysis.txt", out / "rknn" / "error_analysis.txt")
            # the simulator runs inside the toolkit's environment; its outputs get the rknn head's post-processing
            m, cosine["rknn"], rknn_dets = _score(((im, res.load_outputs(i)) for i, im in enumerate(evalp)),
                                                  fp32_backend, evals, classes, post, ref, names)
            quantization["rknn"] = {**res.settings, "toolkit_version": res.toolkit_version,
                                    "calibration_images": len(calib)}
            if cfg.rknn.keep_float == "head":
                quantization["rknn"]["float_part"] = float_part
            others.append(Row(f"RKNN INT8 {cfg.rknn.target_platform} (simulator)", RKNN_NAME, 100 * m["mAP50"],
                              100 * m["mAP50_95"], size_mb=_mb(rk), latency_ms=None,
                              latency_note="(simulator; time on the board)",
                              min_cosine=min_cosine(cosine["rknn"]),
                              extra={"simulator_s": res.timings_s.get("inference")},
                              d_mAP50_ci=_interval(evals, dets, rknn_dets, classes, cfg)))
            artefacts["rknn"] = _artefact(rk, out)
    finally:
        if tmp_owner:
            tmp_owner.cleanup()

    rows = rows_with_deltas(rows_fp32, others)
    failures, inconclusive = gate(rows, cfg.max_map50_drop)
    low_cos = [f"{backend}: {name} cosine {v['cosine']:.4f} < {cfg.min_cosine}"
               for backend, per in cosine.items() for name, v in per.items()
               if checked(v) and v["cosine"] < cfg.min_cosine]
    table = format_table(rows, len(evals), cfg.eval_split)
    doc = _manifest(cfg, weights, run_dir, meta, manifest_path, manifest, calib, evals, held, evalp, rows, cosine,
                    quantization, artefacts, toolkit, failures, inconclusive + low_cos, time.monotonic() - t_start)
    doc["gate"]["inconclusive"] = inconclusive
    validate(doc, "export-manifest")
    atomic_write_json(out / "export.json", doc)
    from dsops.export.card import model_card

    atomic_write_text(out / "MODEL_CARD.md", model_card(doc))
    return ExportReport(doc, table, failures, out)


def _float_part(fp32: Path) -> dict:
    """What keep_float 'head' keeps in float, and its share of the model's weights and compute."""
    import onnx

    from dsops.export.graph import conv_share, head_tail

    proto = onnx.load(str(fp32))
    tail = head_tail(proto)
    return {"nodes": len(tail.nodes), **conv_share(proto, tail.convs)}


def _interval(evals, reference: dict, other: dict, classes, cfg: ExportConfig) -> list[float] | None:
    """[low, high] of the paired bootstrap ΔmAP50 (points), or None when switched off."""
    if not cfg.bootstrap_resamples:
        return None
    from dsops.evaluate.bootstrap import paired_delta_map50

    r = paired_delta_map50(evals, reference, other, len(classes), resamples=cfg.bootstrap_resamples,
                           level=cfg.ci_level)
    return [round(r["low"], 2), round(r["high"], 2)]


def _run(backend, images: list[PreparedImage]):
    """Yield (image, the backend's raw outputs) for each prepared image."""
    for im in images:
        yield im, backend.run(im.load_nhwc())


def _latency(model: Path, image: PreparedImage, runs: int) -> float:
    """Median ms of one ONNX Runtime inference at one thread (the portable model's figure in the table)."""
    from dsops.inference import OnnxBackend, latency_ms

    return latency_ms(OnnxBackend(model, threads=1), image.load_nhwc()[0], runs)


def _score(outputs, backend, evals, classes, post, ref: dict, names) -> tuple[dict, dict, dict]:
    """(image, raw outputs) in evaluation order, post-processed as ``backend``'s head -> (metrics, per-output
    cosine vs the FP32 ``ref`` images, detections per image key)."""
    from dsops.evaluate import evaluate

    acc = CosineAccumulator(names)
    dets = {}
    for i, (im, outs) in enumerate(outputs):
        outs = [np.asarray(o, dtype=np.float32) for o in outs]
        dets[im.key] = backend.postprocess(outs, 0, im.lb, **post)
        if i in ref:
            acc.add(ref[i], outs)
    return evaluate(evals, dets, classes, subsets=False), acc.result(), dets


def _mb(p: Path) -> float:
    return p.stat().st_size / 1e6


def _artefact(p: Path, out: Path) -> dict:
    return {"path": str(p.relative_to(out)), "sha256": sha256_file(p), "bytes": p.stat().st_size}


def _manifest(cfg, weights, run_dir, meta, manifest_path, manifest, calib: list[PreparedImage], evals, held, evalp,
              rows, cosine, quantization, artefacts, toolkit, failures, low_cos, seconds) -> dict:
    from dsops.core.provenance import code_version, package_versions, split_hashes

    run_record = None
    if run_dir and (run_dir / "run.json").is_file():
        import json

        run_record = json.loads((run_dir / "run.json").read_text(encoding="utf-8"))
    source = {"weights": str(Path(weights).resolve()), "weights_sha256": sha256_file(weights),
              "run_dir": str(run_dir.resolve()) if run_dir else None,
              "model": (meta.get("model_config") or {}).get("name"), "epoch": meta.get("epoch"),
              "names": list(meta.get("names") or manifest.classes),
              "trained_on": ({"manifest_sha256": run_record["manifest"]["sha256"], "splits": run_record["splits"]}
                             if run_record else None)}
    dataset = {"manifest": str(Path(manifest_path).resolve()), "name": manifest.name,
               "sha256": manifest.content_hash(), "version": manifest.version, "splits": split_hashes(manifest)}
    warnings = list(low_cos)
    if run_record and run_record["manifest"]["sha256"] != dataset["sha256"]:
        warnings.append("the manifest differs from the one the model was trained on (see source.trained_on)")
    versions = package_versions()
    return {
        "kind": KIND, "schema_version": SCHEMA_VERSION,
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "seconds": round(seconds, 1),
        "code": code_version(), "source": source, "dataset": dataset, "config": cfg.to_dict(),
        "calibration": {"split": cfg.calib.split, "count": len(calib), "seed": cfg.calib.seed,
                        "strategy": cfg.calib.strategy,
                        "coverage": calibration.describe([s for s in manifest.samples
                                                          if s.key in {c.key for c in calib}], manifest, cfg.imgsz),
                        "images": [{"key": c.key, "image": c.image, "sha256": c.sha256} for c in calib]},
        "evaluation": {"split": cfg.eval_split, "images": len(evals), "limit": cfg.eval_limit,
                       "keys_sha256": sha256_json(sorted(s.key for s in evals)),
                       "cosine_images": [evalp[i].key for i in held], "conf": cfg.conf, "iou": cfg.iou},
        "artefacts": artefacts,
        "toolkits": {"onnxruntime": versions.get("onnxruntime"), "onnx": versions.get("onnx"),
                     "torch": versions.get("torch"), "numpy": versions.get("numpy"),
                     "rknn_env": toolkit or None},
        "quantization": quantization,
        "results": [r.to_dict() for r in rows],
        "cosine": cosine,
        "gate": {"max_map50_drop": cfg.max_map50_drop, "passed": not failures, "failures": failures,
                 "rule": GATE_RULE},
        "warnings": warnings,
    }
