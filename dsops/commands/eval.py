"""`dsops eval`: COCO mAP, P/R at max F1, per class and subset, speed, params, GFLOPs of a run or checkpoint."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, add_precision_arg, add_split_arg, add_subset_arg, emit

NAME = "eval"
HELP = "evaluate a run or checkpoint on a split: mAP50, mAP50-95, P, R per class and subset, speed, GFLOPs"
DESCRIPTION = """\
Predict the split through the deployment path (letterbox, decoded head, NMS at conf 0.001 / IoU 0.7) and score
it with the COCO protocol (faster-coco-eval). Writes eval-SPLIT.json (schemas/eval-report.schema.json),
eval-SPLIT.md and predictions.jsonl (for `dsops view --predictions RUN`) into the run folder.

examples:
  dsops eval runs/adg --split test
  dsops eval runs/adg/best.pt --manifest data/split.jsonl --split test --subset generalization --json
"""


def add_arguments(p) -> None:
    p.add_argument("target", metavar="RUN|WEIGHTS", help="run folder (uses best.pt) or a .pt checkpoint")
    p.add_argument("--manifest", help="split manifest (default: the one the run trained on)")
    add_split_arg(p, help="split to score (default: test, else val where the manifest has no test)")
    add_subset_arg(p)
    p.add_argument("--imgsz", type=int, help="default: the training imgsz")
    p.add_argument("--conf", type=float, default=0.001)
    p.add_argument("--iou", type=float, default=0.7)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--device", default="auto")
    add_precision_arg(p, default="fp32")
    p.add_argument("--out", help="folder for the report files (default: the run folder)")
    add_json_flag(p)


def run(args) -> int:
    from dsops.evaluate.report import markdown
    from dsops.evaluate.run import evaluate_weights

    r = evaluate_weights(args.target, manifest=args.manifest, split=args.split, subset=args.subset,
                         imgsz=args.imgsz, conf=args.conf, iou=args.iou, batch=args.batch, device=args.device,
                         precision=args.precision, out_dir=args.out or "run", progress=not args.json)
    emit(args, r, markdown(r))
    return 0
