"""Where one training step's time goes on this CPU: oneDNN's convolution kernels, pass by pass, against the CPU's
own matrix-multiply rate, so a training speed can be read against what the hardware allows.

    .venv/bin/python benchmarks/train_kernels.py [--model adg-yolo] [--imgsz 320] [--batch 16] [--threads 2]
                                                 [--layout channels_last|nchw] [--precision fp32|bf16]
                                                 [--allocator auto|system] [--json out.json]

One forward + backward of the network (random input, the sum of its outputs as the loss; after --warmup untimed
steps that build oneDNN's primitives) runs in a child process with ``ONEDNN_VERBOSE=1``, which logs every oneDNN
primitive with its problem and milliseconds. Per convolution kind (k x k, 1 x 1, depthwise) and pass (forward,
backward data, backward weights) it prints the time, the calls, the GFLOP and the GFLOP/s; then the step's wall time,
what oneDNN took of it (the rest: BatchNorm, SiLU, concatenation, pooling, autograd), the rate of a 2048^3 SGEMM on
the same threads, and the ceiling: batch / convolution seconds, the img/s a step could reach if everything but the
convolutions were free, and the page faults of the step (``--allocator`` as the trainer's: auto keeps freed memory
for the next step, system leaves glibc's malloc as it is). A trainer on the same kernels (dsops, or Ultralytics)
cannot pass that ceiling. Convolutions PyTorch sends to its own kernels instead (it does for some small problems, e.g.
1 x 1 at batch 2 on one thread) are counted and named, not timed. Last, what the rest is made of: one more step under
torch.profiler, its ATen operators other than the convolutions by self time (BatchNorm forward and backward, SiLU,
copies, ...), the profiler's overhead included.
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MARK = "DSOPS-TIMED-STEP"
TOP_OPS = 12
CONV_KINDS = ("kxk", "1x1", "depthwise")
# the ATen operators whose self time is oneDNN's convolutions (timed from its log instead)
CONV_OPS = ("aten::mkldnn_convolution", "aten::convolution_backward", "aten::_convolution", "aten::convolution")
PASSES = {"forward_training": "forward", "backward_data": "backward data", "backward_weights": "backward weights"}
_PROBLEM = re.compile(r"(?:g(?P<g>\d+))?mb(?P<mb>\d+)_ic(?P<ic>\d+)oc(?P<oc>\d+)_.*?oh(?P<oh>\d+).*?kh(?P<kh>\d+)"
                      r".*?ow(?P<ow>\d+).*?kw(?P<kw>\d+)")


def conv_kind_and_flop(problem: str) -> tuple[str, int]:
    """oneDNN's problem descriptor ('g16mb16_ic16oc16_ih80oh80kh5sh1dh0ph2_iw80ow80kw5sw1dw0pw2') -> (kind, FLOP):
    2 x multiply-adds of the direct convolution, the same count for each of its three passes."""
    m = _PROBLEM.match(problem)
    if m is None:
        raise ValueError(f"not a 2-D convolution problem: {problem!r}")
    v = {k: int(x) for k, x in m.groupdict(default="1").items()}
    g = v["g"]
    kind = "depthwise" if g > 1 and g == v["ic"] else ("1x1" if v["kh"] == v["kw"] == 1 else "kxk")
    return kind, 2 * v["mb"] * v["oh"] * v["ow"] * v["oc"] * (v["ic"] // g) * v["kh"] * v["kw"]


def summarize(verbose_lines: list[str]) -> dict:
    """oneDNN verbose lines of one step -> {(kind, pass): {"ms", "calls", "gflop"}}, reorders apart."""
    rows: dict = collections.defaultdict(lambda: {"ms": 0.0, "calls": 0, "gflop": 0.0})
    for line in verbose_lines:
        f = line.strip().split(",")
        if len(f) < 10 or f[:4] != ["onednn_verbose", "v1", "primitive", "exec"]:
            continue
        primitive, prop, problem, ms = f[5], f[7], f[-2], float(f[-1])
        if primitive == "convolution":
            kind, flop = conv_kind_and_flop(problem)
            key = (kind, PASSES.get(prop, prop))
        else:
            key, flop = (primitive, ""), 0
        rows[key]["ms"] += ms
        rows[key]["calls"] += 1
        rows[key]["gflop"] += flop / 1e9
    return dict(rows)


def child(args) -> None:
    import resource

    import torch

    from dsops.core.malloc import keep_freed_memory
    from dsops.models import build_model

    torch.set_num_threads(args.threads)
    allocator = keep_freed_memory(args.allocator)
    model = build_model(args.model, nc=args.nc).train()
    x = torch.randn(args.batch, 3, args.imgsz, args.imgsz)
    if args.layout == "channels_last":
        model, x = model.to(memory_format=torch.channels_last), x.contiguous(memory_format=torch.channels_last)
    ctx = torch.autocast("cpu", dtype=torch.bfloat16, enabled=args.precision == "bf16")

    def step():
        with ctx:
            out = model(x)
        sum(o.float().sum() for o in (out if isinstance(out, (list, tuple)) else [out])).backward()
        model.zero_grad(set_to_none=True)

    for _ in range(args.warmup):
        step()
    calls = [0]  # convolution forwards in the timed step: those oneDNN does not log ran on ATen's own kernels
    hooks = [m.register_forward_hook(lambda *_: calls.__setitem__(0, calls[0] + 1))
             for m in model.modules() if isinstance(m, torch.nn.Conv2d)]
    print(MARK, flush=True)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    t = time.perf_counter()
    step()
    step_s = time.perf_counter() - t
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults
    print(MARK, flush=True)
    for h in hooks:
        h.remove()
    a, b = torch.randn(2048, 2048), torch.randn(2048, 2048)
    a @ b
    t = time.perf_counter()
    for _ in range(5):
        a @ b
    sgemm = 2 * 2048 ** 3 * 5 / (time.perf_counter() - t) / 1e9
    print(json.dumps({"step_s": step_s, "sgemm_gflop_s": sgemm, "conv_forwards": calls[0], "page_faults": faults,
                      "allocator": allocator, "other_ops": other_ops(step)}), flush=True)


def other_ops(step) -> list[dict]:
    """One more step under torch.profiler: the ATen operators other than the convolutions, by self time (what 'the
    rest' is made of: BatchNorm, SiLU, concatenation, pooling, ...), heaviest first. The profiler's own overhead is in
    these times, so they add up to somewhat more than the rest of the timed step."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    rows = [{"op": e.key, "ms": e.self_cpu_time_total / 1000, "calls": e.count} for e in prof.key_averages()
            if e.key.startswith("aten::") and e.key not in CONV_OPS and e.self_cpu_time_total > 0]
    return sorted(rows, key=lambda r: -r["ms"])


def main(argv=None) -> int:
    from dsops.core.cpus import describe_cpu, usable_cores

    ap = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--model", default="adg-yolo")
    ap.add_argument("--nc", type=int, default=3)
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--threads", type=int, default=usable_cores())
    ap.add_argument("--layout", choices=["channels_last", "nchw"], default="channels_last")
    ap.add_argument("--precision", choices=["fp32", "bf16"], default="fp32")
    ap.add_argument("--allocator", choices=["auto", "system"], default="auto")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--json", type=Path, help="write the table as JSON here")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args)
        return 0
    cmd = [sys.executable, __file__, "--child", *(argv if argv is not None else sys.argv[1:])]
    proc = subprocess.run(cmd, env={**os.environ, "ONEDNN_VERBOSE": "1"}, capture_output=True, text=True)
    if proc.returncode:
        sys.stderr.write(proc.stderr)
        return proc.returncode
    parts = proc.stdout.split(MARK + "\n")
    if len(parts) != 3:
        raise SystemExit("the child printed no timed step: " + proc.stderr[-2000:])
    rows = summarize(parts[1].splitlines())
    tail = json.loads(parts[2].strip().splitlines()[-1])
    conv_ms = sum(r["ms"] for (kind, _), r in rows.items() if kind in CONV_KINDS)
    onednn_ms = sum(r["ms"] for r in rows.values())
    step_ms = tail["step_s"] * 1000
    cpu = describe_cpu()
    print(f"{cpu}; torch threads {args.threads}; {args.model}, batch {args.batch}, {args.imgsz} px, "
          f"{args.precision}, {args.layout}; one forward + backward")
    print("| convolution | pass | ms | calls | GFLOP | GFLOP/s |\n|---|---|---:|---:|---:|---:|")
    for (kind, p), r in sorted(rows.items(), key=lambda kv: -kv[1]["ms"]):
        rate = f"{r['gflop'] / r['ms'] * 1000:.0f}" if r["gflop"] else "–"
        print(f"| {kind} | {p or '–'} | {r['ms']:.1f} | {r['calls']} | {r['gflop']:.2f} | {rate} |")
    ceiling = args.batch / (conv_ms / 1000)
    outside = tail["conv_forwards"] - sum(r["calls"] for (kind, p), r in rows.items()
                                          if kind in CONV_KINDS and p == "forward")
    print(f"step {step_ms:.0f} ms ({args.batch / tail['step_s']:.1f} img/s): oneDNN {onednn_ms:.0f} ms (convolutions "
          f"{conv_ms:.0f}), the rest {step_ms - onednn_ms:.0f} ms; SGEMM 2048^3 {tail['sgemm_gflop_s']:.0f} GFLOP/s; "
          f"ceiling with everything but the convolutions free: {ceiling:.1f} img/s")
    kept = tail["allocator"]["retain_freed"]
    print(f"page faults in the step: {tail['page_faults']} (malloc "
          f"{'keeps freed memory' if kept else 'as it is: ' + tail['allocator']['reason']})")
    ops = tail["other_ops"]
    print(f"the rest by operator (self time, one more step under torch.profiler; top {min(len(ops), TOP_OPS)} of "
          f"{len(ops)}):\n| operator | ms | calls |\n|---|---:|---:|")
    for r in ops[:TOP_OPS]:
        print(f"| {r['op']} | {r['ms']:.1f} | {r['calls']} |")
    if outside:
        print(f"{outside} of {tail['conv_forwards']} convolutions ran outside oneDNN (ATen's own kernels; PyTorch "
              "picks them for some small problems): their time is in 'the rest', and the ceiling leaves them out")
    if args.json:
        import torch

        from dsops.core.io import atomic_write_json

        atomic_write_json(args.json, {
            "kind": "dsops.benchmark.train_kernels", "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "cpu": cpu, "torch": torch.__version__,
            "args": {k: v for k, v in vars(args).items() if k not in ("json", "child")},
            "rows": [{"kind": k, "pass": p, **r} for (k, p), r in rows.items()], "step_ms": step_ms,
            "onednn_ms": onednn_ms, "conv_ms": conv_ms, "sgemm_gflop_s": tail["sgemm_gflop_s"],
            "conv_forwards": tail["conv_forwards"], "conv_forwards_outside_onednn": outside,
            "page_faults": tail["page_faults"], "allocator": tail["allocator"],
            "ceiling_img_s": ceiling, "other_ops": ops})
    return 0


if __name__ == "__main__":
    sys.exit(main())
