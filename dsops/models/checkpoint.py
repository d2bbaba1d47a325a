"""Checkpoints: one ``.pt`` dict that ``torch.load(weights_only=True)`` reads, written atomically (temp + rename).

Keys:
    format         "dsops.checkpoint" / format_version 1
    model_config   the network's ModelConfig.to_dict() (rebuilds it: dsops.models.build_model_from_config)
    model          state_dict of the EMA weights (what evaluation, export and deployment use)
    names          class names
    epoch          last finished epoch (0-based); -1 before the first
    train_config   TrainConfig.to_dict()
    train_model    state_dict of the raw (non-EMA) weights, for resuming
    optimizer, scheduler, ema ({"updates": n, ...}), rng (python, numpy, torch, cuda states: dsops.train.rng),
    best_fitness,
    elapsed (seconds the run has trained so far, for time_budget),
    metrics (the epoch's validation metrics), run (run-record summary: precision, device, versions)
Everything in it is a tensor, number, string, list, tuple or dict, so the safe unpickler accepts it.
"""
from __future__ import annotations

import io
import os
from pathlib import Path

import torch

from dsops.core.errors import DataError, UsageError
from dsops.core.io import atomic_write_bytes
from dsops.models.builder import build_model_from_config

FORMAT = "dsops.checkpoint"
FORMAT_VERSION = 1


def save_checkpoint(path: str | os.PathLike, ckpt: dict) -> None:
    buf = io.BytesIO()
    torch.save({"format": FORMAT, "format_version": FORMAT_VERSION, **ckpt}, buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | os.PathLike, map_location="cpu") -> dict:
    path = Path(path)
    if not path.is_file():
        raise UsageError("checkpoint not found", file=str(path), fix="pass a .pt written by `dsops train`")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # the safe unpickler's errors are many types; say which file and why, keep the cause
        raise DataError(f"cannot read checkpoint: {e}", file=str(path),
                        fix="the file is truncated or was not written by dsops") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise DataError("not a dsops checkpoint", file=str(path), fix="pass a .pt written by `dsops train`")
    if ckpt.get("format_version") != FORMAT_VERSION:
        raise DataError(f"checkpoint format version {ckpt.get('format_version')} is not {FORMAT_VERSION}",
                        file=str(path), fix="retrain, or use the dsops version that wrote it")
    return ckpt


def load_model(path: str | os.PathLike, device: str | torch.device = "cpu", ema: bool = True):
    """-> (model in eval mode with the EMA weights, meta dict: names, epoch, model_config, train_config, metrics)."""
    ckpt = read_checkpoint(path)
    model = build_model_from_config(ckpt["model_config"])
    model.load_state_dict(ckpt["model"] if ema else ckpt["train_model"])
    model.to(device).eval()
    meta = {k: ckpt.get(k) for k in ("names", "epoch", "model_config", "train_config", "metrics", "run",
                                      "best_fitness")}
    meta["path"] = str(path)
    return model, meta
