"""`dsops convert`: write a manifest's images and boxes as an Ultralytics, VOC, YOLO, CreateML or COCO dataset."""
from __future__ import annotations

from dsops.commands._common import add_format_arg, add_json_flag, add_split_arg, add_subset_arg, emit
from dsops.formats.export import IMAGE_MODES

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
    add_format_arg(p, "--to", writing=True, required=True)
    p.add_argument("out", help="output folder")
    p.add_argument("--images", default="copy", choices=IMAGE_MODES,
                   help="how images get into the output (default: copy)")
    add_split_arg(p, help="only samples of this split")
    add_subset_arg(p, help="only samples of this subset")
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
