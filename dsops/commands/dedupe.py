"""`dsops dedupe`: exact and near-duplicate clusters and the duplicates whose boxes disagree."""
from __future__ import annotations

from dsops.commands._common import add_dedupe_cache_arg, add_json_flag, emit

NAME = "dedupe"
HELP = "find exact and near-duplicate images (resized, recompressed, slightly cropped), clusters, label conflicts"
DESCRIPTION = """\
Exact duplicates by sha256; near duplicates by perceptual hash (whole image and crop windows, multi-index search)
confirmed by a geometric check (ORB keypoints, RANSAC similarity). Duplicates whose boxes disagree are label
conflicts. Hashes and pair checks are cached by sha256, so a second run reads no image.

--plant N writes N known copies of your own images (resized, recompressed, cropped) into --plant-dir, adds them,
and reports how many the dedupe finds: the way to check the settings on your data. --sheet PNG draws pairs for a
look by eye (the closest-call pairs first).

examples:
  dsops dedupe dronenet.jsonl --report dedupe.json --sheet pairs.png
  dsops dedupe dronenet.jsonl --plant 100 --plant-dir /tmp/planted
  dsops dedupe data.jsonl --threshold 8 --no-verify        # hash distance alone (faster, more false pairs)
"""


def add_arguments(p) -> None:
    from dsops.similarity.duplicates import DedupeConfig

    d = DedupeConfig()
    p.add_argument("manifest", help="manifest (.jsonl)")
    p.add_argument("--report", help="report to write (schemas/dedupe-report.schema.json)")
    p.add_argument("--threshold", type=int, default=d.threshold, help=f"hash distance of candidates (default {d.threshold})")
    p.add_argument("--no-verify", action="store_true", help="no geometric check: hash distance alone decides")
    p.add_argument("--min-inliers", type=int, default=d.min_inliers, help=f"inliers that confirm (default {d.min_inliers})")
    add_dedupe_cache_arg(p)
    p.add_argument("--sheet", help="PNG of near-duplicate pairs side by side, least certain first")
    p.add_argument("--plant", type=int, default=0, metavar="N", help="add N planted copies and report the recall")
    p.add_argument("--plant-dir", help="folder for the planted copies (required with --plant)")
    p.add_argument("--strict", action="store_true", help="exit 1 when there is any label conflict")
    add_json_flag(p)


def run(args) -> int:
    import time

    from dsops.core.errors import UsageError
    from dsops.core.io import atomic_write_json
    from dsops.core.manifest import Manifest
    from dsops.core.progress import progress_bar
    from dsops.curate import dedupe
    from dsops.similarity import duplicates, plant

    manifest = Manifest.read(args.manifest)
    cfg = duplicates.DedupeConfig(threshold=args.threshold, verify=not args.no_verify, min_inliers=args.min_inliers)
    pairs = None
    if args.plant:
        if not args.plant_dir:
            raise UsageError("--plant needs --plant-dir for the copies", fix="e.g. --plant-dir /tmp/planted")
        manifest, pairs = plant.plant(manifest, args.plant_dir, args.plant)
    t0 = time.perf_counter()
    res = duplicates.find_duplicates(manifest, cfg, cache=args.cache or None, progress=progress_bar)
    doc = dedupe.dedupe_report(manifest, res, cfg, time.perf_counter() - t0)
    if pairs is not None:
        doc["planted"] = plant.recall(res.links(), manifest, pairs)
    if args.report:
        atomic_write_json(args.report, doc)
    if args.sheet:
        near = sorted(res.near, key=lambda p: (-(p.distance), p.inliers or 0))
        dedupe.contact_sheet(manifest, [(manifest.samples[p.a].key, manifest.samples[p.b].key,
                                         f"d={p.distance} inliers={p.inliers}  {manifest.samples[p.a].image}")
                                        for p in near], args.sheet)
    s = doc["summary"]
    lines = [f"{s['images']} images: {s['exact_groups']} exact-duplicate sets ({s['exact_extra_copies']} extra "
             f"copies), {s['near_pairs']} near-duplicate pairs (of {s['candidates']} hash candidates), "
             f"{s['clusters']} clusters holding {s['clustered_images']} images (largest {s['largest_cluster']}), "
             f"{s['label_conflicts']} label conflicts {doc['conflict_kinds'] or ''}; {doc['seconds']:.1f} s"]
    if pairs is not None:
        pl = doc["planted"]
        lines.append(f"planted copies found: {pl['found']} of {pl['planted']} "
                     + ", ".join(f"{k} {v['found']}/{v['planted']}" for k, v in pl["by_transform"].items()))
    emit(args, doc, "\n".join(lines))
    return 1 if args.strict and res.conflicts else 0
