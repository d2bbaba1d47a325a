"""dsops.core.malloc: glibc keeps freed memory for reuse (no page faults re-fetching it), and leaves malloc alone
where the user or another allocator already decided."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from dsops.core import malloc

# In a fresh interpreter, so the heap pytest has fragmented cannot serve the blocks: 64 MiB is above glibc's
# largest dynamic mmap threshold (32 MiB), so by default every block is mmapped, faulted in and unmapped.
COUNT_FAULTS = """
import json, resource, numpy as np
from dsops.core import malloc

def faults(times=4, block=64 * 2 ** 20):
    np.full(block // 8, 1.0)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(times):
        np.full(block // 8, 1.0)      # allocate, touch every page, free
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

fresh = faults()
done = malloc.keep_freed_memory("auto")
kept = faults()
malloc.restore_defaults()
print(json.dumps({"done": done, "fresh": fresh, "kept": kept, "restored": faults()}))
"""


@pytest.mark.skipif(malloc.why_not("auto", environ={}) is not None, reason="malloc here is not glibc's")
def test_kept_memory_is_reused_without_faults_and_the_defaults_come_back():
    env = {k: v for k, v in os.environ.items() if k not in malloc.USER_SETTINGS and k != "GLIBC_TUNABLES"}
    out = subprocess.run([sys.executable, "-c", COUNT_FAULTS], capture_output=True, text=True, env=env, check=True)
    r = json.loads(out.stdout)
    assert r["done"]["retain_freed"] and r["done"]["allocator"].startswith("glibc ")
    # every block faulted in anew (4 KiB pages, or 2 MiB where numpy asks for transparent huge pages) ...
    assert r["fresh"] >= 4 * 32 and r["restored"] >= 4 * 32
    assert r["kept"] < 4 < r["fresh"] / 10      # ... against the same pages again


def test_malloc_is_left_alone_where_the_user_chose():
    assert malloc.why_not("system") == "allocator: system (config)"
    assert "MALLOC_TRIM_THRESHOLD_" in malloc.why_not("auto", environ={"MALLOC_TRIM_THRESHOLD_": "0"})
    assert "glibc.malloc.mmap_max" in malloc.why_not("auto", environ={"GLIBC_TUNABLES": "glibc.malloc.mmap_max=0"})
    assert malloc.keep_freed_memory("system") == {"retain_freed": False, "reason": "allocator: system (config)"}
    with pytest.raises(ValueError, match="allocator must be one of"):
        malloc.keep_freed_memory("jemalloc")


SHIM = """#include <stddef.h>
void *__libc_malloc(size_t); void __libc_free(void *); void *__libc_calloc(size_t, size_t);
void *__libc_realloc(void *, size_t);
void *malloc(size_t n) { return __libc_malloc(n); }
void free(void *p) { __libc_free(p); }
void *calloc(size_t n, size_t m) { return __libc_calloc(n, m); }
void *realloc(void *p, size_t n) { return __libc_realloc(p, n); }
"""


@pytest.mark.skipif(shutil.which("gcc") is None or malloc.why_not("auto", environ={}) is not None,
                    reason="needs gcc and glibc")
def test_a_preloaded_malloc_is_left_alone(tmp_path):
    # the smallest malloc of another library (jemalloc and tcmalloc interpose the same way)
    (tmp_path / "shim.c").write_text(SHIM)
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(tmp_path / "libshim.so"), str(tmp_path / "shim.c")],
                   check=True)
    code = "from dsops.core import malloc; print(malloc.why_not('auto'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "LD_PRELOAD": str(tmp_path / "libshim.so")}).stdout
    assert out.strip() == f"malloc is not glibc's (LD_PRELOAD={tmp_path / 'libshim.so'})"
