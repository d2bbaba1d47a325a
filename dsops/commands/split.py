"""`dsops split`: subsets and leak-free train / val / test splits, or the leakage audit of an existing split."""
from __future__ import annotations

from dsops.commands._common import add_dedupe_cache_arg, add_json_flag, emit, flags_given
from dsops.core.types import SPLITS

NAME = "split"
HELP = "assign subsets and stratified, group-aware train/val/test splits; or audit a split for leakage"
DESCRIPTION = """\
Split a manifest: every image gets a subset (custom / generalization) and a split. Near duplicates (perceptual
hash + geometric check), exact duplicates, frames of one clip (clip12_000341.jpg) and manifest groups always land
on one side; within that, splits are stratified by class and COCO box size and hit the target counts. Defaults are
the ADG-YOLO paper's test shares (generalization 301 of 2664, custom 534 of 2670), and val is 10 % of what test
leaves (training validates on it, the INT8 export calibrates on it). Subsets are the paper's two metric groups:
class `drone` is generalization, drone1-3 custom; an image no class places (a background photo) follows its
source, and a source of other classes is custom (the summary says how each got its subset). The report (schemas/split-report)
counts per subset / split / class, box-size histograms, and the leakage audit (empty for dsops' own splits).

--audit checks the split a manifest already has (from train/ val/ test/ folders or --split at ingest), or the one
a dataset ships (--list), and exits 1 on leakage. --keep writes a manifest that keeps that split as it is, with
the leakage listed in the summary and the report (exit 0: keeping it was asked for); a kept split without val
(train/ + test/ folders) gets one carved from its train groups.

examples:
  dsops split dronenet.jsonl -o dronenet.split.jsonl            # report beside it: dronenet.split.report.json
  dsops split data.jsonl -o split.jsonl --config split.yaml     # schemas/split-config.schema.json
  dsops split dronenet.jsonl --audit --list train=drone-net/train.txt --list test=drone-net/test.txt
  dsops split labelimg.jsonl --audit                            # the split its train/ val/ folders gave it
  dsops split labelimg.jsonl --keep -o kept.jsonl               # keep that split; leakage is reported
"""


def add_arguments(p) -> None:
    p.add_argument("manifest", help="manifest to split (.jsonl)")
    p.add_argument("-o", "--output", help="split manifest to write (required unless --audit)")
    p.add_argument("--config", help="split config YAML (schemas/split-config.schema.json); default: the paper's")
    p.add_argument("--seed", type=int, help="override the config's seed")
    p.add_argument("--report", help="report to write (default: OUTPUT with .report.json; --audit: none)")
    add_dedupe_cache_arg(p)
    p.add_argument("--no-near", action="store_true", help="skip near duplicates (no image is read)")
    p.add_argument("--audit", action="store_true", help="audit the manifest's existing split instead of splitting")
    p.add_argument("--keep", action="store_true",
                   help="keep the manifest's own split (e.g. train/ val/ folders at ingest): resolve subsets and "
                        "groups, write the manifest and report, and list the leakage instead of re-splitting "
                        "(config key keep: true)")
    p.add_argument("--list", action="append", default=[], metavar="SPLIT=FILE",
                   help="take the input's split from a dataset's darknet list file (repeatable: train=train.txt); "
                        "it is audited (--audit), or audited and reported beside the new split")
    p.add_argument("--root", help="--list: folder to resolve the listed file names under (default: the list's)")
    add_json_flag(p)


def _config(args):
    from dataclasses import replace

    from dsops.split import load_split_config

    cfg = load_split_config(args.config)
    cfg = replace(cfg, **flags_given(args, ("seed",)))
    if args.no_near:
        cfg = replace(cfg, near_duplicates=replace(cfg.near_duplicates, enabled=False))
    if args.keep:
        cfg = replace(cfg, keep=True)
    return cfg


def _leak_lines(doc: dict, shown: int = 20) -> list[str]:
    lines = [f"  {p['reason']:<5} d={p.get('distance', 0):<2} {p['split_a']}:{p['a']}  {p['split_b']}:{p['b']}"
             for p in doc["pairs"][:shown]]
    lines += [f"  {g['reason']:<5} group {g['group']} ({g['images']} images) in {g['splits']}"
              for g in doc["groups"][:shown]]
    rest = max(0, len(doc["pairs"]) - shown) + max(0, len(doc["groups"]) - shown)
    if rest:
        lines.append(f"  ... {rest} more (--report FILE lists all)")
    return lines


def run(args) -> int:
    from pathlib import Path

    from dsops.core.errors import UsageError
    from dsops.core.io import atomic_write_json
    from dsops.core.manifest import Manifest
    from dsops.core.progress import progress_bar
    from dsops.split.splitter import apply_list_splits, audit_split, split_manifest

    manifest = Manifest.read(args.manifest)
    cfg = _config(args)
    cache = args.cache or None
    if args.list:
        lists = {}
        for item in args.list:
            split, sep, path = item.partition("=")
            if not sep or split not in SPLITS:
                raise UsageError(f"--list {item!r} is not SPLIT=FILE", fix="e.g. --list test=drone-net/test.txt")
            lists[split] = path
        manifest = apply_list_splits(manifest, lists, args.root)
    if args.audit:
        if not any(s.split for s in manifest.samples):
            raise UsageError("the manifest has no split to audit", file=args.manifest,
                             fix="pass the dataset's list files with --list train=... --list test=..., "
                                 "or split it first with `dsops split -o`")
        doc = audit_split(manifest, cfg, cache=cache, progress=progress_bar)
        if args.report:
            atomic_write_json(args.report, doc)
        counts = ", ".join(f"{k} {v}" for k, v in doc["split_counts"].items())
        lines = [f"audit of {args.manifest} ({counts}): {doc['cross_split_pairs']} cross-split duplicate pairs, "
                 f"{doc['straddling_groups']} straddling clips/groups"] + _leak_lines(doc)
        emit(args, doc, "\n".join(lines))
        return 0 if doc["clean"] else 1
    if not args.output:
        raise UsageError("-o/--output is required to split", fix="e.g. -o data.split.jsonl (or --audit)")
    out, report = split_manifest(manifest, cfg, cache=cache, progress=progress_bar)
    out.write(args.output)
    report_path = args.report or str(Path(args.output).with_suffix("")) + ".report.json"
    report.write(report_path)
    doc = report.to_dict()
    lines = [f"{args.output}: version {out.version}, report {report_path}"]
    for sub, splits in doc["targets"].items():
        got = ", ".join(f"{k} {report.counts(sub, k)}" for k, v in splits.items() if v or report.counts(sub, k))
        lines.append(f"  {sub}: {got}  (target {', '.join(f'{k} {v}' for k, v in splits.items() if v)})")
    lines.append("  subsets from: " + ", ".join(f"{how} {n}" for how, n in doc["subsets_from"].items()))
    if any(how.startswith("default") for how in doc["subsets_from"]):
        lines[-1] += ("  (no class rule or ingest --subset placed those; a split config's default_subset or "
                      "subset_rules changes it)")
    for sub, n in doc["val_carved"].items():
        lines.append(f"  {sub}: the kept split had no val: {n} images of its train groups are val now")
    off = {f"{sub}/{k}": d for sub, v in doc["deviation"].items() for k, d in v.items() if abs(d) > 1}
    if off:
        lines.append(f"  warning: targets missed by whole groups: {off} (see the report's groups; a smaller "
                     "threshold or a --config with counts that fit the clips)")
    if cfg.keep:
        leak = doc["leakage"]
        lines[0] += " (the manifest's own split, kept)"
        if not leak["clean"]:
            lines.append(f"  warning: the kept split leaks: {leak['cross_split_pairs']} cross-split duplicate pairs, "
                         f"{leak['straddling_groups']} straddling clips/groups")
            lines += _leak_lines(leak)
    g = doc["groups"]
    lines.append(f"  {g['multi_image_groups']} groups of 2+ images ({g['images_in_multi_image_groups']} images, "
                 f"largest {g['largest']}); links {g['links']}; cross-split pairs: {doc['leakage']['cross_split_pairs']}")
    if doc["source_split_audit"]:
        a = doc["source_split_audit"]
        lines.append(f"  the input's own split: {a['cross_split_pairs']} cross-split pairs, "
                     f"{a['straddling_groups']} straddling groups")
    emit(args, doc, "\n".join(lines))
    return 0
