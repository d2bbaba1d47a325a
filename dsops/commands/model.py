"""`dsops model`: list the networks, summarise one (params, GFLOPs, per-layer table), export one with random
weights to ONNX (for NPU pipeline checks before training)."""
from __future__ import annotations

from pathlib import Path

from dsops.commands._common import add_head_arg, add_json_flag, emit
from dsops.core.errors import UsageError

NAME = "model"
HELP = "list, summarise (params, GFLOPs, layers) and export the detection networks"
DESCRIPTION = """Detection networks: yolo11n, adg-yolo (the paper's), its ablations adg-yolo-c3ghost and
adg-yolo-adown, and yolov8n; other scales by suffix (yolo11s, yolov8m, adg-yolo-s).

GFLOPs = 2 x multiply-accumulates of the BN-fused model, counted like the reference (convolutions, linear
layers, avg-pool and upsampling modules; attention matmuls only in the "with attention" figure).

examples:
  dsops model list
  dsops model info adg-yolo --nc 4
  dsops model info runs/adg/best.pt --imgsz 320
  dsops model onnx adg-yolo --nc 4 --imgsz 640 --head rknn -o adg-random.onnx
  dsops model yaml adg-yolo --nc 1 -o adg-yolo.yaml     # the same network as a YAML Ultralytics' YOLO() builds
"""


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="model_command", metavar="ACTION", required=True)

    p = sub.add_parser("list", help="every network with params and GFLOPs")
    p.add_argument("--nc", type=int, default=4, help="number of classes (default 4)")
    p.add_argument("--imgsz", type=int, default=640, help="input side for GFLOPs (default 640)")
    add_json_flag(p)
    p.set_defaults(_sub=_run_list)

    p = sub.add_parser("info", help="params (unfused/fused), GFLOPs and a per-layer table")
    p.add_argument("name", help="a model name (adg-yolo, yolo11s, ...) or a .pt checkpoint")
    p.add_argument("--nc", type=int, default=4, help="number of classes for a model name (default 4)")
    p.add_argument("--scale", help="scale letter (n, s, m, l, x) instead of a name suffix")
    p.add_argument("--imgsz", type=int, default=640, help="input side (default 640)")
    add_json_flag(p)
    p.set_defaults(_sub=_run_info)

    p = sub.add_parser("onnx", help="ONNX of a freshly initialised network (checkpoints: `dsops export onnx`)")
    p.add_argument("name", help="a model name, e.g. adg-yolo")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .onnx file to write")
    p.add_argument("--nc", type=int, default=4, help="number of classes (default 4)")
    p.add_argument("--scale", help="scale letter instead of a name suffix")
    p.add_argument("--imgsz", type=int, default=640, help="static square input side (default 640)")
    add_head_arg(p)
    p.add_argument("--opset", type=int, default=19, help="ONNX opset, 13..19 (default 19)")
    p.add_argument("--seed", type=int, default=0, help="weight initialisation seed (default 0)")
    add_json_flag(p)
    p.set_defaults(_sub=_run_onnx)

    p = sub.add_parser("yaml", help="the network as a reference (Ultralytics) model YAML: same layers, same params")
    p.add_argument("name", help="a model name, e.g. adg-yolo")
    p.add_argument("-o", "--output", type=Path, required=True, help="the .yaml file to write")
    p.add_argument("--nc", type=int, default=4, help="number of classes (default 4)")
    p.add_argument("--scale", help="scale letter instead of a name suffix")
    add_json_flag(p)
    p.set_defaults(_sub=_run_yaml)


def run(args) -> int:
    return args._sub(args)


def _load(name: str, nc: int, scale: str | None):
    from dsops.models import build_model

    if name.endswith(".pt") or Path(name).is_file():
        from dsops.models.checkpoint import load_model

        model, _meta = load_model(name)
        return model
    if nc < 1:
        raise UsageError(f"--nc must be >= 1, got {nc}")
    return build_model(name, nc=nc, scale=scale)


def _check_imgsz(imgsz: int) -> None:
    if imgsz < 32 or imgsz % 32:
        raise UsageError(f"--imgsz {imgsz} is not a positive multiple of 32", fix="e.g. --imgsz 640 or 320")


def _run_list(args) -> int:
    import torch

    from dsops.models import available_models, build_model
    from dsops.models.flops import gflops, n_params

    _check_imgsz(args.imgsz)
    rows = []
    for name in available_models():
        with torch.device("meta"):  # counting needs shapes only
            m = build_model(name, nc=args.nc)
        rows.append({"name": name, "params": n_params(m), "gflops": round(gflops(m, args.imgsz), 2),
                     "head_style": m.config.head_style})
    base = next((r for r in rows if r["name"] == "yolo11n"), rows[0])
    lines = [f"{'model':<18} {'params':>11} {'GFLOPs':>7} {'vs yolo11n':>10}  head",
             *(f"{r['name']:<18} {r['params']:>11,} {r['gflops']:>7.2f} {r['gflops'] / base['gflops']:>9.2f}x  "
               f"{r['head_style']}" for r in rows),
             f"(nc={args.nc}, {args.imgsz}x{args.imgsz}; other scales by suffix: yolo11s, yolov8m, adg-yolo-s)"]
    emit(args, {"nc": args.nc, "imgsz": args.imgsz, "models": rows}, "\n".join(lines))
    return 0


def _run_info(args) -> int:
    from dsops.models.flops import summary

    _check_imgsz(args.imgsz)
    s = summary(_load(args.name, args.nc, args.scale), args.imgsz)
    lines = [f"{'#':>3} {'from':>12} {'n':>2} {'params':>10} {'GFLOPs':>8}  {'module':<16} output"]
    for r in s["table"]:
        shape = "x".join(str(d) for d in r["out_shape"][1:]) if r["out_shape"] else ""
        lines.append(f"{r['index']:>3} {r['source']:>12} {r['repeats']:>2} {r['params']:>10,} "
                     f"{2 * r['macs'] / 1e9:>8.3f}  {r['module']:<16} {shape}")
    lines += [
        f"{s['name']}: {s['layers']} layers, nc={s['nc']}, {s['imgsz'][0]}x{s['imgsz'][1]}, stride {s['stride']}, "
        f"head {s['head_style']}",
        f"params {s['params']:,} (fused {s['params_fused']:,}), GFLOPs {s['gflops']:.2f} "
        f"({s['gflops_with_attention']:.2f} with attention matmuls)",
    ]
    emit(args, s, "\n".join(lines))
    return 0


def _run_onnx(args) -> int:
    import torch

    from dsops.models import build_model, export_onnx

    _check_imgsz(args.imgsz)
    torch.manual_seed(args.seed)
    model = build_model(args.name, nc=args.nc, scale=args.scale)
    path = export_onnx(model, args.output, args.imgsz, head=args.head, opset=args.opset)
    size = path.stat().st_size
    emit(args, {"onnx": str(path), "bytes": size, "model": model.config.name, "head": args.head,
                "imgsz": args.imgsz, "opset": args.opset, "weights": f"random (seed {args.seed})"},
         f"wrote {path} ({size / 1e6:.2f} MB, {model.config.name}, random weights seed {args.seed}, "
         f"{args.head} head, {args.imgsz}x{args.imgsz}, opset {args.opset})")
    return 0


def _run_yaml(args) -> int:
    import yaml

    from dsops.core.io import atomic_write_text
    from dsops.models import reference_yaml, resolve

    doc = reference_yaml(args.name, args.nc, args.scale)
    family, scale = resolve(args.name, args.scale)
    head = f"# {family} scale {scale}, nc {args.nc}: written by `dsops model yaml` for the reference implementation\n"
    atomic_write_text(args.output, head + yaml.safe_dump(doc, sort_keys=False))
    emit(args, {"yaml": str(args.output), "family": family, "scale": scale, "nc": args.nc},
         f"wrote {args.output} ({family} scale {scale}, nc {args.nc}); e.g. ultralytics.YOLO({str(args.output)!r})")
    return 0
