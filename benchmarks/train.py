"""Training throughput (img/s) of adg-yolo and yolo11n at imgsz 320, batch 16, on 400 DroneNet images, this CPU.

    .venv/bin/python benchmarks/train.py                       # both models, bf16 + channels_last (the default)
    .venv/bin/python benchmarks/train.py --cache --compile     # + RAM cache, + torch.compile
    .venv/bin/python benchmarks/train.py --precision fp32 --models yolo11n --threads 2 --workers 2

Two training epochs per model through the real trainer (mosaic, albumentations pipeline, loss, SGD, EMA), no
validation; img/s is that of the second epoch (steady state: oneDNN primitives built, compile done, workers
warm) and counts images through forward + loss + backward + step, loader included. The first epoch's wall time,
which holds any compile, is printed beside it. The reference (Ultralytics, single-threaded, no loader workers,
CPU) runs ~5-6 img/s (yolo11n) and 4-6 (ADG-YOLO) here. Numbers on a shared machine depend on the load: the
script prints the load average before and after.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRONENET = Path(os.environ.get("DSOPS_DRONENET", ROOT.parent / "shared" / "datasets" / "drone-net"))


def dronenet_manifest(out: Path, n: int) -> Path:
    from dsops.ingest import SourceSpec, ingest

    m, _ = ingest([SourceSpec(path=str(DRONENET / "normalized-labels"), format="yolo", subset="generalization",
                              images=str(DRONENET / "images"), classes=str(DRONENET / "drone.names"))],
                  name="dronenet", progress=False)
    m = m.with_samples([s.replace(split="train") for s in m.samples[:n]])
    path = out / "dronenet400.jsonl"
    m.write(path)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["adg-yolo", "yolo11n"])
    ap.add_argument("--images", type=int, default=400)
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--precision", default="auto", choices=["auto", "fp32", "bf16"])
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: all cores)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", action="store_true", help="decoded images in RAM (filled before the first epoch)")
    ap.add_argument("--compile", action="store_true", help="torch.compile the train step")
    args = ap.parse_args()

    from dsops.train.config import TrainConfig
    from dsops.train.record import read_results
    from dsops.train.trainer import train

    with tempfile.TemporaryDirectory() as tmp:
        manifest = dronenet_manifest(Path(tmp), args.images)
        for name in args.models:
            cfg = TrainConfig(model=name, imgsz=args.imgsz, batch=args.batch, epochs=2, workers=args.workers,
                              precision=args.precision, threads=args.threads, plots=False, close_mosaic=0,
                              val_split="none", deterministic=False, cache=args.cache, compile=args.compile)
            load0 = os.getloadavg()[0]
            t0 = time.time()
            run = Path(tmp) / name
            s = train(cfg, manifest, run, progress=False)
            first = float(read_results(run / "results.csv")[0]["time"])
            print(f"{name}: {s['img_s']:.1f} img/s (imgsz {args.imgsz}, batch {args.batch}, {args.images} images, "
                  f"{s['precision']}{', compiled' if args.compile else ''}{', cached' if args.cache else ''}, "
                  f"threads {args.threads or os.cpu_count()}, workers {args.workers}; first epoch {first:.0f} s, "
                  f"wall {time.time() - t0:.0f} s; load average {load0:.1f} -> {os.getloadavg()[0]:.1f})",
                  flush=True)


if __name__ == "__main__":
    main()
