"""dsops training against the reference (Ultralytics), same DroneNet data and schedule, one run, one table.

    # the full comparison (the default schedule: 400 train / 100 val, imgsz 320, batch 16, 10 epochs, seed 0,
    # SGD lr0 0.01 for both, from scratch); Ultralytics runs in its own venv, never in dsops':
    .venv/bin/python benchmarks/train.py --reference-python /work/refvenv/bin/python --precision fp32 bf16 \\
        --variant optimizer=auto --variant optimizer=AdamW --variant cache=false --out benchmarks/results/train-CPU.json
    .venv/bin/python benchmarks/train.py --fast --cache --compile            # img/s only (2 epochs, no validation)

Rows per model: the reference (or, without --reference-python, its stored figure with date and CPU), then dsops
through the real trainer (dsops.train.trainer.train) once per --precision, then once per --variant (TrainConfig
overrides, at the first precision), each in a fresh process. Columns: train img/s in steady state (median of the
epochs after the first: oneDNN primitives built, any compile done, workers warm; images through forward + loss +
backward + step, loader included), wall time of the whole schedule incl. per-epoch validation, val mAP50 / mAP50-95
of the last epoch's EMA under dsops' evaluator (letterbox, NMS conf 0.001 / IoU 0.7, COCO protocol: for the
reference, its own predictions on the val images, scored here), and for the reference row its own val mAP beside.

The reference side: ``benchmarks/train_reference.py`` under ``--reference-python`` (a scratch venv:
``python3 -m venv REF && REF/bin/pip install torch torchvision ultralytics``), on the same images written as an
Ultralytics dataset (``dsops convert --to ultralytics --images symlink``), from scratch from a model YAML
(adg-yolo: ``reference_yaml``, what ``dsops model yaml`` writes; Ultralytics' own models: its own YAML), offline
(see that script). Threads: both sides get --threads (default: all cores of this process); Ultralytics left to
itself takes min(8, cores - 1) and, on the CPU, no loader workers (it forces workers=0 there; dsops' auto does
the same, --workers N sets dsops'). ``--reference-threads 0`` leaves it its own choice.

--fast keeps the old throughput check: 2 epochs, mosaic on (close_mosaic 0), no validation on the dsops side,
deterministic off; img/s only (Ultralytics still validates after its last epoch: it always does; its img/s leaves
that out, its wall does not).

Data: DroneNet's normalized labels (subset generalization), the first --images samples as train and the next
--val-images as val. Numbers on a shared machine depend on the load: the load average is printed per row.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import json
import multiprocessing
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's dsops, wherever the interpreter's own install points
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))
REFERENCE_SCRIPT = Path(__file__).resolve().with_name("train_reference.py")
# The last full comparison on each CPU this project's machines have been (issue 15; the results files named),
# shown when no reference interpreter is given: the one measured on this kind of CPU (family, model number and the
# ISA flags alike), else the newest, marked as another CPU's. Both sides on all cores, as the benchmark runs them.
_REFERENCE = {"row": "Ultralytics (stored; 2 threads, 0 workers)",
              "versions": {"ultralytics": "8.4.190", "torch": "2.14.1"}, "threads": 2, "workers": 0,
              "schedule": "DroneNet 400 / 100, imgsz 320, batch 16, 10 epochs, SGD lr0 0.01, seed 0"}
STORED_REFERENCE = {
    "adg-yolo": [
        # train-vs-ultralytics-amd-epyc-e10.json; 2026-12-23 on the same kind of machine: 10.64 img/s, 445.5 s, the
        # same mAPs (the machines' day-to-day spread)
        {**_REFERENCE, "date": "2026-12-24", "cpu": "AMD EPYC (Zen 3), 2 cores; avx2, no avx512f, no amx_bf16",
         "cpu_id": {"family": 25, "model_number": 1, "isa": ["avx2"]},
         "img_s": 12.73, "wall_s": 359.0, "mAP50": 0.212, "mAP50_95": 0.066,
         "ultralytics_val": {"mAP50": 0.195, "mAP50_95": 0.053}},
        # train-vs-ultralytics-amd-epyc-zen5-e10.json
        {**_REFERENCE, "date": "2026-12-24",
         "cpu": "AMD EPYC (Zen 5, family 26 model 2), 2 cores; avx2, avx512f, avx512_bf16, no amx_bf16",
         "cpu_id": {"family": 26, "model_number": 2, "isa": ["avx512_bf16", "avx512f", "avx2"]},
         "img_s": 27.8, "wall_s": 165.6, "mAP50": 0.276, "mAP50_95": 0.091,
         "ultralytics_val": {"mAP50": 0.253, "mAP50_95": 0.074}},
    ],
}


def schedule_of(args) -> str:
    """The benchmark's schedule in the words STORED_REFERENCE records it with."""
    return (f"DroneNet {args.images} / {args.val_images}, imgsz {args.imgsz}, batch {args.batch}, {args.epochs} "
            f"epochs, {args.optimizer} lr0 {args.lr0:g}, seed {args.seed}")


def stored_reference(model: str, cpu: dict, schedule: str | None = None) -> dict | None:
    """The stored reference row for ``model`` measured on a CPU like ``cpu`` (dsops.core.cpus.cpu_info), else the
    newest one, its row saying it is another CPU's (its img/s does not compare with this machine's); and where this
    run's ``schedule`` is not the stored one's, saying that too (its wall time and mAP then compare with nothing)."""
    entries = STORED_REFERENCE.get(model)
    if not entries:
        return None
    here = {"family": cpu.get("family"), "model_number": cpu.get("model_number"), "isa": list(cpu.get("isa", []))}
    same = [e for e in entries if e["cpu_id"] == here]
    ref = (same or entries)[-1]
    note = "" if same else "; ANOTHER CPU, not comparable with this one's rows"
    if schedule is not None and schedule != ref["schedule"]:
        note += f"; another schedule ({ref['schedule']}): only its img/s compares"
    return {**ref, "model": model, "row": f"{ref['row']}, {ref['date']}, {ref['cpu']}{note}"}


def dronenet_manifest(out: Path, n_train: int, n_val: int) -> Path:
    from dsops.ingest import SourceSpec, ingest

    m, _ = ingest([SourceSpec(path=str(DRONENET / "normalized-labels"), format="yolo", subset="generalization",
                              images=str(DRONENET / "images"), classes=str(DRONENET / "drone.names"))],
                  name="dronenet", progress=False)
    if len(m.samples) < n_train + n_val:
        raise SystemExit(f"DroneNet has {len(m.samples)} samples, fewer than {n_train} + {n_val}")
    m = m.with_samples([s.replace(split="train") for s in m.samples[:n_train]]
                       + [s.replace(split="val") for s in m.samples[n_train:n_train + n_val]])
    path = out / f"dronenet{n_train}-{n_val}.jsonl"
    m.write(path)
    return path


def parse_variant(text: str) -> dict:
    """'optimizer=AdamW lr0=0.002' -> {"optimizer": "AdamW", "lr0": 0.002} (values read as YAML scalars)."""
    import yaml

    out = {}
    for item in text.replace(",", " ").split():
        key, eq, value = item.partition("=")
        if not eq:
            raise SystemExit(f"--variant {text!r}: {item!r} is not KEY=VALUE")
        out[key] = yaml.safe_load(value)
    return out


def steady(per_epoch: list[float]) -> float | None:
    xs = per_epoch[1:] or per_epoch
    return round(statistics.median(xs), 2) if xs else None


def dsops_row(args, model: str, manifest: Path, run: Path, precision: str, variant: dict) -> dict:
    from dsops.train.config import TrainConfig
    from dsops.train.record import read_results
    from dsops.train.trainer import train

    cfg = TrainConfig(model=model, imgsz=args.imgsz, batch=args.batch, epochs=args.epochs, seed=args.seed,
                      optimizer=args.optimizer, lr0=args.lr0, close_mosaic=args.close_mosaic, workers=args.workers,
                      precision=precision, threads=args.threads, cache=args.cache, compile=args.compile,
                      plots=False, val_split="none" if args.fast else "val",
                      deterministic=False if args.fast else None).replace(**variant)
    load0, t0 = os.getloadavg()[0], time.perf_counter()
    s = train(cfg, manifest, run, progress=False)
    wall = time.perf_counter() - t0
    per_epoch = [float(r["img_s"]) for r in read_results(run / "results.csv")]
    execution = json.loads((run / "run.json").read_text())["execution"]
    label = f"dsops {precision}" + (f" -> {s['precision']}" if precision != s["precision"] else "")
    label += "".join(f", {k}={v}" for k, v in variant.items())
    return {"row": label, "model": model, "precision": s["precision"], "config": cfg.to_dict(),
            "threads": execution["threads"], "workers": execution["workers"], "cache": execution["cache"],
            "img_s": steady(per_epoch), "img_s_per_epoch": per_epoch, "wall_s": round(wall, 1),
            "mAP50": s["final"].get("mAP50"), "mAP50_95": s["final"].get("mAP50_95"), "ultralytics_val": None,
            "load": [round(load0, 2), round(os.getloadavg()[0], 2)], "allocator": execution.get("allocator"),
            # this row's own peak: each row runs in a fresh process (in_fresh_process)
            "max_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}


def in_fresh_process(fn, *args):
    """``fn(*args)`` in a spawned process of its own: no row inherits another's heap, malloc settings, oneDNN
    primitive cache or thread pools (the allocator=system row would otherwise reuse the memory earlier rows kept)."""
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


def reference_row(args, model: str, manifest_path: Path, work: Path) -> dict:
    """Ultralytics in a subprocess of --reference-python; its predictions scored by dsops' evaluator here."""
    import numpy as np
    import yaml

    from dsops import formats
    from dsops.core.cpus import usable_cores
    from dsops.core.manifest import Manifest
    from dsops.evaluate.metrics import evaluate
    from dsops.inference import Detections
    from dsops.models import reference_yaml, resolve

    m = Manifest.read(manifest_path)
    data = work / "ultralytics-data"
    if not (data / "data.yaml").is_file():
        formats.get("ultralytics").write(m, data, images="symlink")
    family, _ = resolve(model)
    if family.startswith("yolo"):  # one Ultralytics ships (yolo11n, yolov8s, ...): its own YAML
        net = f"{model}.yaml"
    else:
        net = str(work / f"{model}.yaml")
        Path(net).write_text(yaml.safe_dump(reference_yaml(model, len(m.classes)), sort_keys=False))
    val = m.select(split="val")
    threads = (args.threads or usable_cores()) if args.reference_threads is None else args.reference_threads
    spec = {"data": str(data / "data.yaml"), "model": net, "imgsz": args.imgsz, "batch": args.batch,
            "epochs": args.epochs, "seed": args.seed, "optimizer": args.optimizer, "lr0": args.lr0,
            "close_mosaic": args.close_mosaic, "deterministic": not args.fast, "cache": bool(args.cache),
            "threads": threads, "val": not args.fast, "project": str(work / f"ultralytics-{model}"),
            "predict": [] if args.fast else [{"key": s.key, "path": str(m.image_path(s))} for s in val],
            "conf": 0.001, "iou": 0.7}
    spec_path, result_path, log = (work / f"ref-{model}.{x}" for x in ("spec.json", "result.json", "log"))
    spec_path.write_text(json.dumps(spec))
    env = {**os.environ, "YOLO_OFFLINE": "1", "YOLO_AUTOINSTALL": "false", "YOLO_VERBOSE": "false",
           "YOLO_CONFIG_DIR": str(work / "ultralytics-config"), "PYTHONPATH": ""}
    if threads:
        env["OMP_NUM_THREADS"] = str(threads)  # else its import sets 1
    else:  # its own choice, untouched by this shell's setting
        env.pop("OMP_NUM_THREADS", None)
    load0 = os.getloadavg()[0]
    with open(log, "w") as f:
        rc = subprocess.run([args.reference_python, str(REFERENCE_SCRIPT), str(spec_path), str(result_path)],
                            stdout=f, stderr=subprocess.STDOUT, env=env, cwd=work).returncode
    if rc:
        raise SystemExit(f"the reference run failed (exit {rc}); its log, {log}, ends:\n"
                         + "\n".join(log.read_text(errors="replace").splitlines()[-25:]))
    r = json.loads(result_path.read_text())
    ours = {"mAP50": None, "mAP50_95": None}
    if r["predictions"]:
        preds = {k: Detections(np.asarray(d["xyxy"], np.float32).reshape(-1, 4), np.asarray(d["conf"], np.float32),
                               np.asarray(d["cls"], np.int64)) for k, d in r["predictions"].items()}
        ours = evaluate(val, preds, list(m.classes), subsets=False)
    per_epoch = [e["img_s"] for e in r["epochs"]]
    label = (f"Ultralytics {r['versions']['ultralytics']} (torch {r['versions']['torch']}, {r['threads']} threads, "
             f"{r['workers']} workers)")
    return {"row": label, "model": model, "precision": "fp32",
            "versions": r["versions"], "threads": r["threads"], "workers": r["workers"], "img_s": steady(per_epoch),
            "img_s_per_epoch": per_epoch, "wall_s": r["wall_s"], "total_s": r["total_s"], "mAP50": ours["mAP50"],
            "mAP50_95": ours["mAP50_95"], "ultralytics_val": r["ultralytics_val"], "predict_s": r["predict_s"],
            "load": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def _f(x, fmt: str) -> str:
    return "–" if x is None else format(x, fmt)


def line(r: dict) -> str:
    return (f"{r['row']}: {_f(r['img_s'], '.1f')} img/s, wall {_f(r['wall_s'], '.0f')} s, "
            f"mAP50 {_f(r['mAP50'], '.3f')} mAP50-95 {_f(r['mAP50_95'], '.3f')}")


def table(rows: list[dict]) -> str:
    lines = ["| model | row | train img/s | wall, schedule incl. val | val mAP50 / mAP50-95 (dsops eval) | "
             "(Ultralytics val) | load |", "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        uv = r.get("ultralytics_val") or {}
        lines.append(f"| {r['model']} | {r['row']} | {_f(r['img_s'], '.1f')} | {_f(r['wall_s'], '.0f')} s | "
                     f"{_f(r['mAP50'], '.3f')} / {_f(r['mAP50_95'], '.3f')} | "
                     f"{_f(uv.get('mAP50'), '.3f')} / {_f(uv.get('mAP50_95'), '.3f')} | "
                     f"{' -> '.join(str(x) for x in r.get('load', [])) or '–'} |")
    for r in rows:
        if "schedule" in r:
            lines.append(f"\n{r['row']}: Ultralytics {r['versions']['ultralytics']} on torch "
                         f"{r['versions']['torch']}, measured on {r['schedule']}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["adg-yolo"])
    ap.add_argument("--images", type=int, default=400, help="training images")
    ap.add_argument("--val-images", type=int, default=100)
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--epochs", type=int, default=None, help="default 10 (--fast: 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--optimizer", default="SGD", help="both sides (default SGD)")
    ap.add_argument("--lr0", type=float, default=0.01, help="both sides")
    ap.add_argument("--close-mosaic", type=int, default=None,
                    help="mosaic off for the last N epochs, both sides (default 10, both trainers' own; --fast: 0)")
    ap.add_argument("--precision", nargs="+", default=["auto"], choices=["auto", "fp32", "bf16"],
                    help="one dsops row each")
    ap.add_argument("--variant", action="append", default=[], metavar="'KEY=VALUE ...'",
                    help="one more dsops row with these TrainConfig overrides (repeatable)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads, both sides (default: all cores)")
    ap.add_argument("--reference-threads", type=int, default=None,
                    help="the reference's threads if not --threads; 0: Ultralytics' own choice")
    ap.add_argument("--workers", type=int, default=None,
                    help="dsops loader workers (default: the trainer's auto, none on the CPU; Ultralytics too uses "
                         "none on the CPU)")
    ap.add_argument("--cache", action=argparse.BooleanOptionalAction, default=None,
                    help="decoded images in RAM on both sides, or on neither (default: each side's own default: "
                         "dsops auto, which caches what fits in a quarter of the free memory; Ultralytics off)")
    ap.add_argument("--compile", action="store_true", help="dsops: torch.compile the train step")
    ap.add_argument("--reference-python", help="a Python with ultralytics installed (a scratch venv)")
    ap.add_argument("--fast", action="store_true", help="img/s only: 2 epochs, no validation, mosaic on")
    ap.add_argument("--work", type=Path, help="keep the runs and the reference's files here (default: a temporary "
                    "folder, deleted)")
    ap.add_argument("--out", type=Path, help="write the results as JSON here (e.g. benchmarks/results/...)")
    args = ap.parse_args()
    args.epochs = args.epochs or (2 if args.fast else 10)
    args.close_mosaic = args.close_mosaic if args.close_mosaic is not None else (0 if args.fast else 10)
    variants = [parse_variant(v) for v in args.variant]

    import torch

    import dsops

    print(f"dsops from {Path(dsops.__file__).parent}", flush=True)
    from dsops.core.cpus import cpu_info, describe_cpu

    cpu = cpu_info()
    load = os.getloadavg()
    print(f"{describe_cpu(cpu)}; dsops {dsops.__version__}, torch {torch.__version__}; "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}", flush=True)
    print(f"DroneNet {args.images} train / {args.val_images} val, imgsz {args.imgsz}, batch {args.batch}, "
          f"{args.epochs} epochs{' (fast: no validation)' if args.fast else ''}, seed {args.seed}, "
          f"{args.optimizer} lr0 {args.lr0}, close_mosaic {args.close_mosaic}, threads {args.threads or 'all'}, "
          f"dsops workers {'auto' if args.workers is None else args.workers}, "
          f"cache {'auto' if args.cache is None else ('on' if args.cache else 'off')}"
          f"{', compiled' if args.compile else ''}",
          flush=True)
    rows = []

    def save() -> None:  # after every row: a run cut short keeps what it measured
        from dsops.core.io import atomic_write_json

        if not args.out:
            return
        doc = {"kind": "dsops.benchmark.train", "schema_version": 1,
               "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "cpu": cpu,
               "versions": {"dsops": dsops.__version__, "torch": torch.__version__,
                            "python": platform.python_version()},
               "load_average_start": list(load),
               "args": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}, "rows": rows}
        atomic_write_json(args.out, doc, indent=1)

    with contextlib.ExitStack() as stack:
        work = args.work or Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="dsops-bench-train-")))
        work.mkdir(parents=True, exist_ok=True)
        manifest = dronenet_manifest(work, args.images, args.val_images)
        for model in args.models:
            if args.reference_python:
                rows.append(reference_row(args, model, manifest, work))
                save()
            elif model in STORED_REFERENCE:
                rows.append(stored_reference(model, cpu, schedule_of(args)))
            else:
                print(f"{model}: no reference row (no --reference-python, no stored figure)", flush=True)
            runs = [(p, {}) for p in args.precision] + [(args.precision[0], v) for v in variants]
            for i, (precision, variant) in enumerate(runs):
                if rows and rows[-1]["model"] == model:
                    print(f"{model}, {line(rows[-1])}", flush=True)
                run = work / f"dsops-{model}-{i}"
                shutil.rmtree(run, ignore_errors=True)  # a kept --work folder from an earlier run
                rows.append(in_fresh_process(dsops_row, args, model, manifest, run, precision, variant))
                save()
            print(f"{model}, {line(rows[-1])}", flush=True)
    print("\n" + table(rows))
    if args.out:
        print(f"wrote {args.out}")


if __name__ == "__main__":
    sys.exit(main())
