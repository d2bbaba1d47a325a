"""Tag round trip: sample tags set in the FiftyOne App come back as a new manifest version.

Only the manifest changes: source annotation files are never touched. ``issue:*`` tags are derived from validation
findings on every `dsops view`, so they are not copied into the manifest. The policy flag ``drop_excluded`` drops the
samples tagged ``exclude``; ``relabel`` and any other tag just travel with the sample.

Two halves, so a pipeline can record the step: :func:`read_tags` snapshots the database (key -> tags) into a plain
file, :func:`apply_tags` turns manifest + snapshot into the new manifest deterministically.
"""
from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass

from dsops.core.errors import DataError, UsageError
from dsops.core.io import atomic_write_json
from dsops.core.manifest import Manifest
from dsops.curate import fiftyone_db
from dsops.curate.fiftyone_view import INFO_KEY, ISSUE_PREFIX
from dsops.ingest.origins import accept_reviewed_tag

EXCLUDE = "exclude"
SNAPSHOT_KIND = "dsops.tags"


@dataclass(frozen=True)
class TagSnapshot:
    dataset: str
    manifest: str | None           # the manifest name the dataset was built from
    manifest_version: str | None   # the version it was last synced from
    tags: dict[str, list[str]]     # sample key -> curation tags (issue:* removed), sorted

    def to_dict(self) -> dict:
        return {"kind": SNAPSHOT_KIND, "schema_version": 1, "dataset": self.dataset, "manifest": self.manifest,
                "manifest_version": self.manifest_version, "tags": self.tags}

    @classmethod
    def from_dict(cls, d: dict) -> "TagSnapshot":
        return cls(d["dataset"], d.get("manifest"), d.get("manifest_version"),
                   {k: sorted(v) for k, v in d["tags"].items()})

    def write(self, path: str | os.PathLike) -> None:
        atomic_write_json(path, self.to_dict())

    @classmethod
    def read(cls, path: str | os.PathLike) -> "TagSnapshot":
        from dsops.curate.jsonfile import read_json

        return cls.from_dict(read_json(path, "tags", missing_fix="write it with `dsops tags pull --snapshot FILE`"))


def read_tags(dataset: str, *, db_dir=None) -> TagSnapshot:
    """Snapshot the sample tags of a dsops-built FiftyOne dataset from the database."""
    fiftyone_db.connect(db_dir)
    import fiftyone as fo

    if not fo.dataset_exists(dataset):
        known = ", ".join(fo.list_datasets()) or "(none)"
        raise UsageError(f"no FiftyOne dataset named {dataset!r} in {fiftyone_db.resolve_db_dir(db_dir)}",
                         fix=f"known datasets: {known}; build one with `dsops view MANIFEST`, or pass --db-dir")
    ds = fo.load_dataset(dataset)
    info = ds.info.get(INFO_KEY, {})
    keys, tags = ds.values(["key", "tags"]) if len(ds) else ([], [])
    return TagSnapshot(dataset, info.get("manifest"), info.get("manifest_version"),
                       {k: sorted(t for t in (ts or []) if not t.startswith(ISSUE_PREFIX)) for k, ts in zip(keys, tags)})


def apply_tags(manifest: Manifest, snapshot: TagSnapshot, *, drop_excluded: bool = False) -> tuple[Manifest, dict]:
    """The new manifest version: each sample's tags replaced by the snapshot's; returns (manifest, summary)."""
    if snapshot.manifest is not None and snapshot.manifest != manifest.name:
        raise UsageError(f"dataset {snapshot.dataset!r} was built from manifest {snapshot.manifest!r}, "
                         f"not {manifest.name!r}", fix="pass the manifest the dataset was built from")
    keys = {s.key for s in manifest.samples}
    missing = sorted(keys - snapshot.tags.keys())
    extra = sorted(snapshot.tags.keys() - keys)
    if missing or extra:
        example = (missing or extra)[0]
        raise DataError(f"dataset {snapshot.dataset!r} and manifest {manifest.name!r} hold different samples "
                        f"({len(missing)} only in the manifest, {len(extra)} only in the dataset, e.g. {example!r})",
                        fix="refresh the dataset with `dsops view MANIFEST --no-app` (App tags survive a refresh), "
                            "then pull again")
    samples, dropped, changed, accepted = [], 0, 0, 0
    for s in manifest.samples:
        tags = snapshot.tags[s.key]
        if drop_excluded and EXCLUDE in tags:
            dropped += 1
            continue
        if tuple(tags) != tuple(sorted(set(s.tags))):
            changed += 1
        new, was_accepted = accept_reviewed_tag(s.replace(tags=tags))  # prelabel:reviewed set in the App
        accepted += was_accepted
        samples.append(new)
    counts = Counter(t for s in samples for t in s.tags)
    summary = {"dataset": snapshot.dataset, "parent_version": manifest.content_hash(), "samples": len(samples),
               "changed": changed, "dropped_excluded": dropped, "tag_counts": dict(sorted(counts.items()))}
    if accepted:
        summary["prelabel_accepted"] = accepted
    meta = {"stage": "tags-pull", "parent_version": manifest.content_hash(), "fiftyone_dataset": snapshot.dataset,
            "tags": {"drop_excluded": drop_excluded, "dropped": dropped, "changed": changed,
                     "counts": summary["tag_counts"], **({"prelabel_accepted": accepted} if accepted else {})}}
    return manifest.with_samples(samples, **meta), summary
