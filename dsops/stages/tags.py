"""Apply curation tags read from the FiftyOne App (a `dsops tags pull --snapshot` file) to a manifest: a new version.

The database itself is not a pipeline input (it changes whenever someone clicks in the App); the snapshot file is,
so the lock file records exactly which tags made the curated manifest, and the stage reruns when they change.
"""
from __future__ import annotations

from pathlib import Path

KIND = "tags"
INPUTS = ("manifest", "tags")
OUTPUTS = {"manifest": "manifest.jsonl"}
PARAMS_SCHEMA = "stage-tags"
CODE = ("dsops.curate.tags", "dsops.prelabel.review", "dsops.core")  # review: prelabel:reviewed tags
DESCRIPTION = "apply App tags (dsops tags pull --snapshot) to a manifest; optionally drop `exclude`-tagged samples"


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.manifest import Manifest
    from dsops.curate.tags import TagSnapshot, apply_tags

    manifest = Manifest.read(inputs["manifest"])
    new, summary = apply_tags(manifest, TagSnapshot.read(inputs["tags"]),
                              drop_excluded=params.get("drop_excluded", False))
    version = new.write(outputs["manifest"])
    context.log.info("%d samples, %d retagged, %d excluded dropped", summary["samples"], summary["changed"],
                     summary["dropped_excluded"])
    return {"version": version, **{k: summary[k] for k in ("parent_version", "samples", "changed",
                                                           "dropped_excluded", "tag_counts")}}
