"""Synthetic rendering speed, one process: images/s at 640x480 (render only, and render + JPEG + VOC + YOLO
written) and at 1920x1080. Reports CPU-time rates beside wall-clock ones: on a shared machine the wall figure
moves with the load, the CPU figure is what one free core would do.

    .venv/bin/python benchmarks/synth.py [--n 100]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dsops.synth import PROFILES, SynthConfig, render_dataset  # noqa: E402
from dsops.synth.dataset import render_image  # noqa: E402


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w, time.process_time() - c


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100)
    args = ap.parse_args(argv)
    n = args.n
    vga = SynthConfig(num_images=n, seed=1)
    hd = SynthConfig(num_images=max(10, n // 5), camera=PROFILES["synth"], seed=1)
    render_image(vga, 0)  # warm-up: noise bank, model cache
    print(f"synth rendering, one process, load average {os.getloadavg()[0]:.1f}")
    for name, cfg in (("640x480 render", vga), ("1920x1080 render", hd)):
        w, c = timed(lambda: [render_image(cfg, i) for i in range(cfg.num_images)])
        print(f"{name:28s} {cfg.num_images / w:6.1f} img/s wall, {cfg.num_images / c:6.1f} img/s CPU")
    tmp = Path(tempfile.mkdtemp(prefix="dsops-bench-synth-"))
    try:
        w, c = timed(lambda: render_dataset(tmp / "a", vga, progress=False))
        print(f"{'640x480 render + write':28s} {n / w:6.1f} img/s wall, {n / c:6.1f} img/s CPU "
              "(JPEG, VOC, YOLO, truth)")
        w2, _ = timed(lambda: render_dataset(tmp / "b", vga, workers=2, progress=False))
        print(f"{'640x480 render + write, 2 w':28s} {n / w2:6.1f} img/s wall")
    finally:
        shutil.rmtree(tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
