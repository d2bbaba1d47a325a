"""How much correction a model's pre-labels need: pre-label a labelled set as if it were unlabelled and compare.

    .venv/bin/python benchmarks/prelabel.py --model work/models/qs0-e20 \
        --dataset work/quickstart/split/manifest.jsonl                    # a manifest: its test split
    .venv/bin/python benchmarks/prelabel.py --model runs/dn/best.pt --dataset labelimg/ --conf 0.25 0.4 0.5
    .venv/bin/python benchmarks/prelabel.py --model m.onnx --dataset dn/normalized-labels --images dn/images \
        --classes dn/drone.names --class-map merge.yaml             # a YOLO folder; the model's names mapped

--dataset: a manifest (.jsonl; --split, default its test split when it has one) or any folder ingest reads (LabelImg
VOC / YOLO / CreateML, Ultralytics data.yaml, ...). Per threshold, the share of true boxes that need no correction
(IoU >= 0.9, right class), a move (0.5-0.9), a new class, or are missed; the pre-labels that are false; and the
share of images a person need not touch (dsops.prelabel.measure). Prints the table (and --json the document).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", required=True, help="run folder, .pt, .onnx (or .rknn on the board)")
    p.add_argument("--dataset", required=True, help="manifest .jsonl or a labelled folder / data.yaml")
    p.add_argument("--split", choices=["train", "val", "test"], help="only this split (manifest default: test)")
    p.add_argument("--images", help="image folder of a folder dataset (default: beside the annotations)")
    p.add_argument("--format", default="auto", help="format of a folder dataset (default: auto)")
    p.add_argument("--classes", help="class-names file of a YOLO folder (default: its classes.txt)")
    p.add_argument("--dataset-class-map", help="class map applied when ingesting a folder dataset")
    p.add_argument("--limit", type=int, help="only the first N images (quick looks)")
    p.add_argument("--conf", type=float, nargs="+", default=[0.25], help="thresholds (default 0.25)")
    p.add_argument("--iou", type=float, default=0.7)
    p.add_argument("--imgsz", type=int)
    p.add_argument("--class-map", help="class map applied to the model's names (to match the set's)")
    p.add_argument("--threads", type=int, default=1, help="torch / ONNX Runtime threads (default 1)")
    p.add_argument("--json", help="also write the result document here")
    a = p.parse_args(argv)

    import torch

    from dsops.inference import load_backend, model_file
    from dsops.ingest.classmap import ClassMap
    from dsops.prelabel.measure import load_dataset, measure, table

    torch.set_num_threads(a.threads)
    weights = model_file(a.model)
    kwargs = {"threads": a.threads} if weights.suffix == ".onnx" else {}
    backend = load_backend(weights, a.imgsz, **kwargs)
    dcm = ClassMap.load(a.dataset_class_map) if a.dataset_class_map else None
    manifest, samples, what = load_dataset(a.dataset, split=a.split, images=a.images, fmt=a.format,
                                           classes=a.classes, class_map=dcm)
    if a.limit:
        samples = samples[: a.limit]
        what += f", first {len(samples)} images"
    cm = ClassMap.load(a.class_map) if a.class_map else None
    res = measure(backend, manifest, samples, confs=a.conf, iou=a.iou, class_map=cm, progress=True)
    res.update(model=str(weights), dataset=what, imgsz=list(backend.imgsz))
    print(f"model {weights} ({backend.kind}, {backend.imgsz[1]}x{backend.imgsz[0]}) on {what}: {res['images']} "
          f"images, {res['seconds']} s")
    if res["classes_not_in_dataset"]:
        print(f"note: model classes {res['classes_not_in_dataset']} are not in the set (their boxes count as false; "
              "--class-map renames)")
    print(table(res))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
