"""Which memory layout trains faster on this CPU: NCHW or channels_last (NHWC).

With bf16 / fp16, channels_last is always on (oneDNN's AMX and the GPUs' tensor-core kernels want it). In fp32 the
answer depends on the CPU, the network and the image size: on a 2-core AMD EPYC (Zen 3, AVX2, no AMX), fwd + bwd
at 320 px, batch 16 ran adg-yolo at 14.5 img/s NCHW and 19.6 channels_last (yolo11n 18.6 -> 21.0), while
elsewhere the reorders channels_last costs can outweigh it. So ``channels_last: null`` (auto) times a few
training steps of the real network in both layouts before the run starts and keeps the faster one.

The answer is kept per machine, torch version, network, image size and batch in the user's cache
(``$DSOPS_CACHE_DIR``, else ``$XDG_CACHE_HOME/dsops``, else ``~/.cache/dsops``; file layout.json): a rerun of the same
config on the same machine takes the same layout, so it computes the same numbers, and skips the probe. Delete the
file to measure again."""
from __future__ import annotations

import copy
import hashlib
import json
import os
import time
from pathlib import Path

import torch
from torch import nn

PROBE_BATCH = 8     # images per timed step: enough for oneDNN to pick its real kernels, a few seconds at 320 px
PROBE_STEPS = 2     # timed steps per layout (after one untimed step that builds the primitives); the best counts
PROBE_MARGIN = 0.05  # channels_last must win by 5 %: below that the choice would flip with the machine's load


def cache_file() -> Path:
    xdg = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    root = os.environ.get("DSOPS_CACHE_DIR") or xdg / "dsops"
    return Path(root) / "layout.json"


def probe_key(model_config: dict, imgsz: int, batch: int) -> str:
    from dsops.core.cpus import cpu_info

    cpu = cpu_info()
    net = hashlib.sha256(json.dumps(model_config, sort_keys=True).encode()).hexdigest()[:16]
    isa = "+".join(cpu["isa"]) or "no-simd-flags"
    return (f"{cpu['model']} {cpu.get('family')}/{cpu.get('model_number')}|{isa}|threads {torch.get_num_threads()}|"
            f"torch {torch.__version__}|{model_config.get('name')} {net}|imgsz {imgsz}|batch {batch}")


def cached_choice(model: nn.Module, model_config: dict, imgsz: int, batch: int) -> tuple[bool, dict]:
    """choose_channels_last, asked once per machine and setting (see the module's docstring)."""
    from dsops.core.io import atomic_write_json

    path, key = cache_file(), probe_key(model_config, imgsz, batch)
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError):  # no cache yet, or a damaged one: measure again and rewrite it
        table = {}
    if isinstance(table.get(key), dict) and isinstance(table[key].get("channels_last"), bool):
        hit = dict(table[key])
        return hit.pop("channels_last"), {**hit, "cached": str(path)}
    choice, timings = choose_channels_last(model, imgsz, batch)
    table[key] = {"channels_last": choice, **timings}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, table)
    except OSError as e:  # a read-only home must not stop training; the next run measures again
        timings = {**timings, "cache_error": f"{path}: {e.strerror or e}"}
    return choice, timings


def _step(model: nn.Module, x: torch.Tensor) -> float:
    t0 = time.perf_counter()
    out = model(x)
    sum(o.float().sum() for o in (out if isinstance(out, (list, tuple)) else [out])).backward()
    model.zero_grad(set_to_none=True)
    return time.perf_counter() - t0


def choose_channels_last(model: nn.Module, imgsz: int, batch: int) -> tuple[bool, dict]:
    """-> (channels_last, {"nchw_s": ..., "channels_last_s": ..., ...}) for fp32 training on the CPU.

    Times forward + backward of copies of ``model`` (the caller's weights, BatchNorm statistics and gradients stay
    untouched) on a constant batch, so no random numbers are drawn and the run's seeded streams are the same
    whatever the probe does. The layouts take turns, so a change of the machine's load hits both alike."""
    batch = max(1, min(batch, PROBE_BATCH))
    runs = {}
    for name, fmt in (("nchw", torch.contiguous_format), ("channels_last", torch.channels_last)):
        probe = copy.deepcopy(model).train().to(memory_format=fmt)
        x = torch.full((batch, 3, imgsz, imgsz), 0.5).contiguous(memory_format=fmt)
        _step(probe, x)  # builds oneDNN's primitives for these shapes
        runs[name] = (probe, x)
    best = {name: float("inf") for name in runs}
    for _ in range(PROBE_STEPS):
        for name, (probe, x) in runs.items():
            best[name] = min(best[name], _step(probe, x))
    return best["channels_last"] < best["nchw"] * (1 - PROBE_MARGIN), {
        "batch": batch, "imgsz": imgsz, "nchw_s": round(best["nchw"], 4),
        "channels_last_s": round(best["channels_last"], 4)}


def resolve_channels_last(setting: bool | None, precision: str, device: torch.device, recorded: bool | None,
                          probe) -> tuple[bool, dict | None]:
    """-> (channels_last, the probe's timings or None). An explicit setting wins, then what a resumed run used
    (its arithmetic stays the same); auto: on with bf16 / fp16, off for fp32 on GPUs, and for fp32 on the CPU
    whichever layout ``probe()`` (-> choose_channels_last's pair) measures faster."""
    if setting is not None:
        return bool(setting), None
    if recorded is not None:
        return bool(recorded), None
    if precision != "fp32":
        return True, None
    if device.type != "cpu":
        return False, None
    return probe()
