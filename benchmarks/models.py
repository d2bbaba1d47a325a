"""CPU latency of every detector: batch 1, fused, at 640 and 320, 1 and 2 threads, fp32 NCHW and bf16 autocast
with channels_last (bf16 is fast only on CPUs with bf16 in hardware, AMX or AVX512_BF16: the first line names the
CPU and its flags).

    .venv/bin/python benchmarks/models.py [--models adg-yolo yolo11n] [--sizes 640 320] [--threads 1 2]
                                          [--runs 30] [--warmup 5] [--nc 4] [--json out.json]

Prints, per model: params, GFLOPs (reference counting rule, fused model, 640), the GFLOPs ratio to yolo11n, and the
median latency in ms over --runs timed forwards after --warmup untimed ones, with its ratio to yolo11n in the same
setting. Models take turns forward by forward (interleaved), so the ratios hold under load; the load average is
printed with the numbers, since on a shared 2-core machine the absolute figures move with whatever else runs.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODELS = ("yolo11n", "adg-yolo", "adg-yolo-c3ghost", "adg-yolo-adown", "yolov8n")


def interleaved_ms(models: dict, x, runs: int, warmup: int, bf16: bool) -> dict[str, float]:
    """Median ms per model. Models take turns forward by forward, so on a shared machine every model sees the
    same load swings and the ratios stay meaningful even when the absolute figures move."""
    import torch

    ctx = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else torch.autocast("cpu", enabled=False)
    times: dict[str, list[float]] = {name: [] for name in models}
    with torch.inference_mode(), ctx:
        for i in range(warmup + runs):
            for name, model in models.items():
                t = time.perf_counter()
                model(x)
                if i >= warmup:
                    times[name].append(time.perf_counter() - t)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--sizes", nargs="+", type=int, default=[640, 320])
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--nc", type=int, default=4)
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    if args.runs < 30:
        print("note: fewer than 30 timed runs; medians will be noisier", file=sys.stderr)

    import torch

    from dsops.core.cpus import describe_cpu
    from dsops.models import build_model
    from dsops.models.flops import gflops, n_params

    print(f"torch {torch.__version__}, {describe_cpu()}, load average {os.getloadavg()[0]:.1f} at start")
    torch.manual_seed(0)
    fp32, bf16, info = {}, {}, {}
    for name in args.models:
        model = build_model(name, nc=args.nc)
        info[name] = {"params": n_params(model), "gflops": gflops(model, 640)}
        fp32[name] = model.eval().fuse()
        bf16[name] = build_model(name, nc=args.nc).eval().fuse().to(memory_format=torch.channels_last)
        bf16[name].load_state_dict(fp32[name].state_dict())
    rows = []
    for size in args.sizes:
        x = torch.rand(1, 3, size, size)
        xcl = x.contiguous(memory_format=torch.channels_last)
        for threads in args.threads:
            torch.set_num_threads(threads)
            a = interleaved_ms(fp32, x, args.runs, args.warmup, bf16=False)
            b = interleaved_ms(bf16, xcl, args.runs, args.warmup, bf16=True)
            for name in args.models:
                rows.append({"model": name, **info[name], "imgsz": size, "threads": threads,
                             "fp32_ms": a[name], "bf16_cl_ms": b[name]})
            print(f"  {size}px {threads} thread(s) done, load average {os.getloadavg()[0]:.1f}", flush=True)

    base = {(r["imgsz"], r["threads"]): r for r in rows if r["model"] == "yolo11n"}
    print(f"\nload average {os.getloadavg()[0]:.1f} at end; median of {args.runs} after {args.warmup} warm-up, "
          f"batch 1, BN fused, random weights, nc={args.nc}; x = ratio to yolo11n in the same setting")
    head = (f"{'model':<17} {'params':>10} {'GFLOPs':>6} {'xGF':>5} {'size':>4} {'thr':>3} {'fp32 ms':>8} "
            f"{'x':>5} {'bf16+CL ms':>10} {'x':>5} {'fp32/bf16':>9}")
    print(head)
    print("-" * len(head))
    nan = float("nan")
    for r in rows:
        b = base.get((r["imgsz"], r["threads"]))
        rf = r["fp32_ms"] / b["fp32_ms"] if b else nan
        rb = r["bf16_cl_ms"] / b["bf16_cl_ms"] if b else nan
        gf = r["gflops"] / b["gflops"] if b else nan
        print(f"{r['model']:<17} {r['params']:>10,} {r['gflops']:>6.2f} {gf:>5.2f} {r['imgsz']:>4} {r['threads']:>3} "
              f"{r['fp32_ms']:>8.1f} {rf:>5.2f} {r['bf16_cl_ms']:>10.1f} {rb:>5.2f} "
              f"{r['fp32_ms'] / r['bf16_cl_ms']:>8.1f}x")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
