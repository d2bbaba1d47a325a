"""`dsops tags pull`: sample tags set in the FiftyOne App -> a new manifest version."""
from __future__ import annotations

from pathlib import Path

from dsops.commands._common import add_json_flag, emit
from dsops.core.errors import UsageError

NAME = "tags"
HELP = "pull sample tags set in the FiftyOne App into a new manifest version"
DESCRIPTION = """\
dsops tags pull MANIFEST -o NEW_MANIFEST [--dataset NAME] [--drop-excluded] [--snapshot TAGS.json]

Reads every sample's tags from the FiftyOne dataset built by `dsops view MANIFEST` and writes NEW_MANIFEST whose
samples carry them (issue:* tags, derived from validation, are left out). --drop-excluded also drops the samples
tagged `exclude`. The parent version goes into the new manifest's meta; source annotations are never edited.
--snapshot also writes the tags read (key -> tags) to a file, the input of the `tags` pipeline stage.
"""


def add_arguments(p) -> None:
    p.add_argument("action", choices=["pull"], help="pull: database tags -> new manifest")
    p.add_argument("manifest", type=Path, help="the manifest the dataset was built from")
    p.add_argument("-o", "--output", type=Path, required=True, help="new manifest to write")
    p.add_argument("--dataset", help="FiftyOne dataset name (default: the manifest's name)")
    p.add_argument("--db-dir", help="FiftyOne database folder (default: $DSOPS_FIFTYONE_DB_DIR or ./.dsops/fiftyone-db)")
    p.add_argument("--drop-excluded", action="store_true", help="drop samples tagged `exclude`")
    p.add_argument("--snapshot", type=Path, help="also write the tags read from the database to this JSON file")
    add_json_flag(p)


def run(args) -> int:
    from dsops.core.manifest import Manifest
    from dsops.curate.tags import apply_tags, read_tags

    if args.output.resolve() == args.manifest.resolve():
        raise UsageError("the output would overwrite the input manifest", file=str(args.output),
                         fix="write the new version to another file (manifests are versions, not edited in place)")
    manifest = Manifest.read(args.manifest)
    snapshot = read_tags(args.dataset or manifest.name, db_dir=args.db_dir)
    new, summary = apply_tags(manifest, snapshot, drop_excluded=args.drop_excluded)
    if args.snapshot:
        snapshot.write(args.snapshot)
    version = new.write(args.output)
    doc = {**summary, "output": str(args.output), "version": version}
    counts = ", ".join(f"{t} {n}" for t, n in summary["tag_counts"].items()) or "no tags"
    emit(args, doc, f"{args.output}: version {version[:12]} from {manifest.version}: {summary['samples']} samples "
                    f"({summary['changed']} retagged, {summary['dropped_excluded']} excluded dropped); {counts}"
                    + (f"; {summary['prelabel_accepted']} pre-labelled images accepted (tagged prelabel:reviewed)"
                       if summary.get("prelabel_accepted") else ""))
    return 0
