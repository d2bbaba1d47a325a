"""This machine's CPU: how many cores this process may use, and what the CPU is (model, the vector ISAs that decide
which arithmetic is fast), so every figure a run records names the hardware it came from; and how much memory is
free for it."""
from __future__ import annotations

import os
import platform
from functools import lru_cache
from pathlib import Path

# /proc/cpuinfo flags that change what is fast: AMX runs bf16 matrix work ~8x faster than fp32 (Sapphire Rapids),
# AVX-512 and AVX2 set the width of oneDNN's fp32 kernels.
ISA_FLAGS = ("amx_bf16", "avx512_bf16", "avx512f", "avx2")


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, which containers and taskset narrow)."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


@lru_cache(maxsize=1)
def cpu_info() -> dict:
    """{"model": "AMD EPYC 7B13", "isa": ["avx2"], "cores": 2}: this machine's CPU (Linux /proc/cpuinfo; elsewhere
    the platform's processor string and no flags)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        text = ""
    return parse_cpuinfo(text, fallback_model=platform.processor() or platform.machine())


def parse_cpuinfo(text: str, fallback_model: str = "unknown CPU") -> dict:
    """The first processor's model name and which of ISA_FLAGS it has (all cores of a machine share both)."""
    model, flags = fallback_model, set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and value.strip():
            model = value.strip()
        elif key == "flags":
            flags = set(value.split())
            break
    return {"model": model, "isa": [f for f in ISA_FLAGS if f in flags], "cores": usable_cores()}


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


def cpu_has_amx() -> bool:
    return "amx_bf16" in cpu_info()["isa"]


def describe_cpu(info: dict | None = None) -> str:
    """'AMD EPYC 7B13 (2 cores; avx2, no avx512f, no amx_bf16)': the one line a log names the CPU with."""
    info = info or cpu_info()
    have = set(info["isa"])
    isa = ", ".join([f for f in ("avx2", "avx512f", "amx_bf16") if f in have]
                    + [f"no {f}" for f in ("avx512f", "amx_bf16") if f not in have])
    return f"{info['model']} ({info['cores']} cores; {isa})"
