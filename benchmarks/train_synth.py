"""Learning, measured: a short CPU schedule on synthetic drones; prints mAP50 / mAP50-95 on the test split.

    .venv/bin/python benchmarks/train_synth.py --out runs/synth          # config: pipelines/train/synth-cpu160.yaml

Renders 200 synthetic 320x240 frames (3 drone classes, 1-2 objects, boxes 24-110 px wide), ingests them, splits
by index 160 / 20 / 20, trains with the given config and evaluates best.pt on the test split.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLASSES = ("drone1", "drone2", "drone3")


def make_manifest(out: Path, n: int) -> Path:
    from dsops.ingest import ClassMap, SourceSpec, ingest
    from dsops.synth import SynthConfig, render_dataset

    cfg = SynthConfig(num_images=n, camera=SynthConfig().camera.with_size(320, 240), classes=CLASSES, max_objects=2,
                      background_fraction=0.05, width_px=(24.0, 110.0), seed=0)
    render_dataset(out / "data", cfg, progress=False)
    m, _ = ingest([SourceSpec(path=str(out / "data" / "annotations"), format="voc", subset="custom",
                              images=str(out / "data" / "images"))], name=f"synth{n}",
                  class_map=ClassMap.from_dict({"classes": list(CLASSES)}), progress=False)
    split = ["train"] * 8 + ["val", "test"]
    path = out / f"synth{n}.jsonl"
    m.with_samples([s.replace(split=split[i % 10]) for i, s in enumerate(m.samples)]).write(path)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/synth")
    ap.add_argument("--config", default=str(ROOT / "pipelines" / "train" / "synth-cpu160.yaml"))
    ap.add_argument("--images", type=int, default=200)
    args = ap.parse_args()

    from dsops.evaluate.run import evaluate_weights
    from dsops.train.config import TrainConfig
    from dsops.train.trainer import train

    out = Path(args.out)
    t0 = time.time()
    manifest = make_manifest(out, args.images)
    cfg = TrainConfig.from_yaml(args.config)
    run = out / f"{cfg.model}-{cfg.imgsz}"
    train(cfg, manifest, run, progress=False)
    t1 = time.time()
    r = evaluate_weights(run, split="test", progress=False)
    print(f"{cfg.model} imgsz {cfg.imgsz}, {cfg.epochs} epochs: test mAP50 {r['mAP50']:.3f} mAP50-95 "
          f"{r['mAP50_95']:.3f} P {r['precision']:.3f} R {r['recall']:.3f}; train wall {t1 - t0:.0f} s")


if __name__ == "__main__":
    main()
