"""Helpers for model tests: networks with realistic (non-degenerate) weights, without training."""
from __future__ import annotations

import functools

import pytest
import torch
from torch import nn


def realistic_(model: nn.Module, seed: int = 0, imgsz: int = 160) -> nn.Module:
    """Give ``model`` weights whose outputs depend on the input like a trained network's do; returns it in eval mode.

    Freshly initialised YOLO nets shrink activations layer after layer, so every output sits at its bias and a
    fused-vs-unfused or ONNX-vs-PyTorch comparison would pass trivially. Here conv weights are He-initialised and BN
    scales and shifts randomised (so folding them matters), then BN statistics are averaged over two train-mode
    batches of random images; the logits end up a few units wide and the scores spread over (0, 1).
    """
    g = torch.Generator().manual_seed(seed)
    for m in model.modules():
        if isinstance(m, nn.Conv2d) and m.weight.requires_grad:
            nn.init.kaiming_normal_(m.weight, generator=g)
            if m.bias is not None:  # the head's prediction convs: keep logits a few units wide
                m.weight.data *= 0.2
        if isinstance(m, nn.BatchNorm2d):
            with torch.no_grad():
                m.weight.copy_(torch.rand(m.weight.shape, generator=g) + 0.5)
                m.bias.copy_(torch.randn(m.bias.shape, generator=g) * 0.2)
            m.reset_running_stats()
            m.momentum = None  # cumulative average over the calibration batches
    model.train()
    with torch.no_grad():
        for _ in range(2):
            model(torch.rand(4, 3, imgsz, imgsz, generator=g))
    for m in model.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.momentum = 0.03
        elif isinstance(m, nn.Conv2d) and m.bias is not None and m.weight.requires_grad:
            with torch.no_grad():  # logits centred near 0: scores spread over (0, 1), not all at the prior ~1e-4
                m.bias.copy_(torch.randn(m.bias.shape, generator=g))
    return model.eval()


@functools.lru_cache(maxsize=None)
def _realistic_model(name: str, nc: int = 4):
    from dsops.models import build_model

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return realistic_(build_model(name, nc))
    finally:
        torch.set_num_threads(before)


@pytest.fixture(scope="session")
def realistic_model():
    """``realistic_model(name, nc=4)`` -> a cached eval-mode model with realistic weights (copy before changing)."""
    return _realistic_model


@pytest.fixture(autouse=True)
def _one_torch_thread(one_torch_thread):
    """Every test here runs on one torch thread (see tests/conftest.py)."""
