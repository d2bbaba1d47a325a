"""GPU check: ADG-YOLO trained by dsops and by Ultralytics, same network, same data, same time, side by side.

The network is the one `dsops model` builds; Ultralytics builds the same layers from ``reference_yaml`` (identical
state_dict keys and shapes: tests/models), so its trained weights load into dsops' network and BOTH are scored by
dsops' evaluator (letterbox, NMS, COCO protocol) on the same test split. Each side trains for a fixed time budget
(dsops ``time_budget``, Ultralytics ``time``): as many epochs as fit, the schedule stretched to them.

Three steps, made for a borrowed GPU machine (one command <= 10 min, ~15 min of GPU time, no network):

  # 1. here, on the CPU side: ingest + split DroneNet's generalization subset, write a compact Ultralytics-layout
  #    copy (images re-encoded only as far as needed to fit the carry limit), the manifest, and the wheels the
  #    GPU image lacks (albumentations, jsonschema, faster-coco-eval, ultralytics, ... for Python 3.12)
  python benchmarks/gpu_train.py prepare --out .gpu             # .gpu*/ is git-ignored: it travels only when carried
  # 2. on the GPU machine, one call per side (each ~7.5 min), .gpu carried (the device tool: carry [".gpu"]):
  bash benchmarks/gpu_train.sh dsops                            # writes $OUT/dsops.json
  bash benchmarks/gpu_train.sh ultralytics                      # writes $OUT/ultralytics.json
  # 3. here: the table
  python benchmarks/gpu_train.py report DIR1/dsops.json DIR2/ultralytics.json

Dry run on the CPU (tiny budget; the Ultralytics side is skipped with a message where ultralytics is not installed):

  python benchmarks/gpu_train.py prepare --out .gpu-dry --no-wheels --max-images 64
  python benchmarks/gpu_train.py run --data .gpu-dry --out runs/gpu-dry --device cpu --budget-s 20 --imgsz 64 \\
      --batch 4 --workers 0

Shims on the Ultralytics side (its library, not its training, is touched): its AMP self-check downloads weights
(offline here, so it is answered "passed": the H100 runs AMP), its results.csv copy into checkpoints needs polars
(40 MB, which does not fit the carry limit beside the data: the copy is left empty), and YOLO_OFFLINE is set.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.metadata as md
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from anywhere: this checkout's dsops
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))
CARRY_LIMIT_MB = 64  # the device tool's limit on everything that travels (repo + carried folders), MiB
SIDES = ("dsops", "ultralytics")
# Third-party modules each side imports at run time (module -> distribution); the preflight checks them first.
NEEDS = {
    "dsops": {"torch": "torch", "numpy": "numpy", "cv2": "opencv-python-headless", "yaml": "pyyaml",
              "jsonschema": "jsonschema", "scipy": "scipy", "PIL": "pillow", "tqdm": "tqdm",
              "matplotlib": "matplotlib", "faster_coco_eval": "faster-coco-eval", "albumentations": "albumentations"},
    "ultralytics": {"ultralytics": "ultralytics", "torchvision": "torchvision"},
}
# Wheels the GPU image ('cuda', Python 3.12) lacks, at the versions this environment runs (KINDS.md lists the image).
WHEELS = ("albumentations", "albucore", "pydantic", "pydantic-core", "annotated-types", "typing-inspection",
          "typing-extensions", "stringzilla", "simsimd", "jsonschema", "jsonschema-specifications", "referencing",
          "rpds-py", "faster-coco-eval")
ULTRALYTICS_WHEELS = ("ultralytics", "ultralytics-thop")
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64",
             "manylinux1_x86_64")


# --- 1. prepare (CPU side) ------------------------------------------------------------------------------------------
def prepare(args) -> int:
    from dsops.cli import main as dsops

    out = Path(args.out).resolve()
    work = out / "work"
    data = out / "dronenet"
    for p in (work, data):
        shutil.rmtree(p, ignore_errors=True)
    work.mkdir(parents=True)
    if args.manifest:
        split = Path(args.manifest)
    else:
        d = Path(args.dronenet)
        _check(dsops(["ingest", str(d / "normalized-labels"), "--images", str(d / "images"), "--classes",
                      str(d / "drone.names"), "--subset", "generalization", "--name", "dronenet", "-o",
                      str(work / "ingested.jsonl")]), "ingest")
        split = work / "split.jsonl"
        _check(dsops(["split", str(work / "ingested.jsonl"), "-o", str(split), "--cache", ""]), "split")
    if args.max_images:
        split = _first(split, args.max_images, work / "small.jsonl")
    wheels = []
    if not args.no_wheels:
        wheels = _download_wheels(out / "whl", args.python_version, args.ultralytics_version)
    _check(dsops(["convert", str(split), "--to", "ultralytics", str(data)]), "convert")
    # what is left of the carry limit after the repo, the wheels and ~3 MiB for the manifest and some slack
    image_mb = args.image_mb or CARRY_LIMIT_MB - _tree_mb(ROOT, tracked=True) - _tree_mb(out / "whl") - 3
    quality = _fit_images(data / "images", image_mb)
    _point_at_copy(split, data, out / "dronenet.jsonl")
    _val_is_test_if_no_val(data / "data.yaml")
    shutil.rmtree(work)
    size = _tree_mb(out) + _tree_mb(ROOT, tracked=True)
    info = {"manifest": "dronenet.jsonl", "root": "dronenet", "jpeg_quality": quality, "wheels": wheels,
            "carry_mb": round(size, 1)}
    (out / "prepared.json").write_text(json.dumps(info, indent=1))
    print(f"prepared {out}: {_count(out / 'dronenet.jsonl')} images "
          f"({'originals' if quality is None else f'JPEG re-encoded at quality {quality}'}), "
          f"{len(wheels)} wheels; repo + {out.name} = {size:.1f} MiB of the {CARRY_LIMIT_MB} MiB carry limit")
    if size > CARRY_LIMIT_MB:
        print(f"too large to carry: lower --image-mb (now {image_mb:.1f})", file=sys.stderr)
        return 1
    return 0


def _check(rc: int, what: str) -> None:
    if rc:
        raise SystemExit(f"{what} failed (exit {rc})")


def _first(split: Path, n: int, out: Path) -> Path:
    from dsops.core.manifest import Manifest

    m = Manifest.read(split)
    keep = []
    for name in ("train", "val", "test"):  # keep every split's share
        part = m.select(split=name)
        keep += part[: max(1, round(n * len(part) / len(m.samples)))] if part else []
    m.with_samples(keep).write(out)
    return out


def _point_at_copy(split: Path, data: Path, out: Path) -> None:
    """The split manifest with every sample pointing at its file in the copy (the pixels both sides train on; the
    boxes stay the manifest's, unrounded), under one source whose root ``load_prepared`` moves on the GPU side."""
    import hashlib

    from dsops.core.manifest import Manifest
    from dsops.core.types import Source
    from dsops.formats.export import output_names

    m = Manifest.read(split)
    names = output_names(m.samples)
    source = Source(name="dronenet", root=str(data), format="ultralytics", subset="generalization")
    samples = []
    for s in m.samples:
        image = Path("images", s.split or "train", names[s.key]).with_suffix(".jpg").as_posix()
        label = Path("labels", s.split or "train", names[s.key]).with_suffix(".txt").as_posix()
        samples.append(s.replace(image=image, sha256=hashlib.sha256((data / image).read_bytes()).hexdigest(),
                                 source=source.name, annotation=label if (data / label).is_file() else None))
    Manifest(m.name, list(m.classes), [source], samples, m.meta).write(out)


def _fit_images(folder: Path, budget_mb: float) -> int | None:
    """Re-encode the JPEGs at the highest quality that fits ``budget_mb`` (None: the originals already fit)."""
    import cv2

    files = sorted(p for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else []
    if sum(p.stat().st_size for p in files) <= budget_mb * 2 ** 20:
        return None
    for q in (95, 90, 85, 80, 75, 70):
        sizes = {}
        for p in files:
            img = cv2.imread(str(p), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
            sizes[p] = buf
        if sum(len(b) for b in sizes.values()) <= budget_mb * 2 ** 20:
            for p, buf in sizes.items():
                p.with_suffix(".jpg").write_bytes(buf.tobytes())
                if p.suffix.lower() != ".jpg":
                    p.unlink()
            return q
    raise SystemExit(f"images do not fit {budget_mb} MiB even at JPEG quality 70: carry fewer (--max-images)")


def _val_is_test_if_no_val(yaml_path: Path) -> None:
    """The paper's generalization split is train / test only: both trainers then validate (pick best.pt) on test,
    the same way, rather than Ultralytics on its training images (what data.yaml says without a val split)."""
    import yaml

    doc = yaml.safe_load(yaml_path.read_text())
    if doc.get("val") == doc.get("train") and "test" in doc:
        doc["val"] = doc["test"]
        yaml_path.write_text(yaml.safe_dump(doc, sort_keys=False))


def _download_wheels(folder: Path, python: str, ultralytics: str | None) -> list[str]:
    folder.mkdir(parents=True, exist_ok=True)
    specs = [f"{n}=={md.version(n)}" for n in WHEELS]
    specs += [f"ultralytics=={ultralytics}" if ultralytics else "ultralytics", "ultralytics-thop"]
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:", "--python-version", python,
           "--implementation", "cp", *[a for p in PLATFORMS for a in ("--platform", p)], "-d", str(folder), *specs]
    subprocess.run(cmd, check=True)
    return sorted(p.name for p in folder.glob("*.whl"))


def _tree_mb(folder: Path, tracked: bool = False) -> float:
    if tracked:
        names = subprocess.run(["git", "ls-files", "-z"], cwd=folder, capture_output=True, text=True).stdout
        files = [folder / n for n in names.split("\0") if n]
    else:
        files = [p for p in folder.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files if p.is_file()) / 2 ** 20


def _count(manifest: Path) -> int:
    from dsops.core.manifest import Manifest

    return len(Manifest.read(manifest).samples)


# --- 2. run (GPU side, or the CPU dry run) --------------------------------------------------------------------------
def preflight(side: str) -> list[str]:
    """Missing distributions for ``side`` (imports only; nothing is installed)."""
    missing = []
    for module, dist in NEEDS[side].items():
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(dist)
    return missing


def load_prepared(data: Path):
    """The manifest prepare wrote, its image root moved to where the copy lies on this machine."""
    from dsops.core.manifest import Manifest

    info = json.loads((data / "prepared.json").read_text())
    m = Manifest.read(data / info["manifest"])
    sources = [dataclasses.replace(s, root=str((data / info["root"]).resolve())) for s in m.sources]
    return Manifest(m.name, list(m.classes), sources, m.samples, m.meta), info


def run(args) -> int:
    import torch

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    data = Path(args.data)
    sides = SIDES if args.side == "both" else (args.side,)
    missing = preflight("dsops")
    if missing:
        raise SystemExit(f"dsops cannot run here: {', '.join(missing)} missing; carry their wheels (prepare writes "
                         f"them to {data}/whl; benchmarks/gpu_train.sh installs them)")
    manifest, info = load_prepared(data)
    mpath = out / "dronenet.jsonl"
    manifest.write(mpath)
    device = _device(args.device)
    print(f"{_device_name(device)}; torch {torch.__version__}; {len(manifest.select(split='train'))} train / "
          f"{len(manifest.select(split='test'))} test images; imgsz {args.imgsz}, batch {args.batch}, "
          f"budget {args.budget_s:.0f} s per side", flush=True)
    for side in sides:
        if side == "ultralytics":
            missing = preflight("ultralytics")
            if missing:
                msg = (f"ultralytics side skipped: {', '.join(missing)} not importable here (carry the ultralytics "
                       f"wheel: prepare downloads it)")
                print(msg, flush=True)
                _write(out / "ultralytics.json", {"side": "ultralytics", "skipped": msg})
                continue
        result = (train_dsops if side == "dsops" else train_ultralytics)(args, manifest, mpath, data, device)
        result.update(side=side, device=_device_name(device), imgsz=args.imgsz, batch=args.batch,
                      budget_s=args.budget_s, jpeg_quality=info.get("jpeg_quality"))
        _write(out / f"{side}.json", result)
        print(_line(result), flush=True)
    report_files([out / f"{s}.json" for s in sides])
    return 0


def _device(name: str):
    from dsops.core.device import resolve_device

    device = resolve_device(name)
    return device if device.type != "cuda" or device.index is not None else resolve_device("cuda:0")


def _device_name(device) -> str:
    import torch

    return torch.cuda.get_device_name(device) if device.type == "cuda" else f"CPU ({os.cpu_count()} cores)"


def _precision(device) -> str:
    from dsops.core.device import resolve_precision

    return resolve_precision("auto", device)


def _memory(device) -> dict:
    import torch

    if device.type != "cuda":
        return {"gpu_mem_gib": None, "gpu_mem_reserved_gib": None}
    return {"gpu_mem_gib": round(torch.cuda.max_memory_allocated(device) / 2 ** 30, 2),
            "gpu_mem_reserved_gib": round(torch.cuda.max_memory_reserved(device) / 2 ** 30, 2)}


def _reset_memory(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats(device)


def evaluate_test(weights: Path, mpath: Path, args, device) -> dict:
    """Both sides' weights through dsops' evaluator: same letterbox, NMS (conf 0.001, IoU 0.7), COCO protocol."""
    from dsops.evaluate.run import evaluate_weights

    r = evaluate_weights(weights, manifest=mpath, split="test", imgsz=args.imgsz, device=str(device),
                         precision="fp32", out_dir=None, progress=False, batch=32)
    return {"mAP50": r["mAP50"], "mAP50_95": r["mAP50_95"], "test_images": r["images"]}


def train_dsops(args, manifest, mpath: Path, data: Path, device) -> dict:
    import csv

    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    run_dir = Path(args.out) / "dsops-run"
    shutil.rmtree(run_dir, ignore_errors=True)
    has_val = bool(manifest.select(split="val"))
    cfg = TrainConfig(model=args.model, imgsz=args.imgsz, batch=args.batch, epochs=10_000, time_budget=args.budget_s,
                      val_split="val" if has_val else "test", workers=args.workers, device=str(device),
                      cache=args.cache, compile=args.compile, plots=False, seed=0)
    _reset_memory(device)
    t0 = time.time()
    summary = train(cfg, mpath, run_dir, progress=False)
    wall = time.time() - t0
    memory = _memory(device)
    rows = list(csv.DictReader(open(run_dir / "results.csv")))
    per_epoch = [float(r["img_s"]) for r in rows]
    n_train = len(manifest.select(split="train"))
    return {"epochs": len(rows), "precision": summary["precision"], "train_s": round(wall, 1),
            "img_s": _steady(per_epoch), "img_s_wall": round(n_train * len(rows) / wall, 1), **memory,
            **evaluate_test(run_dir / "best.pt", mpath, args, device)}


def train_ultralytics(args, manifest, mpath: Path, data: Path, device) -> dict:
    import torch
    import yaml

    out = Path(args.out)
    os.environ.setdefault("YOLO_OFFLINE", "1")                       # no network: don't try
    os.environ.setdefault("YOLO_CONFIG_DIR", str(out / "ultralytics-config"))  # settings file: not in $HOME
    from ultralytics import YOLO
    from ultralytics.engine import trainer as ul_trainer

    from dsops.models import build_model, reference_yaml
    from dsops.models.checkpoint import save_checkpoint
    from dsops.train.config import TrainConfig

    ul_trainer.check_amp = lambda model: True  # its AMP self-check downloads yolo weights (see the module docstring)
    ul_trainer.BaseTrainer.read_results_csv = lambda self: {}  # needs polars (not carried)
    names = list(manifest.classes)
    net = out / f"{args.model}.yaml"
    net.write_text(yaml.safe_dump(reference_yaml(args.model, len(names)), sort_keys=False))
    precision = _precision(device)
    epoch_s: list[float] = []
    n_train = len(manifest.select(split="train"))
    marks = {}

    def epoch_start(trainer):
        _sync(device)
        marks["t"] = time.time()

    def epoch_end(trainer):  # before its validation: the training part of the epoch, as dsops' img_s counts it
        _sync(device)
        epoch_s.append(time.time() - marks["t"])

    model = YOLO(str(net), task="detect")
    model.add_callback("on_train_epoch_start", epoch_start)
    model.add_callback("on_train_epoch_end", epoch_end)
    shutil.rmtree(out / "ultralytics-run", ignore_errors=True)
    _reset_memory(device)
    t0 = time.time()
    model.train(data=str(_data_yaml_here(data, out)), imgsz=args.imgsz, batch=args.batch,
                epochs=10_000, time=args.budget_s / 3600, device=0 if device.type == "cuda" else "cpu",
                workers=args.workers, cache="ram" if args.cache else False,
                amp=("bf16" if precision == "bf16" else True) if device.type == "cuda" else False, plots=False, seed=0, deterministic=False, project=str(out.resolve()),
                name="ultralytics-run", exist_ok=True, verbose=False)
    wall = time.time() - t0
    memory = _memory(device)
    best = out / "ultralytics-run" / "weights" / "best.pt"
    # its weights into dsops' network (same keys and shapes), as a dsops checkpoint for the shared evaluator
    dsops_net = build_model(args.model, nc=len(names))
    dsops_net.load_state_dict({k: v.float() for k, v in YOLO(str(best)).model.state_dict().items()})
    cfg = TrainConfig(model=args.model, imgsz=args.imgsz, batch=args.batch)
    pt = out / "ultralytics-best-as-dsops.pt"
    save_checkpoint(pt, {"model_config": dsops_net.config.to_dict(), "model": dsops_net.state_dict(), "names": names,
                         "epoch": len(epoch_s) - 1, "train_config": cfg.to_dict(), "metrics": {},
                         "run": {"trained_by": "ultralytics " + md.version("ultralytics")}})
    images = [n_train / s for s in epoch_s if s > 0]
    return {"epochs": len(epoch_s), "precision": precision if device.type == "cuda" else "fp32",
            "ultralytics": md.version("ultralytics"), "train_s": round(wall, 1), "img_s": _steady(images),
            "img_s_wall": round(n_train * len(epoch_s) / wall, 1), **memory, **evaluate_test(pt, mpath, args, device)}


def _data_yaml_here(data: Path, out: Path) -> Path:
    """The copy's data.yaml with ``path`` set to where the copy lies on this machine (prepare wrote its own)."""
    import yaml

    root = (data / json.loads((data / "prepared.json").read_text())["root"]).resolve()
    doc = yaml.safe_load((root / "data.yaml").read_text())
    doc["path"] = str(root)
    path = out / "data.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path.resolve()


def _sync(device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _steady(per_epoch: list[float]) -> float | None:
    """Median img/s over the epochs after the first (which holds cuDNN autotuning, worker start, any compile)."""
    xs = per_epoch[1:] or per_epoch
    return round(statistics.median(xs), 1) if xs else None


def _write(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc, indent=1))


def _line(r: dict) -> str:
    return (f"{r['side']}: {r['epochs']} epochs in {r['train_s']:.0f} s, {r['img_s']} img/s ({r['precision']}), "
            f"test mAP50 {100 * r['mAP50']:.1f} mAP50-95 {100 * r['mAP50_95']:.1f}")


# --- 3. report --------------------------------------------------------------------------------------------------
ROWS = (("device", "device", "{}"), ("budget per side, s", "budget_s", "{:.0f}"), ("epochs in the budget", "epochs", "{}"),
        ("precision", "precision", "{}"), ("train img/s (median epoch after the first)", "img_s", "{:.1f}"),
        ("img/s over the whole run (validation included)", "img_s_wall", "{:.1f}"),
        ("peak GPU memory allocated, GiB", "gpu_mem_gib", "{:.2f}"),
        ("peak GPU memory reserved, GiB", "gpu_mem_reserved_gib", "{:.2f}"),
        ("test mAP50 (dsops evaluator)", "mAP50", "{:.2%}"), ("test mAP50-95 (dsops evaluator)", "mAP50_95", "{:.2%}"))


def report_files(paths) -> None:
    results = [json.loads(Path(p).read_text()) for p in paths if Path(p).is_file()]
    if not results:
        return
    head = [r["side"] + (f" {r['ultralytics']}" if r.get("ultralytics") else "") for r in results]
    print("\n| | " + " | ".join(head) + " |\n|---|" + "---:|" * len(results))
    for label, key, fmt in ROWS:
        cells = []
        for r in results:
            v = r.get(key)
            cells.append("skipped" if "skipped" in r else ("–" if v is None else fmt.format(v)))
        print(f"| {label} | " + " | ".join(cells) + " |")
    for r in results:
        if "skipped" in r:
            print(r["skipped"])


def report(args) -> int:
    report_files(args.results)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("prepare", help="CPU side: ingest + split + compact copy + wheels")
    p.add_argument("--dronenet", default=str(DRONENET))
    p.add_argument("--manifest", help="a split manifest to use instead of ingesting and splitting DroneNet")
    p.add_argument("--out", default=".gpu")
    p.add_argument("--max-images", type=int, help="keep about this many images (dry runs)")
    p.add_argument("--image-mb", type=float,
                   help="MiB the images may take (default: what the repo and wheels leave of the carry limit)")
    p.add_argument("--no-wheels", action="store_true", help="download no wheels (dry runs)")
    p.add_argument("--python-version", default="3.12", help="the GPU image's Python (default 3.12)")
    p.add_argument("--ultralytics-version", help="default: the newest on PyPI")
    p.set_defaults(fn=prepare)
    p = sub.add_parser("run", help="train and evaluate one side or both")
    p.add_argument("--data", default=".gpu", help="the folder prepare wrote")
    p.add_argument("--out", default="runs/gpu")
    p.add_argument("--side", choices=(*SIDES, "both"), default="both")
    p.add_argument("--model", default="adg-yolo")
    p.add_argument("--device", default="cuda", help="cuda | cpu (dry run) | auto")
    p.add_argument("--budget-s", type=float, default=330.0, help="training seconds per side (default 330)")
    p.add_argument("--imgsz", type=int, default=640)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--workers", type=int, default=8)
    p.add_argument("--no-cache", dest="cache", action="store_false", help="no RAM image cache (both sides)")
    p.add_argument("--compile", action="store_true", help="dsops: torch.compile (its minutes count in the budget)")
    p.set_defaults(fn=run)
    p = sub.add_parser("report", help="the side-by-side table from run's JSON files")
    p.add_argument("results", nargs="+")
    p.set_defaults(fn=report)
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":
    sys.exit(main())
