"""`dsops train`: train a detector on a split manifest; a run folder with every artefact; --resume; torchrun."""
from __future__ import annotations

import argparse

from dsops.commands._common import add_json_flag, add_precision_arg, add_subset_arg, emit, flags_given

NAME = "train"
HELP = "train ADG-YOLO / YOLO11 / YOLOv8 on a split manifest (CPU, one GPU, or many through torchrun)"
DESCRIPTION = """\
Train on the manifest's train split, validate on its val split every epoch (COCO mAP through the deployment path),
and write a run folder: run.json (config, manifest and split hashes, augmentation pipeline, versions, device,
precision, seed), results.csv, last.pt / best.pt (fitness 0.1 mAP50 + 0.9 mAP50-95), train.log and plots.
Defaults are the paper's (schemas/train-config.schema.json); --config YAML and flags override them. Before epoch 1
the run times the network and prints what the whole schedule will take; every epoch line ends with its ETA.

Recipes fill the schedule keys you leave unset (imgsz, nbs, close_mosaic, warmup_epochs). paper: 640 px, nbs 64,
close_mosaic 10, 3 warm-up epochs, the paper's 500 epochs (a GPU's schedule: hours to days on a CPU). budget (what
--time-budget picks): ends within the budget with the best model it allows: the smallest input size that keeps
90 % of your boxes >= 12 px, an optimizer step every batch, mosaic-off and warm-up spans scaled to the epochs
that fit. --recipe paper --time-budget S keeps the paper's keys and only fits the epochs.

examples:
  dsops train data/split.jsonl --out runs/mine --time-budget 1800    # your own folder on a CPU: done in 30 min
  dsops train data/split.jsonl --out runs/adg --model adg-yolo --imgsz 320 --epochs 30
  dsops train data/split.jsonl --out runs/adg --config train.yaml
  dsops train data/split.jsonl --out runs/adg --resume          # continue a killed run
  torchrun --nproc_per_node 4 -m dsops train data/split.jsonl --out runs/adg --batch 64
"""


def add_arguments(p) -> None:
    p.add_argument("manifest", nargs="?", help="split manifest (.jsonl); with --resume, defaults to the run's")
    p.add_argument("--out", required=True, help="run folder to create (or to continue with --resume)")
    p.add_argument("--config", help="training config YAML (schemas/train-config.schema.json)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--model", help="adg-yolo | adg-yolo-c3ghost | adg-yolo-adown | yolo11n | yolov8n")
    p.add_argument("--scale")
    p.add_argument("--imgsz", type=int, help="input side (default: the recipe's; paper 640)")
    p.add_argument("--epochs", type=int)
    p.add_argument("--time-budget", type=float, dest="time_budget",
                   help="seconds of training, validation included: epochs become as many as fit (estimated before "
                        "epoch 1, re-estimated after each) and the recipe auto becomes budget")
    p.add_argument("--recipe", choices=("auto", "paper", "budget"),
                   help="what fills the unset schedule keys (default auto: budget with --time-budget, else paper)")
    p.add_argument("--batch", type=int, help="global batch size (split over torchrun processes)")
    p.add_argument("--lr0", type=float)
    p.add_argument("--workers", type=int)
    p.add_argument("--device", help="auto | cpu | cuda | cuda:N")
    p.add_argument("--threads", type=int, help="torch threads per process (default: all cores / processes)")
    add_precision_arg(p, help="default auto: bf16 on GPUs from compute capability 8.0 (fp16 below) and on CPUs "
                      "with AMX or AVX512_BF16, else fp32")
    p.add_argument("--augment", help="augmentation pipeline YAML (default pipelines/augment/default.yaml)")
    p.add_argument("--seed", type=int)
    p.add_argument("--max-train-images", type=int, dest="max_train_images")
    add_subset_arg(p)
    p.add_argument("--close-mosaic", type=int, dest="close_mosaic")
    p.add_argument("--weights", help="initialise from this checkpoint's weights (fine-tuning; same model and classes)")
    p.add_argument("--ram-cache", "--cache", dest="cache", action=argparse.BooleanOptionalAction, default=None,
                   help="keep decoded images in RAM, or not (config cache; default auto: when they fit in a quarter "
                        "of the free memory; --cache is the old spelling)")
    p.add_argument("--exclude-unreviewed", action="store_true", default=None, dest="exclude_unreviewed",
                   help="leave out images pre-labelled by `dsops prelabel` that nobody reviewed")
    p.add_argument("--allocator", choices=["auto", "system"],
                   help="auto (default): on the CPU, glibc malloc keeps freed memory for the next step instead of "
                        "faulting it in again; system: leave malloc as it is")
    p.add_argument("--compile", action="store_true", default=None,
                   help="torch.compile the train step: ~20%% faster in bf16 on an Intel AMX CPU after a compile of "
                        "minutes; slower on the AMD EPYC Zen 5 measured (fp32 and bf16), level on Zen 3 "
                        "(benchmarks/results/train-compile-*.json)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars (one line per epoch)")
    add_json_flag(p)


OVERRIDES = ("model", "scale", "imgsz", "epochs", "time_budget", "recipe", "batch", "lr0", "workers", "device", "threads", "precision", "augment", "seed",
             "max_train_images", "subset", "close_mosaic", "cache", "allocator", "compile", "weights", "exclude_unreviewed")


def run(args) -> int:
    import json
    from pathlib import Path

    from dsops.core.errors import UsageError
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    if args.resume:
        given = [*flags_given(args, OVERRIDES)] + (["config"] if args.config else [])
        if given:
            raise UsageError(f"--resume continues the run with its saved config; drop {', '.join(given)}",
                             fix="start a new run (new --out) to change settings")
        manifest = args.manifest or json.loads((Path(args.out) / "run.json").read_text())["manifest"]["path"]
        cfg = TrainConfig()
    else:
        if not args.manifest:
            raise UsageError("a manifest is required", fix="dsops train MANIFEST.jsonl --out RUN")
        cfg = TrainConfig.from_yaml(args.config) if args.config else TrainConfig()
        cfg = cfg.replace(**flags_given(args, OVERRIDES))
        manifest = args.manifest
    summary = train(cfg, manifest, args.out, resume=args.resume, progress=not args.no_progress)
    f = summary["final"]
    emit(args, summary, f"run {summary['run']}: mAP50 {_f(f['mAP50'])} mAP50-95 {_f(f['mAP50_95'])} "
                        f"P {_f(f['precision'])} R {_f(f['recall'])} ({summary['precision']}, "
                        f"{_f(summary['img_s'], 1)} img/s)")
    return 0


def _f(v, d: int = 3) -> str:
    return "—" if v is None else f"{v:.{d}f}"
