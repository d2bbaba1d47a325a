"""This machine's CPU: how many cores this process may use, and what the CPU is (model, the vector ISAs that decide
which arithmetic is fast), so every figure a run records names the hardware it came from; and how much memory is
free for it."""
from __future__ import annotations

import os
import platform
from functools import lru_cache
from pathlib import Path

# /proc/cpuinfo flags that change what is fast: AMX runs bf16 matrix work ~8x faster than fp32 (Sapphire Rapids),
# AVX512_BF16's dot-product instructions run it natively too (AMD EPYC Zen 5: a training step 1.3x fp32's), AVX-512
# and AVX2 set the width of oneDNN's fp32 kernels.
ISA_FLAGS = ("amx_bf16", "avx512_bf16", "avx512f", "avx2")
NATIVE_BF16 = ("amx_bf16", "avx512_bf16")


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, which containers and taskset narrow)."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


@lru_cache(maxsize=1)
def cpu_info() -> dict:
    """{"model": "AMD EPYC 7B13", "family": 25, "model_number": 1, "isa": ["avx2"], "cores": 2}: this machine's CPU
    (Linux /proc/cpuinfo; elsewhere the platform's processor string, no numbers and no flags)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    return parse_cpuinfo(text, fallback_model=platform.processor() or platform.machine())


def parse_cpuinfo(text: str, fallback_model: str = "unknown CPU") -> dict:
    """The first processor's model name, family and model numbers, and which of ISA_FLAGS it has (all cores of a
    machine share them). The numbers tell CPUs apart that a virtual machine names alike: "AMD EPYC" has been a Zen 3
    (family 25, model 1: AVX2) and a Zen 5 (family 26, model 2: AVX-512 with bf16) on this project's machines."""
    model, numbers, flags = fallback_model, {"family": None, "model_number": None}, set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key, value = key.strip(), value.strip()
        if key == "model name" and value:
            model = value
        elif key in ("cpu family", "model") and value.isdigit():
            numbers["family" if key == "cpu family" else "model_number"] = int(value)
        elif key == "flags":
            flags = set(value.split())
            break
    return {"model": model, **numbers, "isa": [f for f in ISA_FLAGS if f in flags], "cores": usable_cores()}


def available_memory() -> int | None:
    """Bytes the kernel could give this process now without swapping (Linux ``MemAvailable``: free memory plus the
    page cache it can drop), else the free pages; None where neither is known."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def cpu_has_native_bf16() -> bool:
    """bf16 matrix instructions in hardware (AMX or AVX512_BF16), so oneDNN's bf16 kernels beat its fp32 ones;
    without them bf16 is emulated and several times slower than fp32."""
    return any(f in cpu_info()["isa"] for f in NATIVE_BF16)


def describe_cpu(info: dict | None = None) -> str:
    """'AMD EPYC 7B13 (family 25 model 1, 2 cores; avx2, no avx512f, no avx512_bf16, no amx_bf16)': the one line a
    log names the CPU with."""
    info = info or cpu_info()
    have = set(info["isa"])
    shown = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")
    isa = ", ".join([f for f in shown if f in have] + [f"no {f}" for f in shown[1:] if f not in have])
    numbers = (f"family {info['family']} model {info['model_number']}, "
               if info.get("family") is not None and info.get("model_number") is not None else "")
    return f"{info['model']} ({numbers}{info['cores']} cores; {isa})"
