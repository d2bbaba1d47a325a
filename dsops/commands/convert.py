"""`dsops convert`: write a manifest's images and boxes as an Ultralytics, VOC, YOLO, CreateML or COCO dataset."""
from __future__ import annotations

from dsops.cli import add_json_flag, emit

NAME = "convert"
HELP = "write a manifest as an Ultralytics / LabelImg VOC / LabelImg YOLO / CreateML / COCO dataset"
DESCRIPTION = """\
examples:
  dsops convert dronenet.jsonl --to ultralytics out/dronenet-yolo      # images/<split>, labels/<split>, data.yaml
  dsops convert dronenet.jsonl --to voc out/voc --images hardlink
  dsops convert dronenet.jsonl --to coco out/coco --split test         # annotations.json for an evaluator
"""


def add_arguments(p) -> None:
    p.add_argument("manifest", help="manifest (.jsonl) written by dsops ingest")
    p.add_argument("--to", required=True, choices=["ultralytics", "voc", "yolo", "createml", "coco"])
    p.add_argument("out", help="output folder")
    p.add_argument("--images", default="copy", choices=["copy", "hardlink", "symlink"],
                   help="how images get into the output (default: copy)")
    p.add_argument("--split", choices=["train", "val", "test"], help="only samples of this split")
    p.add_argument("--subset", choices=["custom", "generalization"], help="only samples of this subset")
    add_json_flag(p)


def run(args) -> int:
    from dsops import formats
    from dsops.core.manifest import Manifest

    m = Manifest.read(args.manifest)
    samples = m.select(split=args.split, subset=args.subset)
    result = formats.get(args.to).write(m, args.out, samples=samples, images=args.images)
    emit(args, {"format": args.to, **result}, f"wrote {result['images']} images and {result['boxes']} boxes "
         f"as {args.to} to {result['out']}")
    return 0
