"""The C allocator under a CPU training step: make glibc's malloc keep the memory a step frees, so the next step
reuses those pages instead of faulting in fresh ones.

A CPU forward + backward allocates and frees a few hundred MB of activations every step. glibc serves each large
block with its own ``mmap`` and unmaps it on ``free``, and trims the heap's top as soon as 128 KiB lie free there,
so every step asks the kernel for the same memory again: 89 621 page faults in one forward + backward of ADG-YOLO
(batch 16, 320 px, 2-core AMD EPYC), each page zeroed: 936 ms against 767 ms with mmap off and the trim threshold
at its maximum, where the same step faults 11 times (``benchmarks/train_kernels.py [--allocator system]``). The same
reason makes PyTorch's CPU tuning guides preload jemalloc or tcmalloc; this needs no library, only ``mallopt``.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
from functools import lru_cache

# mallopt(3) parameters and glibc's documented defaults (malloc/malloc.c), restored when a run ends.
M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
DEFAULT_TRIM_THRESHOLD, DEFAULT_MMAP_MAX = 128 * 1024, 65536
TRIM_THRESHOLD_MAX = 2 ** 31 - 1    # mallopt takes an int
MODES = ("auto", "system")
# what a user may have set themselves (glibc's environment variables and tunables): dsops then leaves malloc alone
USER_SETTINGS = ("MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TOP_PAD_")
TUNABLES = ("glibc.malloc.mmap_max", "glibc.malloc.trim_threshold", "glibc.malloc.mmap_threshold",
            "glibc.malloc.top_pad")


@lru_cache(maxsize=1)
def _glibc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
        libc.gnu_get_libc_version.restype = ctypes.c_char_p
        libc.gnu_get_libc_version()
        return libc
    except (OSError, AttributeError):  # not glibc (musl, macOS): nothing to tune
        return None


def _address(fn) -> int | None:
    return ctypes.cast(fn, ctypes.c_void_p).value


def why_not(mode: str, environ: dict | None = None) -> str | None:
    """Why the allocator is left as the process has it, or None when dsops may tune it."""
    env = os.environ if environ is None else environ
    if mode == "system":
        return "allocator: system (config)"
    set_by_user = [k for k in USER_SETTINGS if k in env]
    tunables = env.get("GLIBC_TUNABLES", "")
    set_by_user += [t for t in TUNABLES if t in tunables]
    if set_by_user:
        return f"malloc set in the environment ({', '.join(set_by_user)}): left as set"
    libc = _glibc()
    if libc is None:
        return "the C library is not glibc"
    if _address(ctypes.CDLL(None).malloc) != _address(libc.malloc):
        preload = env.get("LD_PRELOAD")
        return "malloc is not glibc's" + (f" (LD_PRELOAD={preload})" if preload else " (another one is linked in)")
    return None


def keep_freed_memory(mode: str = "auto") -> dict:
    """From now on glibc keeps what is freed for reuse (no per-block mmap, no heap trim), for this process, as
    ``torch.set_num_threads`` sets its threads; ``restore_defaults`` undoes it. Returns what was done, for the run
    record: {"retain_freed": True, "allocator": "glibc 2.36", ...} or {"retain_freed": False, "reason": ...}."""
    if mode not in MODES:
        raise ValueError(f"allocator must be one of {MODES}, got {mode!r}")
    reason = why_not(mode)
    if reason is not None:
        return {"retain_freed": False, "reason": reason}
    libc = _glibc()
    if libc.mallopt(M_MMAP_MAX, 0) != 1 or libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_MAX) != 1:
        restore_defaults()
        return {"retain_freed": False, "reason": "mallopt refused the settings"}
    return {"retain_freed": True, "allocator": f"glibc {libc.gnu_get_libc_version().decode()}", "mmap_max": 0,
            "trim_threshold": TRIM_THRESHOLD_MAX}


def restore_defaults() -> None:
    """glibc's default mmap count and trim threshold again, and the free pages handed back to the kernel."""
    libc = _glibc()
    if libc is None:
        return
    libc.mallopt(M_MMAP_MAX, DEFAULT_MMAP_MAX)
    libc.mallopt(M_TRIM_THRESHOLD, DEFAULT_TRIM_THRESHOLD)
    libc.malloc_trim(0)
