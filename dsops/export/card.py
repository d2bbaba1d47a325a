"""The model card (MODEL_CARD.md) written beside the exported models, rendered from export.json alone."""
from __future__ import annotations

from dsops.export.accuracy import Row, markdown_table


def model_card(doc: dict) -> str:
    src, ds, cal, ev, cfg = doc["source"], doc["dataset"], doc["calibration"], doc["evaluation"], doc["config"]
    rows = [Row(**r) for r in doc["results"]]
    gate = doc["gate"]
    lines = [
        f"# Model card: {src['model']} for the RK3588S NPU",
        "",
        f"Exported by dsops {doc['code'].get('dsops')} (commit {doc['code'].get('git_commit') or 'unknown'}) on "
        f"{doc['created']}. Classes: {', '.join(src['names'])}. Input: 1x3x{cfg['imgsz']}x{cfg['imgsz']} RGB, "
        "letterboxed with gray 114 (dsops.inference.letterbox); the NPU model takes uint8 and divides by 255 itself "
        "(mean 0, std 255); the ONNX models take float32 in [0, 1].",
        "",
        "## Files",
        "",
        "| file | bytes | sha256 |",
        "|---|---:|---|",
    ]
    for a in doc["artefacts"].values():
        lines.append(f"| {a['path']} | {a['bytes']} | `{a['sha256']}` |")
    lines += [
        "",
        "## Accuracy",
        "",
        f"{ev['images']} images of the `{ev['split']}` split"
        + (f" (a seeded subset, limit {ev['limit']}, seed {cal['seed']})" if ev["limit"] else "")
        + f", conf {ev['conf']}, NMS IoU {ev['iou']}. mAP in points (COCO protocol); Δ against ONNX FP32. "
          "Latency: median of single-thread runs on the exporting host's CPU; the RKNN row ran in the toolkit's "
          "host simulator, so its time says nothing about the board.",
        "",
        markdown_table(rows),
        "",
        f"Gate: INT8 may lose at most {gate['max_map50_drop']:.2f} mAP50 points: "
        + ("**passed**." if gate["passed"] else "**FAILED** — " + "; ".join(gate["failures"]))
        + (f" Rule: {gate['rule']}." if gate.get("rule") else "")
        + "".join(f" Inconclusive: {w}." for w in gate.get("inconclusive", [])),
        "",
        f"The 95 % interval of ΔmAP50 is a paired bootstrap over the {ev['images']} images ({cfg.get('bootstrap_resamples')} "
        "resamples, the same draw for FP32 and INT8): how far the difference could move with another draw of test "
        "images of this kind.",
        "",
        "Per-output cosine similarity against ONNX Runtime FP32 on held-out (non-calibration) images "
        f"({len(ev['cosine_images'])}). A *silent* output stayed below 1/255 in FP32 on every one of them (e.g. a "
        "coarse-stride score map on images without large objects): INT8 rounds it to zero, as it should, and its "
        "cosine says nothing, so it is left out of the check. An *unscored* box output belongs to a level whose "
        "class scores are silent: no box of it is ever kept, so its cosine is shown and left out of the check too.",
        "",
        "| output | " + " | ".join(doc["cosine"]) + " |",
        "|---|" + "---:|" * len(doc["cosine"]),
    ]
    if doc["cosine"]:
        names = list(next(iter(doc["cosine"].values())))
        for n in names:
            lines.append(f"| {n} | " + " | ".join(
                f"silent (FP32 max {per[n]['fp32_max_abs']:.1e})" if per[n]["silent"]
                else f"{per[n]['cosine']:.4f} (worst {per[n]['worst_image']:.4f})"
                + (", unscored" if per[n].get("unscored") else "") for per in doc["cosine"].values())
                + " |")
    q = doc["quantization"]
    lines += ["", "## Quantization", ""]
    if "onnxruntime" in q:
        o = q["onnxruntime"]
        lines.append(f"- ONNX Runtime: static {o['format']}, per-channel {o['weights']} weights, {o['activations']} "
                     f"activations, {o['calibration']} calibration, opset {o['opset']}. "
                     + ("Each SiLU runs in float on its convolution's dequantized output and is rounded once, at "
                        "its output (as the NPU fuses Conv+SiLU). " if o.get("silu") == "float" else "")
                     + _float_part(o, "float32"))
    if "rknn" in q:
        r = q["rknn"]
        lines.append(f"- RKNN Toolkit {r['toolkit_version']}: target {r['target_platform']}, {r['quantized_dtype']}, "
                     f"{r['quantized_method']}-wise, algorithm {r['quantized_algorithm']}, "
                     f"hybrid {'auto' if r.get('auto_hybrid') else 'off'}, optimization level "
                     f"{r['optimization_level']}, mean {r['mean_values']}, std {r['std_values']}. "
                     + _float_part(r, "float16"))
    tk = doc["toolkits"]
    lines.append(f"- Versions: onnxruntime {tk['onnxruntime']}, onnx {tk['onnx']}, torch {tk['torch']}, numpy "
                 f"{tk['numpy']}" + (f"; RKNN env: rknn-toolkit2 {tk['rknn_env'].get('rknn-toolkit2')}, numpy "
                                     f"{tk['rknn_env'].get('numpy')}, onnx {tk['rknn_env'].get('onnx')}, python "
                                     f"{tk['rknn_env'].get('python')}" if tk.get("rknn_env") else ""))
    lines += [
        "",
        "## Calibration",
        "",
        f"{cal['count']} images from the `{cal['split']}` split, {cal['strategy']} draw, seed {cal['seed']} "
        f"(coverage: {cal['coverage']}). The same letterboxed uint8 arrays calibrated both INT8 models.",
        "",
        "| # | image | sha256 |",
        "|---:|---|---|",
    ]
    lines += [f"| {i} | {c['key']} | `{c['sha256']}` |" for i, c in enumerate(cal["images"])]
    lines += [
        "",
        "## Provenance",
        "",
        f"- Weights: `{src['weights']}` (sha256 `{src['weights_sha256']}`), epoch {src['epoch']}"
        + (f", run `{src['run_dir']}`" if src["run_dir"] else "") + ".",
        f"- Dataset: {ds['name']} version {ds['version']} (`{ds['manifest']}`); splits: "
        + ", ".join(f"{k} {v['count']} images ({v['sha256'][:12]})" for k, v in ds["splits"].items()) + ".",
    ]
    if src.get("trained_on"):
        lines.append(f"- Trained on manifest {src['trained_on']['manifest_sha256'][:12]}.")
    if doc["warnings"]:
        lines += ["", "## Warnings", ""] + [f"- {w}" for w in doc["warnings"]]
    lines += [
        "",
        "## Running it on the board",
        "",
        "On the RK3588S (aarch64, `pip install rknn-toolkit-lite2` and the matching `librknnrt.so`):",
        "",
        "```",
        f"python -m dsops.inference.rknn_lite {doc['artefacts'].get('rknn', {}).get('path', 'model.rknn')} image.jpg",
        "```",
        "",
        "`dsops.inference.rknn_lite` needs only numpy, OpenCV, rknn-toolkit-lite2 and dsops' numpy-only inference package.",
        "",
    ]
    return "\n".join(lines)


def _float_part(q: dict, dtype: str) -> str:
    f = q.get("float_part")
    if not f:
        return "Every node is INT8."
    return (f"Kept in {dtype}: the last convolution of each box and class branch of the head and the sigmoid / sum "
            f"after it ({f['convs']} convolutions, {f['nodes']} nodes), {100 * f['weights_share']:.1f} % of the "
            f"convolution weights and {100 * f['macs_share']:.1f} % of their multiply-accumulates: the cost in size "
            "and compute against an all-INT8 model.")
