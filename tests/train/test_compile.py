"""compile: true trains the same network as eager mode and saves plain (uncompiled) weights."""
from __future__ import annotations

import functools
import json

import torch

from dsops.models.checkpoint import load_model, read_checkpoint
from dsops.train.config import TrainConfig
from dsops.train.trainer import train
from tests.train.test_trainer import TINY, _losses


def test_compiled_run_matches_eager_and_saves_plain_weights(synth_manifest, tmp_path, monkeypatch):
    # Dynamo + AOT autograd as the trainer uses them, minus inductor's C++ code generation: a cold inductor
    # compile of this tiny net took 7.7 CPU-minutes here, too much for CI; benchmarks/train.py --compile runs it.
    compiled = []
    real = functools.partial(torch.compile, backend="aot_eager")
    monkeypatch.setattr(torch, "compile", lambda model: compiled.append(model) or real(model))
    cfg = {**TINY, "epochs": 1, "close_mosaic": 0, "plots": False}  # 16 train images, batch 8: no ragged batch
    train(TrainConfig(**cfg), synth_manifest, tmp_path / "eager", progress=False)
    train(TrainConfig(**{**cfg, "compile": True}), synth_manifest, tmp_path / "compiled", progress=False)
    assert len(compiled) == 1  # the eager run compiled nothing, the other its network once

    # Same data, same init; a compiled graph may reorder float ops, so agreement is close, not bitwise.
    for a, b in zip(_losses(tmp_path / "eager"), _losses(tmp_path / "compiled")):
        for x, y in zip(a, b):
            assert abs(x - y) <= 1e-4 * abs(x) + 1e-6, (a, b)
    ea, co = read_checkpoint(tmp_path / "eager" / "last.pt"), read_checkpoint(tmp_path / "compiled" / "last.pt")
    assert set(co["train_model"]) == set(ea["train_model"])  # no "_orig_mod." prefixes
    for k, t in ea["train_model"].items():
        if t.dtype.is_floating_point:
            assert torch.allclose(t, co["train_model"][k], rtol=1e-3, atol=1e-5), k
    model, _ = load_model(tmp_path / "compiled" / "best.pt")
    assert model(torch.zeros(1, 3, 64, 64)).shape[0] == 1
    record = json.loads((tmp_path / "compiled" / "run.json").read_text())
    assert record["execution"]["compile"] is True
