"""Which device and which arithmetic: the rules training, evaluation and export share."""
from __future__ import annotations

import torch

from dsops.core.cpus import cpu_has_native_bf16
from dsops.core.errors import UsageError


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"device {name!r} asked for, but this torch build sees no CUDA GPU",
                         fix="use device: cpu (or auto), or install a CUDA build of torch")
    return torch.device(name)


BF16_CAPABILITY = (8, 0)  # Ampere and later: bf16 tensor cores. Volta / Turing (V100 7.0, T4 7.5) emulate bf16


def resolve_precision(precision: str, device: torch.device, recorded: str | None = None) -> str:
    """auto: bf16 autocast on GPUs with native bf16 (compute capability >= 8.0: A100, RTX 30xx / 40xx, H100), fp16
    AMP with a loss scaler on older ones (V100, T4: ``torch.cuda.is_bf16_supported()`` says yes there too, but
    emulates it slowly), bf16 autocast on CPUs with bf16 in hardware (AMX or AVX512_BF16: on a 2-core AMD EPYC Zen 5,
    DroneNet at 320 px, 56 img/s against fp32's 43 with the same mAP;
    benchmarks/results/train-vs-ultralytics-amd-epyc-zen5-e10.json), else fp32 (emulated bf16 is about 7x slower
    than fp32 on an AVX2 Zen 3). The training device is asked, not the current one.

    ``recorded``: the precision a resumed run trained with; auto keeps it where this device can run it, so a resume
    on another machine continues in the same arithmetic."""
    if precision != "auto":
        if precision == "fp16" and device.type != "cuda":
            raise UsageError("precision fp16 needs a CUDA device", fix="use bf16 or fp32 on CPU")
        return precision
    if recorded is not None and (recorded != "fp16" or device.type == "cuda"):
        return recorded
    if device.type == "cuda":
        return "bf16" if torch.cuda.get_device_capability(device) >= BF16_CAPABILITY else "fp16"
    return "bf16" if cpu_has_native_bf16() else "fp32"


def autocast(device, precision: str):
    """The autocast context of a precision: bf16 / fp16 autocast, or none for fp32."""
    if precision == "fp32":
        return torch.autocast(device.type, enabled=False)
    return torch.autocast(device.type, dtype=torch.bfloat16 if precision == "bf16" else torch.float16)
