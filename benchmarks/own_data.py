"""A user's own annotated folder to a gated INT8 model, as a new user runs it: the four commands of the README's
"your own data" section, each timed, with what each one reports.

    .venv/bin/python benchmarks/own_data.py FOLDER --time-budget 600 --out benchmarks/results/own-data-NAME.json
    .venv/bin/python benchmarks/own_data.py FOLDER --time-budget 600 --precision fp32 --work /tmp/own   # AVX2's view

Runs, in --work (default: a fresh temporary folder): `dsops ingest FOLDER -o m.jsonl`, `dsops split m.jsonl -o
s.jsonl`, `dsops train s.jsonl --out runs/x --time-budget S`, `dsops eval runs/x`, `dsops export int8 runs/x
--manifest s.jsonl -o export/x`, through this interpreter's dsops. Records per step the exit code and wall time; the
images accepted and quarantined; the split's counts; the recipe's choices, the estimate printed before epoch 1 against
the wall time training took; the test mAP; each INT8 model's ΔmAP50 with its interval and the gate; the CPU and the
load average at the start (another job on the machine slows every figure). Exit 1 when a step failed.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _step(name: str, args: list[str], cwd: Path, log) -> dict:
    cmd = [sys.executable, "-m", "dsops", *args]
    print(f"== {name}: dsops {' '.join(args)}", flush=True)
    t0 = time.perf_counter()
    with open(cwd / f"{name}.log", "w") as out:
        rc = subprocess.run(cmd, cwd=cwd, stdout=out, stderr=subprocess.STDOUT).returncode
    wall = time.perf_counter() - t0
    print(f"   exit {rc} in {wall:.0f} s (log {cwd / f'{name}.log'})", flush=True)
    log.append({"step": name, "command": "dsops " + " ".join(args), "exit": rc, "wall_s": round(wall, 1)})
    return log[-1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folder", type=Path, help="an annotated folder `dsops ingest` reads")
    p.add_argument("--time-budget", type=float, default=1800, help="seconds of training (default 1800)")
    p.add_argument("--precision", help="train --precision (default: the command's, auto)")
    p.add_argument("--work", type=Path, help="folder to run in (default: a new temporary folder)")
    p.add_argument("--out", type=Path, help="write the result document here (benchmarks/results/...)")
    a = p.parse_args(argv)

    from dsops.core.cpus import cpu_info, describe_cpu
    from dsops.core.io import atomic_write_json

    work = a.work or Path(tempfile.mkdtemp(prefix="dsops-own-"))
    work.mkdir(parents=True, exist_ok=True)
    folder = a.folder.resolve()
    steps: list[dict] = []
    doc = {"kind": "dsops.benchmark.own_data", "schema_version": 1, "date": date.today().isoformat(),
           "machine": describe_cpu(), "cpu": cpu_info(), "load_average_at_start": list(os.getloadavg()),
           "commit": subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                    text=True).stdout.strip() or None,
           "command": "python benchmarks/own_data.py " + " ".join(sys.argv[1:] if argv is None else argv),
           "folder": folder.name, "steps": steps}
    train_args = ["train", "s.jsonl", "--out", "runs/x", "--time-budget", f"{a.time_budget:g}"]
    if a.precision:
        train_args += ["--precision", a.precision]
    plan = [("ingest", ["ingest", str(folder), "-o", "m.jsonl"]),
            ("split", ["split", "m.jsonl", "-o", "s.jsonl"]),
            ("train", train_args),
            ("eval", ["eval", "runs/x", "--json"]),
            ("export", ["export", "int8", "runs/x", "--manifest", "s.jsonl", "-o", "export/x"])]
    for name, args in plan:
        step = _step(name, args, work, steps)
        if step["exit"] != 0 and name != "export":   # export exits 1 when the gate fails: its report still counts
            break

    def read(rel: str):
        path = work / rel
        return json.loads(path.read_text()) if path.is_file() else None

    if (ingest := read("m.report.json")) is not None:
        doc["ingest"] = {"counts": ingest["counts"], "by_code": {k: v["count"] for k, v in ingest["by_code"].items()}}
    if (split := read("s.report.json")) is not None:
        doc["split"] = {"counts": {sub: {sp: c["images"] for sp, c in per.items()} for sub, per in split["counts"].items()},
                        "folders_own_split": {k: split["source_split_audit"][k]
                                              for k in ("cross_split_pairs", "straddling_groups")}
                        if split.get("source_split_audit") else None}
    if (run := read("runs/x/run.json")) is not None:
        train_s = next(s["wall_s"] for s in steps if s["step"] == "train")
        sched = run.get("schedule") or {}
        est = sched.get("estimate")
        epochs = run["config"]["epochs"]
        log_text = (work / "runs/x/train.log").read_text()
        planned = re.search(r"estimate: (\d+) epochs", log_text)
        planned = int(planned.group(1)) if planned else None
        doc["train"] = {
            "model": run["config"]["model"], "imgsz": run["config"]["imgsz"], "epochs": epochs,
            "planned_epochs": planned,
            "precision": run["execution"]["precision"], "recipe": sched.get("recipe"),
            "chosen": {k: v["value"] for k, v in (sched.get("chosen") or {}).items()},
            "optimizer": run.get("optimizer", {}).get("name"),
            # what the line before epoch 1 said the planned epochs would take, against the command's wall time
            # (which adds start-up: reading and caching the images, the layout probe, the timed step, plots)
            "estimate_s": round(planned * (est["epoch_s"] + est["val_s"]), 1) if est and planned else None,
            "estimate": est, "command_wall_s": train_s}
    ev = next((s for s in steps if s["step"] == "eval"), None)
    if ev is not None and (report := read("runs/x/eval-test.json") or read("runs/x/eval-val.json")) is not None:
        doc["evaluate"] = {k: report[k] for k in ("split", "images", "mAP50", "mAP50_95", "precision", "recall")}
    if (export := read("export/x/export.json")) is not None:
        doc["export"] = {"imgsz": export["config"]["imgsz"], "eval_split": export["evaluation"]["split"],
                         "eval_images": export["evaluation"]["images"], "gate_passed": export["gate"]["passed"],
                         "backends": [{"backend": r["backend"], "mAP50": r["mAP50"], "mAP50_95": r["mAP50_95"],
                                       "d_mAP50": r["d_mAP50"], "d_mAP50_ci": r.get("d_mAP50_ci"),
                                       "size_mb": r["size_mb"]} for r in export["results"]]}
    print(json.dumps({k: v for k, v in doc.items() if k not in ("cpu",)}, indent=1))
    if a.out:
        atomic_write_json(a.out, doc)
        print(f"wrote {a.out}")
    failed = [s["step"] for s in steps if s["exit"] != 0]
    return 1 if failed or len(steps) < len(plan) else 0


if __name__ == "__main__":
    sys.exit(main())
