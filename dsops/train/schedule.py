"""The recipe a run trains with, and how long it will take.

Two recipes fill the schedule keys a config leaves unset (``imgsz``, ``nbs``, ``close_mosaic``,
``warmup_epochs``):

- ``paper``: the ADG-YOLO paper's (640 px, nominal batch 64, mosaic off for the last 10 epochs, 3 warm-up epochs),
  sized for a GPU and 500 epochs;
- ``budget``: a run that must end within ``time_budget`` seconds (a CPU, a first look at one's own folder): the
  smallest input size that keeps the data's small boxes detectable, an optimizer step every batch (a short run
  needs the steps), and mosaic-off / warm-up spans that are a share of the epochs that fit, not a fixed count.

``recipe: auto`` is ``budget`` when a time budget is set, else ``paper``. A key set in the config always wins.

The estimate times forward + backward of the real network on a copy (the run's weights and random streams stay
untouched), so the first line of a run can say what the whole schedule costs on this machine.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from dsops.core.device import autocast
from dsops.core.types import Sample

RECIPES = ("auto", "paper", "budget")
PAPER = {"imgsz": 640, "nbs": 64, "close_mosaic": 10, "warmup_epochs": 3.0}
IMGSZ_CHOICES = (320, 384, 448, 512, 576, 640)
# The budget recipe's input size keeps this share of the boxes at least MIN_BOX_PX on their shorter side: P3's
# stride-8 cells still find a drone of ~12 px; below that it is a blob of a few cells, whatever the schedule.
SMALL_BOX_QUANTILE = 0.1
MIN_BOX_PX = 12.0
# A measured fwd + bwd is most of a step: loss, assigner, optimizer, EMA and the loader add the rest. Against whole
# runs (benchmarks/results/own-data-*.json, 2-core AMD EPYC Zen 3, fp32): 524 s estimated for 3 epochs that took
# 492 s; with one thread each, two runs at once: 254 s an epoch estimated, 241-298 s taken.
STEP_OVERHEAD = 1.15
VAL_SHARE = 0.5     # validating an image (forward, NMS, matching) against training on it (forward + backward)
ESTIMATE_STEPS = 2  # timed steps after one untimed (oneDNN builds its primitives in the first)


@dataclass(frozen=True)
class Estimate:
    step_s: float        # one measured fwd + bwd of ``step_images`` images (a process's share of the batch)
    step_images: int
    steps_per_epoch: int
    val_images: int
    val_interval: int

    @property
    def epoch_s(self) -> float:
        return self.steps_per_epoch * self.step_s * STEP_OVERHEAD

    @property
    def val_s(self) -> float:
        return self.val_images * self.step_s / self.step_images * VAL_SHARE

    def run_s(self, epochs: int) -> float:
        return epochs * self.epoch_s + math.ceil(epochs / self.val_interval) * self.val_s

    def epochs_within(self, budget_s: float) -> int:
        return max(1, int(budget_s / (self.epoch_s + self.val_s / self.val_interval)))

    def to_dict(self) -> dict:
        return {"step_s": round(self.step_s, 4), "step_images": self.step_images,
                "steps_per_epoch": self.steps_per_epoch, "val_images": self.val_images,
                "epoch_s": round(self.epoch_s, 1), "val_s": round(self.val_s, 1)}


def resolve_recipe(recipe: str, time_budget: float | None) -> str:
    if recipe not in RECIPES:
        raise ValueError(f"recipe {recipe!r} is not one of {RECIPES}")
    if recipe == "auto":
        return "budget" if time_budget else "paper"
    return recipe


def auto_imgsz(samples: list[Sample]) -> tuple[int, str]:
    """-> (the smallest of IMGSZ_CHOICES at which SMALL_BOX_QUANTILE of the boxes stay >= MIN_BOX_PX on their
    shorter side after the letterbox, the reason). Capped at 640 (the paper's) and at the images' median long side
    rounded up to the stride: a larger input would only upscale them."""
    sides = np.array([min(b.width, b.height) / max(s.width, s.height) for s in samples for b in s.boxes])
    if not len(sides):
        return IMGSZ_CHOICES[0], "no boxes in the training split: the smallest size"
    median_side = float(np.median([max(s.width, s.height) for s in samples]))
    cap = min(IMGSZ_CHOICES[-1], max(IMGSZ_CHOICES[0], 32 * math.ceil(median_side / 32)))
    small = float(np.quantile(sides, SMALL_BOX_QUANTILE))  # as a share of the image's long side
    for size in IMGSZ_CHOICES:
        if size >= cap:
            return cap, (f"{SMALL_BOX_QUANTILE:.0%} of the boxes are under {small * cap:.0f} px at {cap} px, "
                         f"the images' own size (median long side {median_side:.0f} px) or the paper's 640")
        if small * size >= MIN_BOX_PX:
            return size, (f"{SMALL_BOX_QUANTILE:.0%} of the boxes are under {small * size:.0f} px at {size} px: "
                          f"the smallest size keeping them >= {MIN_BOX_PX:.0f} px")
    raise AssertionError("unreachable: the cap is at most the last choice")


def budget_schedule(epochs: int, batch: int) -> dict:
    """The budget recipe's keys for a run expected to fit ``epochs`` epochs."""
    return {"nbs": batch, "close_mosaic": min(PAPER["close_mosaic"], max(1, round(epochs / 5))),
            "warmup_epochs": round(min(PAPER["warmup_epochs"], max(0.5, epochs / 10)), 1)}


def measure_step(model: nn.Module, imgsz: int, batch: int, device: torch.device, precision: str,
                 channels_last: bool) -> float:
    """Seconds of one forward + backward of ``batch`` images, on a copy of ``model`` and a constant input (no random
    numbers drawn), the best of ESTIMATE_STEPS after one untimed step."""
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    probe = copy.deepcopy(model).train().to(device=device, memory_format=fmt)
    x = torch.full((batch, 3, imgsz, imgsz), 0.5, device=device).contiguous(memory_format=fmt)

    def step() -> float:
        t0 = time.perf_counter()
        with autocast(device, precision):
            out = probe(x)
        sum(o.float().sum() for o in (out if isinstance(out, (list, tuple)) else [out])).backward()
        probe.zero_grad(set_to_none=True)
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        return time.perf_counter() - t0

    step()
    return min(step() for _ in range(ESTIMATE_STEPS))


def fmt_duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    if h:
        return f"{h} h {m:02d} min"
    return f"{m} min {s:02d} s" if m else f"{s} s"
