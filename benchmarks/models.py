"""CPU latency of every detector: batch 1, fused, at 640 and 320, 1 and 2 threads, fp32 NCHW and bf16 autocast
with channels_last (this CPU has AMX, which only the bf16 path uses).

    .venv/bin/python benchmarks/models.py [--models adg-yolo yolo11n] [--sizes 640 320] [--threads 1 2]
                                          [--runs 30] [--warmup 5] [--nc 4] [--json out.json]

Prints, per model: params, GFLOPs (reference counting rule, fused model, 640), the GFLOPs ratio to yolo11n, and the
median latency in ms over --runs timed forwards after --warmup untimed ones, with its ratio to yolo11n in the same
setting. bf16's largest score difference to fp32 on the same random image is printed too. The load average is
printed with the numbers: on a shared 2-core machine the figures move with whatever else runs.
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


def latency_ms(model, x, runs: int, warmup: int, bf16: bool) -> float:
    import torch

    ctx = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else torch.autocast("cpu", enabled=False)
    times = []
    with torch.inference_mode(), ctx:
        for i in range(warmup + runs):
            t = time.perf_counter()
            model(x)
            if i >= warmup:
                times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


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

    from dsops.models import build_model
    from dsops.models.flops import gflops, n_params

    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start, "
          f"AMX: {'amx' in open('/proc/cpuinfo').read() if Path('/proc/cpuinfo').exists() else 'unknown'}")
    rows = []
    torch.manual_seed(0)
    for name in args.models:
        model = build_model(name, nc=args.nc).eval().fuse()
        cl = build_model(name, nc=args.nc).eval().fuse().to(memory_format=torch.channels_last)
        cl.load_state_dict(model.state_dict())
        info = {"model": name, "params": n_params(build_model(name, nc=args.nc)), "gflops": gflops(model, 640)}
        for size in args.sizes:
            x = torch.rand(1, 3, size, size)
            with torch.inference_mode():
                ref = model(x)
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    low = cl(x.contiguous(memory_format=torch.channels_last)).float()
            info[f"bf16_score_diff_{size}"] = float((ref[:, 4:] - low[:, 4:]).abs().max())
            for threads in args.threads:
                torch.set_num_threads(threads)
                fp32 = latency_ms(model, x, args.runs, args.warmup, bf16=False)
                bf16 = latency_ms(cl, x.contiguous(memory_format=torch.channels_last), args.runs, args.warmup,
                                  bf16=True)
                rows.append({**info, "imgsz": size, "threads": threads, "fp32_ms": fp32, "bf16_cl_ms": bf16})
                print(f"  {name:<17} {size:>4}px {threads}T  fp32 {fp32:7.1f} ms  bf16+CL {bf16:7.1f} ms", flush=True)

    base = {(r["imgsz"], r["threads"]): r for r in rows if r["model"] == "yolo11n"}
    print(f"\nload average {os.getloadavg()[0]:.1f} at end; median of {args.runs} after {args.warmup} warm-up, "
          f"batch 1, fused, nc={args.nc}")
    head = (f"{'model':<17} {'params':>10} {'GFLOPs':>6} {'xGF':>5} {'size':>4} {'thr':>3} {'fp32 ms':>8} "
            f"{'x':>5} {'bf16+CL ms':>10} {'x':>5} {'fp32/bf16':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        b = base.get((r["imgsz"], r["threads"]))
        rf = r["fp32_ms"] / b["fp32_ms"] if b else float("nan")
        rb = r["bf16_cl_ms"] / b["bf16_cl_ms"] if b else float("nan")
        gf = r["gflops"] / b["gflops"] if b else float("nan")
        print(f"{r['model']:<17} {r['params']:>10,} {r['gflops']:>6.2f} {gf:>5.2f} {r['imgsz']:>4} {r['threads']:>3} "
              f"{r['fp32_ms']:>8.1f} {rf:>5.2f} {r['bf16_cl_ms']:>10.1f} {rb:>5.2f} "
              f"{r['fp32_ms'] / r['bf16_cl_ms']:>8.1f}x")
    diffs = {r["model"]: max(v for k, v in r.items() if k.startswith("bf16_score_diff")) for r in rows}
    print("bf16 vs fp32, largest score difference (random weights, random image): "
          + ", ".join(f"{k} {v:.1e}" for k, v in diffs.items()))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
