"""The training configuration: one dataclass, defaults = the paper's (ADG-YOLO, Drones 2025, 9, 707, Sec. 4.1; its
500-epoch schedule makes ``optimizer: auto`` pick its SGD),
validated against ``schemas/train-config.schema.json`` and saved into every checkpoint and the run record."""
from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

from dsops.core.errors import UsageError
from dsops.core.schema import load_config, validate

PRECISIONS = ("auto", "fp32", "bf16", "fp16")  # the schema's enum; the CLI's --precision choices


@dataclass
class TrainConfig:
    # model and data
    model: str = "adg-yolo"
    scale: str | None = None
    weights: str | None = None         # start from this checkpoint's EMA weights (fine-tuning); same network
    imgsz: int | None = None           # None: the recipe's (paper: 640; budget: from the data's box sizes)
    train_split: str = "train"
    val_split: str = "val"
    subset: str | None = None          # train / validate on one subset only ("custom" | "generalization")
    max_train_images: int | None = None  # first N training samples (benchmarks, quick runs)
    augment: str | None = None         # pipeline YAML; None = pipelines/augment/default.yaml
    mosaic: float = 1.0                # probability of a 4-image mosaic per training image
    close_mosaic: int | None = None    # mosaic off for the last N epochs; None: the recipe's (paper: 10)
    cache: bool | None = None          # keep decoded, resized images in RAM; None (auto): when they fit in a quarter
                                       # of the free memory (the same numbers either way, only faster)
    exclude_unreviewed: bool = False   # leave out images whose pre-labels nobody reviewed (dsops prelabel): their
                                       # untouched model boxes (and missed drones) would be trained on as truth
    # schedule
    recipe: str = "auto"               # fills the schedule keys left unset (dsops.train.schedule): "paper" (the
                                       # paper's, GPU-sized), "budget" (fits time_budget), "auto": budget when
                                       # time_budget is set, else paper
    epochs: int = 500
    time_budget: float | None = None   # seconds: train as many epochs as fit (re-estimated after each; epochs moves)
    batch: int = 16                    # global batch (split over DDP ranks)
    nbs: int | None = None             # nominal batch: gradients accumulate to it, weight decay scales with it;
                                       # None: the recipe's (paper: 64; budget: batch, a step every batch)
    optimizer: str = "auto"            # "auto" | "SGD" | "AdamW"; auto: AdamW (lr fitted to the class count) for runs
                                       # of <= 10000 optimizer steps, SGD (the paper's recipe) above (dsops.train.optim)
    lr0: float = 0.01
    lrf: float = 0.01                  # final lr = lr0 * lrf, linear decay
    momentum: float = 0.937
    nesterov: bool = True
    weight_decay: float = 5e-4         # on conv / linear weights only (not BN, not biases)
    warmup_epochs: float | None = None  # None: the recipe's (paper: 3; budget: a tenth of the epochs that fit)
    warmup_momentum: float = 0.8
    warmup_bias_lr: float = 0.1
    clip_grad: float = 10.0            # max gradient norm
    # loss
    box: float = 7.5
    cls: float = 0.5
    dfl: float = 1.5
    topk: int = 10
    # EMA
    ema_decay: float = 0.9999
    ema_tau: float = 2000.0
    # execution
    device: str = "auto"               # "auto" | "cpu" | "cuda" | "cuda:N"
    precision: str = "auto"            # one of PRECISIONS; auto: bf16 (fp16 AMP before Ampere) on CUDA; on the CPU
                                       # bf16 with AMX or AVX512_BF16, else fp32
    channels_last: bool | None = None  # None: on with bf16/fp16; fp32 on the CPU: the layout a probe measures faster
    workers: int | None = None         # loader processes; None (auto): 0 on the CPU (the network's threads own every
                                       # core: a worker only takes time from them), 2 on CUDA
    threads: int | None = None         # torch intra-op threads (None: all cores of this process)
    seed: int = 0
    deterministic: bool | None = None  # None: true on the CPU (exact resume), false on CUDA (cudnn.benchmark)
    sync_bn: bool | None = None        # DDP: BatchNorm over all ranks; None: on below 8 images per rank
    dist_timeout: float = 3600.0       # DDP: seconds any collective may wait (others wait while rank 0 validates)
    allocator: str = "auto"            # "auto": on the CPU, glibc malloc keeps freed memory for the next step (no
                                       # page faults re-fetching it); "system": malloc as the process has it
    compile: bool = False              # torch.compile the train step: ~20 % faster in bf16 on AMX only (not kept
                                       # in a results file; Zen 5: benchmarks/results/train-compile-*.json)
    # validation
    val_interval: int = 1              # validate every N epochs (always after the last)
    val_conf: float = 0.001
    val_iou: float = 0.7
    plots: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict, file: str | None = None) -> "TrainConfig":
        validate(d, "train-config", file=file)
        return cls(**d)

    @classmethod
    def from_yaml(cls, path) -> "TrainConfig":
        return cls.from_dict(load_config(path, "train-config") or {}, file=str(path))

    def replace(self, **changes) -> "TrainConfig":
        changes = {k: v for k, v in changes.items() if v is not None}
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise UsageError(f"unknown training options {sorted(unknown)}", fix="see schemas/train-config.schema.json")
        return TrainConfig.from_dict({**self.to_dict(), **changes})
