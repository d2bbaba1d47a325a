"""`dsops export onnx` (FP32 ONNX of a checkpoint) and `dsops export int8` (ORT INT8 + RKNN INT8 with a gate)."""
from __future__ import annotations

import sys
from pathlib import Path

from dsops.commands._common import add_head_arg, add_json_flag, add_split_arg, emit, merge_flags
from dsops.core.errors import UsageError

NAME = "export"
HELP = "export a trained model: FP32 ONNX, or INT8 for ONNX Runtime and the RK3588S NPU (with an accuracy gate)"
DESCRIPTION = """Export a trained model.

  dsops export onnx runs/adg/best.pt -o adg.onnx --imgsz 640 --head rknn
  dsops export int8 runs/adg --manifest data/dronenet.jsonl -o exports/adg

`int8` writes model-fp32.onnx, model-int8.onnx (ONNX Runtime QDQ) and model-rk3588-int8.rknn, evaluates all three
on the same test images (the RKNN model in RKNN Toolkit 2's host simulator), prints one table, and writes
export.json and MODEL_CARD.md. The RKNN step needs the isolated toolkit environment: `dsops rknn setup` once (or
--no-rknn).

Default recipe: per-channel INT8 weights, 8-bit activations calibrated (min-max) on 20 validation images drawn
to cover classes, box sizes and brightness (--calib-strategy stratified; on five trained models it kept all 30
draws within 0.5 mAP50 point of FP32, where the paper's random draw, --calib-strategy random, missed once by 0.52).
ONNX Runtime: each SiLU runs in float on the dequantized convolution output and is rounded once, at its output,
as the NPU's fused Conv+SiLU is (--ort-silu float); ORT's own default rounds the pre-activation, the sigmoid and
the product, which (with every other node in INT8 too) cost the one fully trained fp32 model measured 5.3-5.6
mAP50 points and half-trained ones under 1 (benchmarks/results/int8_recipes-amd-epyc.json, recipe all-int8).
Both backends: the last convolution of each box and class branch of the head, and the sigmoid / sum after it,
stay in float (--ort-keep-float / --rknn-keep-float head: 6 convolutions, under 1 % of the weights and 2 % of the
compute of ADG-YOLO).

The gate: ΔmAP50 of each INT8 model against FP32 comes with a paired bootstrap interval over the test images
(--bootstrap resamples, 95 %). An INT8 model fails, and the command exits 1, when it loses more than
--max-map50-drop mAP50 points AND the interval excludes zero; a loss over the limit whose interval reaches zero is
not told apart from the draw of test images: it passes with a warning to evaluate on more images.
"""


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="export_command", metavar="FORMAT", required=True)

    p = sub.add_parser("onnx", help="FP32 ONNX of a checkpoint (rknn or decoded head)")
    p.add_argument("weights", type=Path, help="a .pt written by `dsops train`, or its run folder")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .onnx file to write")
    p.add_argument("--imgsz", type=int, default=640, help="static square input side (default 640)")
    add_head_arg(p)
    p.add_argument("--opset", type=int, default=19)
    add_json_flag(p)
    p.set_defaults(_sub=_run_onnx)

    q = sub.add_parser("int8", help="ORT INT8 + RKNN INT8 for the RK3588S, evaluated against FP32, gated on mAP50",
                       description=DESCRIPTION, formatter_class=parser.formatter_class)
    q.add_argument("run", type=Path, help="a run folder written by `dsops train` (its best.pt) or a .pt file")
    q.add_argument("--manifest", type=Path, required=True, help="the split manifest (calibration and test images)")
    q.add_argument("-o", "--output", type=Path, required=True, help="export folder to write")
    q.add_argument("--config", type=Path, help="export settings YAML (schemas/stage-export.schema.json); "
                                               "flags below override it")
    q.add_argument("--imgsz", type=int, help="static square input side (default: the size the model was trained at)")
    g = q.add_argument_group("calibration")
    g.add_argument("--calib-count", type=int, help="calibration images (default 20)")
    g.add_argument("--calib-seed", type=int, help="seed of the draw (default 0)")
    g.add_argument("--calib-strategy", choices=("random", "stratified"),
                   help="stratified (default): each image the one whose class, box size and brightness are "
                        "least represented so far, ties in the seed's order; random: a seeded random draw, as "
                        "the paper")
    add_split_arg(g, "--calib-split", help="default val")
    g = q.add_argument_group("ONNX Runtime INT8")
    g.add_argument("--no-ort", action="store_true", help="skip the ONNX Runtime INT8 model")
    g.add_argument("--ort-calibration", choices=("minmax", "percentile", "entropy"),
                   help="minmax (default): each tensor's full range over the calibration images; percentile: "
                        "clipped at ort.percentile of the export config (default 99.999); entropy: the range of "
                        "least KL divergence (2048 histogram bins searched down to 128)")
    g.add_argument("--ort-keep-float", choices=("head", "none"),
                   help="head (default): the head's last convolutions stay float; none: quantize every node")
    g.add_argument("--ort-silu", choices=("float", "int8"),
                   help="float (default): each SiLU rounded once, at its output, as the NPU fuses it; int8: ORT's "
                        "default (pre-activation, sigmoid and product rounded)")
    g = q.add_argument_group("RKNN INT8")
    g.add_argument("--no-rknn", action="store_true", help="skip the RKNN model (no toolkit environment needed)")
    g.add_argument("--rknn-algorithm", choices=("normal", "mmse", "kl_divergence"), help="default normal")
    g.add_argument("--rknn-hybrid", choices=("off", "auto"), help="auto: keep sensitive layers in float16")
    g.add_argument("--rknn-keep-float", choices=("head", "none"),
                   help="head (default): the head's last convolutions run in float16 (hybrid quantization)")
    g.add_argument("--rknn-env", help="the toolkit environment (default: dsops-rknn-env in the venv dsops runs from, or $DSOPS_RKNN_ENV)")
    g.add_argument("--rknn-python", help="an interpreter that already has rknn-toolkit2")
    g.add_argument("--rknn-timeout", type=int, help="seconds the conversion may take (default 1800)")
    g.add_argument("--rknn-analysis", action="store_true",
                   help="also run the toolkit's per-layer accuracy_analysis (rknn/error_analysis.txt)")
    g = q.add_argument_group("evaluation and gate")
    add_split_arg(g, "--eval-split", help="default test, or val where the manifest has none (calibration images "
                                          "are never evaluated on)")
    g.add_argument("--eval-limit", type=int, help="evaluate a seeded subset of N images (stated in the table)")
    g.add_argument("--max-map50-drop", type=float, help="mAP50 points INT8 may lose (default 1.0; see the gate above)")
    g.add_argument("--bootstrap", type=int, metavar="N",
                   help="bootstrap resamples for the ΔmAP50 interval (default 1000; 0: judge the point value alone)")
    add_json_flag(q)
    q.set_defaults(_sub=_run_int8)


def run(args) -> int:
    return args._sub(args)


def _run_onnx(args) -> int:
    from dsops.inference import resolve_weights
    from dsops.models import export_onnx
    from dsops.models.checkpoint import load_model

    weights = resolve_weights(args.weights).weights
    model, meta = load_model(weights)
    path = export_onnx(model, args.output, args.imgsz, head=args.head, opset=args.opset, names=meta.get("names"))
    size = path.stat().st_size
    emit(args, {"onnx": str(path), "bytes": size, "head": args.head, "imgsz": args.imgsz},
         f"wrote {path} ({size / 1e6:.2f} MB, {args.head} head, {args.imgsz}x{args.imgsz}, opset {args.opset})")
    return 0


# the flags that override the config file: the argparse dest where it is the config key, else (key path, dest)
FLAG_KEYS = (
    "imgsz", ("calib.count", "calib_count"), ("calib.seed", "calib_seed"), ("calib.strategy", "calib_strategy"),
    ("calib.split", "calib_split"), ("ort.calibration", "ort_calibration"), ("ort.keep_float", "ort_keep_float"),
    ("ort.silu", "ort_silu"), ("rknn.keep_float", "rknn_keep_float"), ("rknn.algorithm", "rknn_algorithm"),
    ("rknn.hybrid", "rknn_hybrid"), ("rknn.env", "rknn_env"), ("rknn.python", "rknn_python"),
    ("rknn.timeout_s", "rknn_timeout"), "eval_split", "eval_limit", "max_map50_drop",
    ("bootstrap_resamples", "bootstrap"),
)


def config_from_args(args):
    """The config file (if any) with the flags laid over it, as an ExportConfig."""
    from dsops.core.schema import load_config, validate
    from dsops.export.config import ExportConfig

    d = merge_flags(load_config(args.config, "stage-export") if args.config else None, args, FLAG_KEYS)
    for section, flag in (("ort", "no_ort"), ("rknn", "no_rknn")):
        if getattr(args, flag):
            d.setdefault(section, {})["enabled"] = False
    if args.rknn_analysis:
        d.setdefault("rknn", {})["accuracy_analysis"] = True
    validate(d, "stage-export", file=args.config)
    return ExportConfig.from_dict(d)


def _run_int8(args) -> int:
    from dsops.export.int8 import export_int8

    cfg = config_from_args(args)
    if args.output.exists() and not args.output.is_dir():
        raise UsageError("output exists and is not a folder", file=str(args.output), fix="pass a folder path")
    log = (lambda line: print(line, file=sys.stderr)) if args.json else print
    report = export_int8(args.run, args.manifest, args.output, cfg, log=log)
    summary = [report.table, "", f"wrote {args.output}/export.json and MODEL_CARD.md"]
    if report.manifest["warnings"]:
        summary += [f"warning: {w}" for w in report.manifest["warnings"]]
    emit(args, report.manifest, "\n".join(summary))
    if report.failures:
        print("dsops export: error: accuracy gate failed:\n  " + "\n  ".join(report.failures) + "\n"
              "  next: rerun with --rknn-analysis for the toolkit's per-layer accuracy_analysis "
              f"({args.output}/rknn/error_analysis.txt shows where the error enters), then try "
              "--rknn-algorithm mmse, --rknn-hybrid auto, another --calib-seed or --ort-calibration "
              "percentile", file=sys.stderr)
        return 1
    return 0
