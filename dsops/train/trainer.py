"""The training loop: ``Trainer(cfg, manifest, run_dir).fit()``; ``resume=True`` continues a run from last.pt.

Reproducibility: the model is initialised from ``seed``; every training item is a function of (seed, epoch,
index) (see dsops.data.dataset); checkpoints are written at epoch ends with the raw and EMA weights, optimizer,
scheduler and every RNG state. Resuming a killed run therefore redoes the interrupted epoch exactly, and on CPU with
``deterministic: true`` ends with the same weights as a run that was never interrupted.
"""
from __future__ import annotations

import contextlib
import math
import multiprocessing
import os
import random
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from dsops.augment import build_compose, load_pipeline
from dsops.augment.pipeline import serialize
from dsops.core.cpus import available_memory, cpu_info, describe_cpu, usable_cores
from dsops.core.device import autocast, resolve_device, resolve_precision
from dsops.core.errors import DataError, UsageError
from dsops.core.io import atomic_write_json, atomic_write_text, jsonable
from dsops.core.malloc import keep_freed_memory, restore_defaults
from dsops.core.manifest import Manifest
from dsops.core.progress import progress_bar
from dsops.data import DetectionDataset, build_loader
from dsops.data.dataset import decoded_bytes
from dsops.evaluate.metrics import confusion_matrix, evaluate, fitness, pr_at_max_f1
from dsops.inference import TorchBackend, predict
from dsops.train import distributed as D
from dsops.train import plots
from dsops.models.checkpoint import read_checkpoint, save_checkpoint
from dsops.train.rng import rng_state, set_rng_state
from dsops.train import schedule
from dsops.train.config import TrainConfig
from dsops.train.ema import ModelEMA, unwrap
from dsops.train.loss import DetectionLoss, LossGains
from dsops.train.optim import OptimizerChoice, build_optimizer, lr_factor, resolve_optimizer, warmup
from dsops.core.provenance import code_version, package_versions, split_hashes
from dsops.train.record import read_results, write_results


CACHE_RAM_SHARE = 0.25    # cache: auto keeps the decoded images in RAM when they fit in this share of the free memory
                          # (the rest: the network, validation, the loader's prefetched batches, the user's other work)
SYNC_BN_BELOW = 8         # per-GPU batch under which BatchNorm statistics get noisy enough to hurt (sync_bn: auto)
CUDA_WORKERS = 2          # workers: auto on a GPU (the loader runs on host cores the network does not use)
REPORT_EVERY_S = 1.0      # the progress text reads the device at most this often
CHECK_EVERY = 50          # steps between finite-loss checks: a device read (+ under DDP an all-reduce), same step
                          # on every rank, so all of them stop together instead of some waiting for the others


def resolve_deterministic(deterministic: bool | None, device: torch.device) -> bool:
    """None (auto): deterministic on the CPU (exact resume), cuDNN autotuning (``cudnn.benchmark``) on CUDA."""
    return device.type != "cuda" if deterministic is None else bool(deterministic)


def resolve_sync_bn(sync_bn: bool | None, local_batch: int, world: int) -> tuple[bool, str | None]:
    """-> (use SyncBatchNorm, a warning or None). None (auto): on under DDP when a rank's share of the global batch
    is below SYNC_BN_BELOW images; an explicit false there is kept, with a warning."""
    if world <= 1:
        return False, None
    if sync_bn is None:
        return local_batch < SYNC_BN_BELOW, None
    if not sync_bn and local_batch < SYNC_BN_BELOW:
        return False, (f"warning: sync_bn is off and each of the {world} processes normalises BatchNorm over "
                       f"{local_batch} images; below {SYNC_BN_BELOW} the statistics get noisy (set sync_bn: true, "
                       f"or leave it unset for auto)")
    return bool(sync_bn), None


def resolve_workers(workers: int | None, device: torch.device) -> tuple[int, str | None]:
    """-> (loader worker processes, a log line or None). None (auto): none on the CPU, where torch's threads already
    take every core, so a worker's image work only preempts them (2-core AMD EPYC, DroneNet 400 images at 320 px:
    cached 16.8 img/s with none against 14.0 with 2; benchmarks/results/train-workers-amd-epyc.json); CUDA_WORKERS on
    a GPU, whose host cores are free."""
    if workers is not None:
        return workers, None
    if device.type == "cpu":
        return 0, "workers: auto, 0 on the CPU (images are prepared between steps; workers: N overrides)"
    return CUDA_WORKERS, None


def resolve_cache(cache: bool | None, need: int, copies: int, available: int | None) -> tuple[bool, str | None]:
    """-> (keep the decoded training images in RAM, a log line or None). None (auto): on when ``copies`` of the
    ``need`` bytes fit in CACHE_RAM_SHARE of the ``available`` memory. The cache holds exactly what decoding gives,
    so either way the run computes the same numbers; it only saves the decode of every image each epoch (on 2 CPU
    cores, DroneNet at 320 px: 209 -> 65 ms of loader work per batch of 16; training 14.2 -> 16.8 img/s;
    benchmarks/results/train-workers-amd-epyc.json)."""
    size = f"{need / 2 ** 20:.0f} MB of resized images" + (f" x {copies} copies" if copies > 1 else "")
    if cache is not None:
        if cache and available is not None and need * copies > available:
            return True, (f"warning: cache: true holds {size}, more than the {available / 2 ** 30:.1f} GB of memory "
                          "available: expect swapping (set cache: false)")
        return bool(cache), None
    if available is None:
        return False, "cache: auto, off: this system does not say how much memory is free (set cache: true to cache)"
    room = f"{CACHE_RAM_SHARE:.0%} of the {available / 2 ** 30:.1f} GB available"
    if need * copies <= CACHE_RAM_SHARE * available:
        return True, f"cache: auto, on: {size} fit in {room}"
    return False, f"cache: auto, off: {size} do not fit in {room} (cache: true forces it)"


def seed_everything(seed: int, deterministic: bool, device: torch.device) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    if device.type == "cuda":
        # deterministic: fixed cuDNN algorithms; else cuDNN times each conv shape once and keeps the fastest
        # (the input size is fixed, so that search is paid in the first steps only).
        torch.backends.cudnn.benchmark = not deterministic
        torch.backends.cudnn.deterministic = deterministic
        if deterministic:
            os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    # both ways: a second run in the same process must not inherit the first one's setting.
    # warn_only: a few CUDA kernels (e.g. upsample backward) have no deterministic variant; CPU ones do.
    torch.use_deterministic_algorithms(deterministic, warn_only=device.type == "cuda")


def load_scaler_state(scaler: torch.amp.GradScaler, state: dict) -> None:
    """Restore the fp16 loss scale. An empty state comes from a disabled scaler (the run so far was bf16 / fp32, e.g.
    started on a CPU or an Ampere GPU and resumed on a V100 where auto picks fp16): scaling then starts afresh."""
    if scaler.is_enabled() and state:
        scaler.load_state_dict(state)


def process_threads(threads: int | None, local_world: int) -> int:
    """torch threads per process: the cores this process may use, shared by the processes of its node."""
    return threads or max(1, usable_cores() // max(local_world, 1))


class Trainer:
    def __init__(self, cfg: TrainConfig, manifest_path: str | os.PathLike, run_dir: str | os.PathLike, *,
                 resume: bool = False, progress: bool = True,
                 on_checkpoint: Callable[[int, int], None] | None = None):
        self.run_dir = Path(run_dir)
        self.on_checkpoint = on_checkpoint  # (epoch, epochs) once last.pt holds that epoch: `dsops run` records it
        self.manifest_path = Path(manifest_path)
        self.resume_ckpt = None
        if resume:
            last = self.run_dir / "last.pt"
            if not last.is_file():
                raise UsageError("nothing to resume", file=str(last), fix="start the run without --resume")
            self.resume_ckpt = read_checkpoint(last)
            cfg = TrainConfig.from_dict(self.resume_ckpt["train_config"])
        elif (self.run_dir / "last.pt").exists():
            raise UsageError("run folder already holds a run", file=str(self.run_dir),
                             fix="pass --resume to continue it, or choose a new --out folder")
        self.cfg, self.progress = cfg, progress
        self.weights_from = None
        self.recipe = schedule.resolve_recipe(cfg.recipe, cfg.time_budget)
        self.chosen: dict[str, dict] = {}   # schedule keys the recipe filled: {key: {value, rule}}
        self.estimate: schedule.Estimate | None = None
        self.notes: list[str] = []  # logged when the run starts
        self.dist, self.device = D.init_distributed(resolve_device(cfg.device), cfg.dist_timeout)
        if cfg.batch % self.dist.world:
            raise UsageError(f"batch {cfg.batch} does not split over {self.dist.world} processes",
                             fix="choose a global batch that is a multiple of the process count")
        recorded = self.resume_ckpt["run"].get("precision") if self.resume_ckpt is not None else None
        self.precision = resolve_precision(cfg.precision, self.device, recorded)
        if recorded is not None and self.precision != recorded:
            self.notes.append(f"resumed a {recorded} run in {self.precision}")
        self.deterministic = resolve_deterministic(cfg.deterministic, self.device)
        torch.set_num_threads(process_threads(cfg.threads, self.dist.local_world))
        self.allocator = (keep_freed_memory(cfg.allocator) if self.device.type == "cpu"
                          else {"retain_freed": False, "reason": f"training on {self.device.type}"})
        if self.allocator["retain_freed"]:
            self.notes.append(f"allocator: {self.allocator['allocator']} malloc keeps freed memory for the next step "
                              "(mmap off, no heap trim; `allocator: system` leaves it alone)")
        elif self.device.type == "cpu":
            self.notes.append(f"allocator: malloc left as it is: {self.allocator['reason']}")
        seed_everything(cfg.seed, self.deterministic, self.device)
        self._setup_data()
        self._setup_model()
        self.rows: list[dict] = []
        self.start_epoch, self.best_fitness, self.elapsed = 0, -1.0, 0.0
        if self.resume_ckpt is not None:
            self._restore(self.resume_ckpt)

    # --- setup ----------------------------------------------------------------------------------------------
    def _setup_data(self) -> None:
        cfg = self.cfg
        self.manifest = Manifest.read(self.manifest_path)
        self.names = list(self.manifest.classes)
        train = self.manifest.select(split=cfg.train_split, subset=cfg.subset)
        if cfg.max_train_images:
            train = train[: cfg.max_train_images]
        self.val_samples = self.manifest.select(split=cfg.val_split, subset=cfg.subset)
        if cfg.exclude_unreviewed:  # pre-labelled images nobody reviewed: neither trained on nor scored against
            from dsops.ingest.origins import unreviewed

            train = [s for s in train if not unreviewed(s)]
            self.val_samples = [s for s in self.val_samples if not unreviewed(s)]
        if not train:
            raise DataError(f"manifest has no samples in split {cfg.train_split!r}"
                            + (f" of subset {cfg.subset!r}" if cfg.subset else ""), file=str(self.manifest_path),
                            fix=f"split it: `dsops split {self.manifest_path} -o SPLIT.jsonl`, then train on "
                                "SPLIT.jsonl (or set train_split)")
        if cfg.imgsz is None:  # in place, like epochs under a time budget: checkpoints and resumes see the value
            cfg.imgsz, rule = ((schedule.PAPER["imgsz"], "the paper's") if self.recipe == "paper"
                               else schedule.auto_imgsz(train))
            self.chosen["imgsz"] = {"value": cfg.imgsz, "rule": rule}
        if len(train) < cfg.batch and (self.dist.enabled or cfg.compile):
            # DDP: a rank without a batch would skip the collectives the others wait in, and the job would hang;
            # compile drops the ragged batch, which would leave no batch at all.
            raise DataError(f"the {cfg.train_split!r} split has {len(train)} images, fewer than the global batch "
                            f"{cfg.batch}" + (f" over {self.dist.world} processes" if self.dist.enabled else ""),
                            file=str(self.manifest_path),
                            fix=f"set batch <= {len(train)} (a multiple of the process count), or add images")
        self.pipeline = load_pipeline(cfg.augment)
        self.compose = build_compose(self.pipeline, seed=cfg.seed)
        # Loader workers forked from this process share its cache; other start methods pickle a copy into each.
        # (Asked without fixing the start method as a side effect: the user may still set it.)
        start = multiprocessing.get_start_method(allow_none=True) or multiprocessing.get_all_start_methods()[0]
        self.workers, note = resolve_workers(cfg.workers, self.device)
        if note:
            self.notes.append(note)
        copies = self.dist.local_world * (1 + (self.workers if start != "fork" else 0))
        cache, note = resolve_cache(cfg.cache, decoded_bytes(train, cfg.imgsz), copies, available_memory())
        if note:
            self.notes.append(note)
        self.train_set = DetectionDataset(self.manifest, train, cfg.imgsz, augment=True, pipeline=self.compose,
                                          mosaic=cfg.mosaic, seed=cfg.seed, cache=cache)
        # Every rank caches the whole split: its images change every epoch (one global permutation dealt round-robin)
        # and mosaic draws partners from all of them, so a shard would not cover what a rank reads. RAM: x ranks/node.
        self.cache_bytes = self.train_set.fill_cache(progress=self.progress and self.dist.main)
        if self.cache_bytes and self.dist.local_world > 1 and note is None:
            self.notes.append(f"cache: {self.cache_bytes / 2 ** 20:.0f} MB in each of the {self.dist.local_world} "
                              f"processes on this node ({self.dist.local_world * self.cache_bytes / 2 ** 30:.1f} GB)")
        self.local_batch = cfg.batch // self.dist.world
        # compile: a batch of another size would trigger a second (minutes-long) compilation, so drop the ragged one
        self.loader = build_loader(self.train_set, batch=self.local_batch, workers=self.workers, shuffle=True,
                                   seed=cfg.seed, rank=self.dist.rank, world=self.dist.world, drop_last=cfg.compile,
                                   pin_memory=self.device.type == "cuda")

    def _setup_model(self) -> None:
        from dsops.models import build_model

        cfg = self.cfg
        model = build_model(cfg.model, nc=len(self.names), scale=cfg.scale).to(self.device)
        if cfg.weights and self.resume_ckpt is None:
            self._load_weights(model, Path(cfg.weights))
        self._choose_layout(model)
        if self.channels_last:
            model = model.to(memory_format=torch.channels_last)
        self.model_config = model.config.to_dict()
        self.params = sum(p.numel() for p in model.parameters())
        self.ema = ModelEMA(model, cfg.ema_decay, cfg.ema_tau)
        self.sync_bn, warning = resolve_sync_bn(cfg.sync_bn, self.local_batch, self.dist.world)
        if warning:
            self.notes.append(warning)
        if self.sync_bn:  # after the EMA copy: the EMA and saved weights stay BatchNorm2d
            from dsops.train.sync_bn import convert_sync_batchnorm  # torch's SyncBatchNorm has CUDA kernels only

            model = (nn.SyncBatchNorm.convert_sync_batchnorm(model) if self.device.type == "cuda"
                     else convert_sync_batchnorm(model))
        self.model = self.ddp = model
        if self.dist.enabled:
            self.model = self.ddp = nn.parallel.DistributedDataParallel(
                model, device_ids=[self.device.index] if self.device.type == "cuda" else None)
        if cfg.compile:  # fuses BatchNorm + SiLU and the other memory-bound steps (train step only; EMA stays eager)
            self.model = torch.compile(self.model)
        self._plan_schedule(model)
        self.accumulate = max(round(cfg.nbs / cfg.batch), 1)
        wd = cfg.weight_decay * cfg.batch * self.accumulate / cfg.nbs
        recorded = self.resume_ckpt["run"].get("optimizer") if self.resume_ckpt is not None else None
        self.optim = (OptimizerChoice(**recorded) if recorded  # a resume keeps what auto chose when the run began
                      else resolve_optimizer(cfg, len(self.train_set), len(self.names)))
        # lr0 / momentum / bias warm-up as chosen; the schedule keeps reading self.cfg (a time budget moves epochs)
        self.optim_cfg = self.optim.apply(cfg)
        self.optimizer = build_optimizer(unwrap(self.model), self.optim_cfg, wd)
        self.lf = lr_factor(cfg)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lr_lambda=self.lf)
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.precision == "fp16")
        self.loss_fn = DetectionLoss(len(self.names), unwrap(self.model).stride.tolist(), unwrap(self.model).reg_max,
                                     LossGains(cfg.box, cfg.cls, cfg.dfl), topk=cfg.topk).to(self.device)

    def _plan_schedule(self, model: nn.Module) -> None:
        """Time the real network (fresh runs), fit epochs to a time budget, fill the recipe's schedule keys the
        config left unset, and say what the whole run will take."""
        cfg = self.cfg
        if self.resume_ckpt is None:
            # every rank times its share (SyncBatchNorm's forward and backward are collectives: one rank alone
            # would wait for the others forever); the main rank's time stands for all
            step_s = D.broadcast_object(schedule.measure_step(
                model, cfg.imgsz, self.local_batch, self.device, self.precision, self.channels_last), self.dist)
            self.estimate = schedule.Estimate(step_s, self.local_batch, math.ceil(len(self.train_set) / cfg.batch),
                                              len(self.val_samples), cfg.val_interval)
            if cfg.time_budget:
                cfg.epochs = self.estimate.epochs_within(cfg.time_budget)
        keys = (schedule.budget_schedule(cfg.epochs, cfg.batch) if self.recipe == "budget"
                else {k: v for k, v in schedule.PAPER.items() if k != "imgsz"})
        for key, value in keys.items():
            if getattr(cfg, key) is None:
                setattr(cfg, key, value)
                self.chosen[key] = {"value": value, "rule": f"the {self.recipe} recipe"}

    def _estimate_line(self) -> str:
        e, cfg = self.estimate, self.cfg
        line = (f"estimate: {cfg.epochs} epochs of {e.steps_per_epoch} steps, "
                f"{schedule.fmt_duration(e.epoch_s)} an epoch"
                + (f" + {schedule.fmt_duration(e.val_s)} validation every {cfg.val_interval}" if e.val_images else "")
                + f" = {schedule.fmt_duration(e.run_s(cfg.epochs))} (a timed fwd+bwd of {e.step_images} images: "
                  f"{e.step_s:.2f} s)")
        if cfg.time_budget and e.run_s(cfg.epochs) > 1.1 * cfg.time_budget:  # the one epoch a run always takes
            return line + (f"; one epoch is more than the time budget of {schedule.fmt_duration(cfg.time_budget)}: "
                           f"give a larger --time-budget, or fewer images (--max-train-images) or a smaller --imgsz")
        if cfg.time_budget:
            return line + f"; fits the time budget of {schedule.fmt_duration(cfg.time_budget)}"
        return line + "; --time-budget SECONDS fits the run to a time instead"

    def _choose_layout(self, model: nn.Module) -> None:
        from dsops.train.layout import cached_choice, resolve_channels_last

        recorded = self.resume_ckpt["run"].get("channels_last") if self.resume_ckpt is not None else None
        probe = (lambda: cached_choice(model, model.config.to_dict(), self.cfg.imgsz, self.local_batch)
                 ) if self.dist.main else (lambda: (False, None))
        choice = resolve_channels_last(self.cfg.channels_last, self.precision, self.device, recorded, probe)
        # every rank trains in the layout rank 0 measured (DDP's gradient buckets follow the parameters' strides)
        self.channels_last, self.layout_probe = D.broadcast_object(choice, self.dist)
        if self.layout_probe:
            p = self.layout_probe
            self.notes.append(f"layout: channels_last {'on' if self.channels_last else 'off'} (fwd+bwd of {p['batch']} "
                              f"images: NCHW {p['nchw_s']:.2f} s, channels_last {p['channels_last_s']:.2f} s"
                              + (f"; measured earlier, kept in {p['cached']}" if "cached" in p else "") + ")")
            if "cache_error" in p:
                self.notes.append(f"warning: layout choice not cached ({p['cache_error']})")

    def _load_weights(self, model: nn.Module, path: Path) -> None:
        ckpt = read_checkpoint(path)
        if ckpt["model_config"] != model.config.to_dict() or list(ckpt["names"]) != self.names:
            raise UsageError(f"weights are a {ckpt['model_config'].get('name')} for classes {ckpt['names']}, this run "
                             f"trains a {model.config.name} for {self.names}", file=str(path),
                             fix="fine-tune from a checkpoint of the same model and class list")
        model.load_state_dict(ckpt["model"])
        self.weights_from = {"path": str(path.resolve()), "epoch": int(ckpt["epoch"]),
                             "manifest_sha256": ckpt["run"]["manifest_sha256"]}

    def _restore(self, ckpt: dict) -> None:
        unwrap(self.model).load_state_dict(ckpt["train_model"])
        self.ema.load_state_dict(ckpt["ema"], ckpt["model"])
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        load_scaler_state(self.scaler, ckpt["scaler"])
        self.loader.generator.set_state(ckpt["rng"]["loader"])
        set_rng_state(ckpt["rng"])
        self.start_epoch = int(ckpt["epoch"]) + 1
        self.weights_from = ckpt["run"].get("weights_from")  # run.json is rewritten: keep where the run began
        self.best_fitness = float(ckpt["best_fitness"])
        self.elapsed = float(ckpt.get("elapsed", 0.0))
        self.rows = [r for r in read_results(self.run_dir / "results.csv") if r["epoch"] <= ckpt["epoch"]]
        record = self.run_dir / "run.json"
        if self.manifest.content_hash() != ckpt["run"]["manifest_sha256"]:
            raise DataError("the manifest changed since this run started", file=str(self.manifest_path),
                            fix=f"resume with the manifest recorded in {record}, or start a new run")

    # --- the loop -------------------------------------------------------------------------------------------
    def fit(self) -> dict:
        try:
            return self._fit()
        finally:
            if self.allocator["retain_freed"]:
                restore_defaults()

    def _fit(self) -> dict:
        cfg = self.cfg
        self.started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        if self.dist.main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self._write_record()
        self.log(f"training {cfg.model} ({self.params / 1e6:.2f} M params) on {len(self.train_set)} images, "
                 f"val {len(self.val_samples)}, imgsz {cfg.imgsz}, batch {cfg.batch} x {self.dist.world} proc, "
                 f"{self.device} {self.precision}{' channels_last' if self.channels_last else ''}"
                 f"{'' if self.device.type == 'cuda' else f' on {describe_cpu()}'}"
                 f"{' compiled' if cfg.compile else ''}"
                 f"{f', {self.cache_bytes / 2 ** 20:.0f} MB cached' if self.cache_bytes else ''}, "
                 f"epochs {self.start_epoch}..{cfg.epochs - 1}, {self.optim.name} lr0 {self.optim.lr0:g} "
                 f"({self.optim.rule})")
        for note in self.notes:
            self.log(note)
        if self.chosen:
            self.log(f"recipe {self.recipe}: " + ", ".join(f"{k} {v['value']} ({v['rule']})"
                                                           for k, v in self.chosen.items()))
        if self.estimate is not None:
            self.log(self._estimate_line())
        if not self.val_samples:
            self.log(f"warning: no {cfg.val_split!r} images: nothing is validated and best.pt is the last epoch's "
                     f"weights, not the best one's. `dsops split` carves a val split by default: split the manifest "
                     f"again, or set val_split")
        # a resume of a run whose epochs are all done trains nothing: its summary is the last checkpoint's metrics
        metrics = dict(self.resume_ckpt.get("metrics") or {}) if self.resume_ckpt is not None else {}
        t_start = time.time() - self.elapsed  # a resumed run's budget counts the time its earlier part took
        t_here = time.time()
        epoch = self.start_epoch
        while epoch < cfg.epochs:  # (a time budget moves cfg.epochs)
            t0 = time.time()
            losses, img_s = self.train_one_epoch(epoch)
            if cfg.time_budget:
                self.fit_epochs_to_budget(epoch, time.time() - t_start)
            last = epoch == cfg.epochs - 1
            metrics = {}
            if self.dist.main and self.val_samples and ((epoch + 1) % cfg.val_interval == 0 or last):
                metrics = self.validate(final=last)
            fit = fitness(metrics) if metrics else None
            row = {"epoch": epoch, "time": time.time() - t0, "train/box": losses[0], "train/cls": losses[1],
                   "train/dfl": losses[2], **{f"lr/pg{j}": g["lr"] for j, g in enumerate(self.optimizer.param_groups)},
                   "metrics/precision": metrics.get("precision"), "metrics/recall": metrics.get("recall"),
                   "metrics/mAP50": metrics.get("mAP50"), "metrics/mAP50-95": metrics.get("mAP50_95"),
                   "fitness": fit, "img_s": img_s}
            self.scheduler.step()
            if self.dist.main:
                self.rows.append(row)
                write_results(self.run_dir / "results.csv", self.rows)
                is_best = fit is not None and fit > self.best_fitness
                if is_best:
                    self.best_fitness = fit
                self.elapsed = time.time() - t_start
                self.save(epoch, metrics, is_best or (not self.val_samples and last))
                if self.on_checkpoint is not None:
                    self.on_checkpoint(epoch, cfg.epochs)
                eta = (time.time() - t_here) / (epoch + 1 - self.start_epoch) * (cfg.epochs - epoch - 1)
                self.log(f"{_epoch_line(row, cfg.epochs)}  eta {schedule.fmt_duration(eta)}")
            D.barrier(self.dist)
            epoch += 1
        if self.dist.main and cfg.time_budget:
            self._write_record()  # the budget moved cfg.epochs: run.json states the epochs the run trained
        if self.dist.main and cfg.plots:
            plots.plot_results(self.rows, self.run_dir / "results.png")
            plots.plot_labels(self.train_set.samples, self.names, self.run_dir / "labels.png")
        summary = {"run": str(self.run_dir), "epochs": cfg.epochs, "best_fitness": self.best_fitness,
                   "final": {k: metrics.get(k) for k in ("mAP50", "mAP50_95", "precision", "recall")},
                   "img_s": self.rows[-1]["img_s"] if self.rows else None, "precision": self.precision}
        D.cleanup(self.dist)
        return summary

    def fit_epochs_to_budget(self, epoch: int, elapsed: float) -> None:
        """``time_budget``: after each epoch, as many epochs as fit in the budget at the mean epoch time so far
        (validation included), at least one more than done; the lr schedule and close_mosaic follow the new count.
        Rank 0 decides, so every rank stops at the same epoch."""
        per_epoch = elapsed / (epoch + 1)
        epochs = D.broadcast_object(max(epoch + 1, int(self.cfg.time_budget / per_epoch)), self.dist)
        if epochs != self.cfg.epochs:
            self.log(f"time budget {self.cfg.time_budget:.0f} s at {per_epoch:.1f} s an epoch: {epochs} epochs")
            self.cfg.epochs = epochs  # in place: the schedule (lr_factor) reads cfg.epochs, and checkpoints save it

    def train_one_epoch(self, epoch: int) -> tuple[list[float], float]:
        cfg, model = self.cfg, self.model
        model.train()
        mosaic_on = epoch < cfg.epochs - cfg.close_mosaic
        self.train_set.set_epoch(epoch, mosaic_on=mosaic_on)
        self.loader.sampler.set_epoch(epoch)
        nb = len(self.loader)
        # the paper's recipe keeps Ultralytics' floor of 100 warm-up steps; a budget run on a small folder may have
        # fewer steps than that in all, so its warm-up is the share of epochs the recipe chose and nothing more
        floor = 100 if self.recipe == "paper" else 1
        warmup_iters = max(round(cfg.warmup_epochs * nb), floor) if cfg.warmup_epochs > 0 else 0
        mean = torch.zeros(3, device=self.device)
        show = self.progress and self.dist.main
        # a bar on a terminal; in a log file a line a minute instead of carriage returns (the epoch line follows)
        bar = progress_bar(self.loader, total=nb, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", enabled=show)
        self.optimizer.zero_grad(set_to_none=True)
        seen, t0 = 0, time.time()
        finite = torch.ones((), dtype=torch.bool, device=self.device)  # stays on the device: no read per step
        next_report = t0 + REPORT_EVERY_S
        for i, (images, targets, _) in enumerate(bar):
            it = i + nb * epoch
            if it <= warmup_iters:
                warmup(self.optimizer, self.optim_cfg, it, warmup_iters, epoch, self.lf)
            x = images.to(self.device, non_blocking=True).float().div_(255.0)
            if self.channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            step = (i + 1) % self.accumulate == 0 or i == nb - 1
            # DDP all-reduces gradients in every backward unless told not to: once per optimizer step is enough
            with self.ddp.no_sync() if self.dist.enabled and not step else contextlib.nullcontext():
                with autocast(self.device, self.precision):
                    feats = model(x)
                all_sum = (lambda t: D.all_reduce_sum(t, self.dist)) if self.dist.enabled else None
                # targets stay on the CPU: the loss sizes its padded targets there (see pad_targets)
                loss, parts = self.loss_fn(feats, targets, world=self.dist.world, all_sum=all_sum)
                if self.dist.enabled:
                    loss = loss * self.dist.world  # DDP averages gradients over ranks; the loss is a sum over them
                self.scaler.scale(loss).backward()
            if step:
                self.optimizer_step()
            mean = (mean * i + parts) / (i + 1)
            finite &= torch.isfinite(parts).all()
            seen += len(images) * self.dist.world
            if (i + 1) % CHECK_EVERY == 0 or i == nb - 1:
                self._check_finite(finite, parts, epoch, i)
            if show and time.time() >= next_report:  # one read a second, not one a step
                next_report = time.time() + REPORT_EVERY_S
                m = mean.tolist()
                bar.set_postfix(box=f"{m[0]:.3f}", cls=f"{m[1]:.3f}", dfl=f"{m[2]:.3f}",
                                img_s=f"{seen / (time.time() - t0):.1f}")
        mean = D.all_reduce_sum(mean, self.dist)  # each rank holds its share of the global batch's loss
        return mean.tolist(), seen / max(time.time() - t0, 1e-9)

    def _check_finite(self, finite: torch.Tensor, parts: torch.Tensor, epoch: int, i: int) -> None:
        """Raise, don't train on (the run stays resumable from last.pt), on every rank when any saw a bad loss."""
        bad = D.all_reduce_sum((~finite).float(), self.dist)
        if bad.item() > 0:
            raise FloatingPointError(f"loss became non-finite by batch {i} of epoch {epoch} (now {parts.tolist()}"
                                     f"{' on this rank' if self.dist.enabled else ''}); lower lr0 or use precision "
                                     "fp32")

    def optimizer_step(self) -> None:
        self.scaler.unscale_(self.optimizer)
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), max_norm=self.cfg.clip_grad)
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.optimizer.zero_grad(set_to_none=True)
        self.ema.update(self.model)

    def validate(self, final: bool = False) -> dict:
        """EMA weights through the deployment path (letterbox, decoded head, shared NMS), COCO metrics."""
        backend = TorchBackend(self.ema.module, names=self.names, imgsz=self.cfg.imgsz, device=self.device,
                               precision=self.precision, channels_last=self.channels_last)
        preds = predict(backend, self.manifest, self.val_samples, conf=self.cfg.val_conf, iou=self.cfg.val_iou,
                        batch=max(self.local_batch * 2, 1))
        metrics = evaluate(self.val_samples, preds, self.names, subsets=True)
        if final and self.cfg.plots:
            pr = pr_at_max_f1(self.val_samples, preds, len(self.names))
            plots.plot_pr(pr["curves"], self.names, self.run_dir / "pr_curve.png")
            cm = confusion_matrix(self.val_samples, preds, len(self.names), conf=pr["conf"])
            plots.plot_confusion(cm, self.names, self.run_dir / "confusion_matrix.png")
        return metrics

    # --- artefacts ------------------------------------------------------------------------------------------
    def save(self, epoch: int, metrics: dict, is_best: bool) -> None:
        rng = rng_state()
        rng["loader"] = self.loader.generator.get_state()
        ckpt = {"model_config": self.model_config, "model": self.ema.module.state_dict(), "names": self.names,
                "epoch": epoch, "train_config": self.cfg.to_dict(),
                "train_model": unwrap(self.model).state_dict(), "optimizer": self.optimizer.state_dict(),
                "scheduler": self.scheduler.state_dict(), "scaler": self.scaler.state_dict(),
                "ema": self.ema.state_dict(), "rng": rng, "best_fitness": self.best_fitness, "elapsed": self.elapsed,
                "metrics": jsonable(metrics), "run": self.record_summary()}
        # best.pt first: a resume starts from last.pt, so a kill between the two writes must not leave a best.pt
        # older than the best_fitness last.pt carries (the resumed run would never write it again)
        if is_best:
            save_checkpoint(self.run_dir / "best.pt", ckpt)
        save_checkpoint(self.run_dir / "last.pt", ckpt)

    def record_summary(self) -> dict:
        return {"manifest_sha256": self.manifest.content_hash(), "precision": self.precision,
                "channels_last": self.channels_last, "device": str(self.device), "world_size": self.dist.world,
                "weights_from": self.weights_from, "optimizer": self.optim.to_dict()}

    def _write_record(self) -> None:
        import yaml

        record = {
            "kind": "dsops.run", "schema_version": 1, "config": self.cfg.to_dict(),
            "model_config": self.model_config, "params": self.params, "classes": self.names,
            "manifest": {"path": str(self.manifest_path.resolve()),
                         "relative_path": Path(os.path.relpath(self.manifest_path.resolve(),
                                                               self.run_dir.resolve())).as_posix(),
                         "name": self.manifest.name, "sha256": self.manifest.content_hash(),
                         "version": self.manifest.version},
            "splits": split_hashes(self.manifest), "train_images": len(self.train_set),
            "val_images": len(self.val_samples),
            "augment": {"source": self.pipeline.source, "pipeline": self.pipeline.to_dict(),
                        "seed": self.cfg.seed, "albumentations": serialize(self.compose)},
            "optimizer": self.optim.to_dict(),
            "schedule": {"recipe": self.recipe, "chosen": self.chosen,
                         "estimate": self.estimate.to_dict() if self.estimate is not None else None},
            "execution": {"device": str(self.device), "device_name": _device_name(self.device),
                          "cpu": cpu_info(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
                          "precision": self.precision, "channels_last": self.channels_last,
                          "channels_last_probe": self.layout_probe,
                          "threads": torch.get_num_threads(), "world_size": self.dist.world,
                          "workers": self.workers, "accumulate": self.accumulate, "compile": self.cfg.compile,
                          "allocator": self.allocator, "cache": self.train_set.cached,
                          "cache_mb": round(self.cache_bytes / 2 ** 20, 1),
                          "deterministic": self.deterministic, "sync_bn": self.sync_bn},
            "seed": self.cfg.seed, "versions": package_versions(), "code": code_version(),
            "started": self.started,
            "resumed_from_epoch": self.start_epoch if self.resume_ckpt is not None else None,
            "weights_from": self.weights_from,
        }
        atomic_write_json(self.run_dir / "run.json", record)
        atomic_write_text(self.run_dir / "augment.yaml", yaml.safe_dump(self.pipeline.to_dict(), sort_keys=False))
        atomic_write_text(self.run_dir / "train-config.yaml", yaml.safe_dump(self.cfg.to_dict(), sort_keys=False))

    def log(self, line: str) -> None:
        if not self.dist.main:
            return
        print(line, flush=True)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with open(self.run_dir / "train.log", "a", encoding="utf-8") as f:
            f.write(line + "\n")


def _device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    import platform

    return platform.processor() or platform.machine()


def _epoch_line(r: dict, epochs: int) -> str:
    m = ""
    if r["metrics/mAP50"] is not None:
        m = (f"  P {r['metrics/precision']:.3f} R {r['metrics/recall']:.3f} mAP50 {r['metrics/mAP50']:.3f} "
             f"mAP50-95 {r['metrics/mAP50-95']:.3f}")
    return (f"epoch {int(r['epoch']) + 1}/{epochs}  box {r['train/box']:.3f} cls {r['train/cls']:.3f} "
            f"dfl {r['train/dfl']:.3f}  lr {r['lr/pg1']:.5f}  {r['img_s']:.1f} img/s  {r['time']:.0f}s{m}")


def train(cfg: TrainConfig, manifest: str | os.PathLike, run_dir: str | os.PathLike, *, resume: bool = False,
          progress: bool = True, on_checkpoint: Callable[[int, int], None] | None = None) -> dict:
    return Trainer(cfg, manifest, run_dir, resume=resume, progress=progress, on_checkpoint=on_checkpoint).fit()
