"""`dsops prelabel`: a trained model writes LabelImg files for the images nobody has labelled yet."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit

NAME = "prelabel"
HELP = "pre-label images with a trained model as LabelImg VOC / YOLO / CreateML files (never overwrites)"
DESCRIPTION = """\
Run a detector (a run folder or .pt, an .onnx, an .rknn on the board) on every image that has no annotation yet
and write the file LabelImg itself would save for those boxes (integer corners, LabelImg's own byte layout), so
LabelImg opens each image with the boxes drawn. An image that already has a LabelImg file (in -o or beside the
image) is skipped and listed; nothing is overwritten. Class names come from the model; --class-map renames,
merges or drops them. The sidecar FOLDER/.dsops-prelabel.json (schemas/prelabel.schema.json) records per box the
model, its score and the image's sha256; `dsops ingest FOLDER` reads it back and tells each box's origin:
human, model (unreviewed, or accepted when the file was saved / verified) or model-edited, and counts deletions.

Review in LabelImg: Open Dir = the images, Change Save Dir = FOLDER, pick the format; fix, delete or add boxes;
press Space (Verify Image, VOC and CreateML) on each image you checked, also when nothing needed a change.

examples:
  dsops prelabel frames/ --model runs/adg --format voc -o frames/              # XML beside the images
  dsops prelabel frames/ --model model-int8.onnx --format yolo -o labels/ --conf 0.4
  dsops prelabel frames/ --model runs/adg --format voc -o ann/ --class-map rename.yaml
  dsops ingest ann/ --images frames/ -o v2.jsonl                               # re-ingest: box origins
"""


def add_arguments(p) -> None:
    from dsops.prelabel.writer import FORMATS

    p.add_argument("images", help="a folder of images (not recursive) or one image")
    p.add_argument("--model", required=True, help="run folder (its best.pt), .pt checkpoint, .onnx or .rknn model")
    p.add_argument("--format", required=True, choices=list(FORMATS), help="LabelImg save format")
    p.add_argument("-o", "--out", required=True, metavar="FOLDER",
                   help="where the annotation files go (LabelImg's save dir; may be the image folder)")
    p.add_argument("--conf", type=float, default=0.25, help="confidence threshold for a box (default 0.25)")
    p.add_argument("--iou", type=float, default=0.7, help="NMS IoU threshold (default 0.7)")
    p.add_argument("--max-det", type=int, default=100, help="most boxes per image (default 100)")
    p.add_argument("--imgsz", type=int, help="network input size (default: the model's)")
    p.add_argument("--class-map", help="class-map YAML (schemas/class-map.schema.json) applied to the model's names")
    p.add_argument("--sidecar", help="sidecar path (default FOLDER/.dsops-prelabel.json)")
    add_json_flag(p)


def run(args) -> int:
    from dsops.ingest.classmap import ClassMap
    from dsops.prelabel.writer import prelabel

    class_map = ClassMap.load(args.class_map) if args.class_map else None
    s = prelabel(args.images, args.model, args.format, args.out, conf=args.conf, iou=args.iou, max_det=args.max_det,
                 imgsz=args.imgsz, class_map=class_map, sidecar_path=args.sidecar,
                 progress=not getattr(args, "json", False))
    lines = [f"prelabel: {len(s['written'])} of {s['images']} images pre-labelled as {s['format']} in {s['out']} "
             f"({s['boxes']} boxes at conf >= {s['conf']}, {s['empty']} files without a box); "
             f"{len(s['skipped'])} skipped"]
    for k in s["skipped"][:20]:
        lines.append(f"  skipped {k['image']}: {k['reason']}" + (f" ({k['annotation']})" if k["annotation"] else ""))
    if len(s["skipped"]) > 20:
        lines.append(f"  ... {len(s['skipped']) - 20} more skipped (--json lists all)")
    if s["sidecar"]:
        lines.append(f"sidecar: {s['sidecar']} (keep it beside the files: re-ingest reads it)")
    emit(args, s, "\n".join(lines))
    return 0
