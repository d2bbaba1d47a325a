"""`dsops ingest`: annotation sources -> manifest (JSON Lines) + validation report."""
from __future__ import annotations

from dsops.commands._common import add_format_arg, add_json_flag, add_split_arg, add_subset_arg, emit

NAME = "ingest"
HELP = "read LabelImg VOC/YOLO/CreateML, Ultralytics, darknet or COCO annotations into a checked manifest"
DESCRIPTION = """\
Read one or more annotation sources, check every image (decoded) and box, and write a manifest of the accepted
images plus a report in which every quarantined image and dropped box has its reason.

examples:
  dsops ingest data/normalized-labels --images data/images --classes data/drone.names \\
      --subset generalization --class-map classmap.yaml -o dronenet.jsonl
  dsops ingest labels/ --format voc --images images/ --subset custom -o custom.jsonl
  dsops ingest --config ingest.yaml -o all.jsonl
  dsops ingest labelimg/ --subset custom -o m.jsonl      # labelimg/{train,val,test}/: the folders' split is kept
  dsops ingest val_extra/ --split val -o extra.jsonl      # one source, all in val

Symbolic links you made in the tree (split folders linking to the photos, DVC's cache.type symlink) are followed
and recorded as named; a dangling link is an error finding (link-dangling) for its image, which is quarantined.
Names written inside annotation files never leave the dataset root (path-escapes-root). Exit 1 when no image is
accepted (no manifest is written then).
"""


def add_source_arguments(p) -> None:
    p.add_argument("sources", nargs="*", metavar="SOURCE",
                   help="annotation folder (voc, yolo, createml), data.yaml, darknet list file or COCO JSON")
    add_format_arg(p, default="auto")
    p.add_argument("--images", help="image folder (default: beside the annotations; darknet: the root to "
                                     "resolve list entries under)")
    p.add_argument("--classes", help="class-names file (YOLO classes.txt, darknet .names)")
    p.add_argument("--labels", help="darknet: folder of the YOLO label files")
    add_subset_arg(p, help="subset tag for these sources")
    add_split_arg(p, help="the split every image of these sources is in (a folder of train/ val/ test/ folders "
                          "needs none: each folder's split is taken from its name)")
    p.add_argument("--no-follow-links", dest="follow_links", action="store_false",
                   help="refuse files whose symlink leads out of the dataset root (default: follow links you made; "
                        "names written in annotation files never leave the root)")
    p.add_argument("--name", help="dataset name (default: the first source's folder name)")
    p.add_argument("--class-map", help="class map YAML (rename / merge / drop / classes)")
    p.add_argument("--config", help="ingest config YAML (schemas/ingest.schema.json) instead of SOURCE options")
    p.add_argument("--header-only", action="store_true",
                   help="read image headers only (faster; a corrupt pixel stream goes unnoticed)")


def add_arguments(p) -> None:
    add_source_arguments(p)
    p.add_argument("-o", "--output", required=True, help="manifest to write (.jsonl)")
    p.add_argument("--report", help="validation report to write (default: OUTPUT with .report.json)")
    p.add_argument("--strict", action="store_true", help="exit 1 when any image was quarantined or box dropped")
    add_json_flag(p)


def config_from_args(args):
    from dsops.core.errors import UsageError
    from dsops.ingest import ClassMap, IngestConfig, SourceSpec
    from dsops.ingest import config as ingest_config

    if args.config:
        if args.sources:
            raise UsageError("give sources either on the command line or in --config, not both")
        cfg = ingest_config.load(args.config)
        if args.name:
            cfg.name = args.name
    else:
        if not args.sources:
            raise UsageError("no SOURCE given", fix="name an annotation folder or file, or pass --config FILE")
        specs = [SourceSpec(s, args.format, args.subset, args.images, args.classes, args.labels, split=args.split)
                 for s in args.sources]
        cm = ClassMap.load(args.class_map) if args.class_map else None
        cfg = IngestConfig(args.name or "", specs, cm)  # no name: the first source's name
    if args.header_only:
        cfg.decode = False
    if not args.follow_links:
        cfg.follow_links = False
    return cfg


def run(args) -> int:
    from pathlib import Path

    from dsops.ingest import run as run_ingest

    cfg = config_from_args(args)
    manifest, report = run_ingest(cfg)
    out = Path(args.output)
    report_path = Path(args.report) if args.report else out.with_name(out.name.rsplit(".", 1)[0] + ".report.json")
    report.write(report_path)
    accepted = report.images_accepted > 0
    if accepted:  # an empty manifest would only fail later, far from the cause: none is written
        manifest.write(out)
    doc = {"manifest": str(out) if accepted else None, "version": manifest.version if accepted else None,
           "report": str(report_path), **report.counts(), "balanced": report.balanced}
    tail = (f"wrote {out} (version {manifest.version}) and {report_path}" if accepted else
            f"error: no image was accepted ({report.images_seen} seen, {report.images_quarantined} quarantined); "
            f"{out} not written; the reasons are in {report_path}")
    emit(args, doc, report.summary() + "\n" + tail)
    failed = args.strict and (report.images_quarantined or report.boxes_dropped)
    return 1 if failed or not accepted or not report.balanced else 0
