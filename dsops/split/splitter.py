"""split_manifest: subsets, groups (exact / near / sequence / manifest), stratified assignment, report."""
from __future__ import annotations

import os
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from dsops.core.errors import DataError
from dsops.core.io import atomic_write_json
from dsops.core.manifest import Manifest
from dsops.core.types import SPLITS, Sample
from dsops.split import assign as assign_mod
from dsops.split.audit import audit
from dsops.split.config import SplitConfig, amount
from dsops.similarity import duplicates
from dsops.similarity.groups import Link, build_groups, exact_links
from dsops.split.groups import manifest_group_links, sequence_links

REPORT_KIND = "dsops.split-report"
SCHEMA_VERSION = 1
# Box side (sqrt of area, pixels) bin edges for the histograms; 32 and 96 are COCO's small / medium / large limits.
SIDE_BINS = (0, 8, 16, 32, 64, 96, 128, 256, 512, 1024, 1e9)


@dataclass
class SplitReport:
    doc: dict

    def to_dict(self) -> dict:
        return self.doc

    @property
    def leakage(self) -> dict:
        return self.doc["leakage"]

    def counts(self, subset: str, split: str) -> int:
        return self.doc["counts"].get(subset, {}).get(split, {}).get("images", 0)

    def write(self, path: str | os.PathLike) -> None:
        atomic_write_json(path, self.doc)


def resolve_subsets(manifest: Manifest, config: SplitConfig) -> tuple[list[str], Counter]:
    """Subset of every sample: the sample's own, its source's, the first class rule that fits, else the subset most
    of its source's images got that way (background images and unruled classes follow their folder), else
    ``config.default_subset``. Only ``default_subset: null`` makes a sample left without one an error."""
    rule_of_class: dict[str, str] = {}
    for subset, names in config.subset_rules.items():
        for name in names:
            rule_of_class.setdefault(name, subset)
    source_subset = {s.name: s.subset for s in manifest.sources}
    out: list[str | None] = []
    how = Counter()
    for s in manifest.samples:
        by_rule = [rule_of_class[manifest.classes[b.cls]] for b in s.boxes
                   if 0 <= b.cls < len(manifest.classes) and manifest.classes[b.cls] in rule_of_class]
        if s.subset:
            out.append(s.subset)
            how["sample"] += 1
        elif source_subset.get(s.source):
            out.append(source_subset[s.source])
            how["source"] += 1
        elif by_rule:
            out.append(Counter(by_rule).most_common(1)[0][0])
            how["class rule"] += 1
        else:
            out.append(None)
    by_source: dict[str, Counter] = defaultdict(Counter)
    for s, sub in zip(manifest.samples, out):
        if sub:
            by_source[s.source][sub] += 1
    unresolved = []
    for i, s in enumerate(manifest.samples):
        if out[i]:
            continue
        if by_source.get(s.source):
            out[i] = by_source[s.source].most_common(1)[0][0]
            how["its source's"] += 1
        elif config.default_subset:
            out[i] = config.default_subset
            how[f"default ({config.default_subset})"] += 1
        else:
            unresolved.append(s.key)
    if unresolved:
        raise DataError(f"{len(unresolved)} images have no subset (first: {unresolved[0]}): no ingest tag, no "
                        f"source subset, no class rule matches and the split config sets `default_subset: null`",
                        fix="remove `default_subset: null` from the split config (images then default to "
                            f"{SplitConfig.default_subset!r}), or give the source a subset at ingest (--subset)")
    return out, how


def collect_links(manifest: Manifest, config: SplitConfig, *, hashes: np.ndarray | None = None,
                  cache: str | os.PathLike | None = None,
                  progress: Callable[[Iterable], Iterable] | None = None
                  ) -> tuple[list[Link], duplicates.DuplicateResult | None]:
    """Every link that ties images to one side: exact, near (when enabled), sequence and manifest group."""
    samples = manifest.samples
    links = exact_links(samples)
    dup = None
    if config.near_duplicates.enabled:
        dup = duplicates.find_duplicates(manifest, config.near_duplicates.dedupe_config(), hashes=hashes,
                                         cache=cache, progress=progress)
        links = dup.links()
    links += sequence_links(samples, config.sequence_pattern)
    links += manifest_group_links(samples)
    return links, dup


def split_manifest(manifest: Manifest, config: SplitConfig | None = None, *, hashes: np.ndarray | None = None,
                   cache: str | os.PathLike | None = None,
                   progress: Callable[[Iterable], Iterable] | None = None) -> tuple[Manifest, SplitReport]:
    """Assign every sample a subset and a split. Same manifest + config -> byte-identical output manifest.

    ``hashes`` (N, len(phash.WINDOWS)) skips hashing; ``cache`` is the perceptual-hash sidecar file.
    """
    config = config or SplitConfig()
    samples = manifest.samples
    if not samples:
        raise DataError(f"manifest {manifest.name!r} has no samples to split", fix="ingest some images first")
    if config.keep:
        _check_keepable(manifest)
    subsets, subset_how = resolve_subsets(manifest, config)
    links, dup = collect_links(manifest, config, hashes=hashes, cache=cache, progress=progress)
    components = build_groups(len(samples), links)

    # Source audit: the split the input already carried (e.g. a dataset's own train / test lists).
    source_audit = None
    if any(s.split for s in samples):
        source_audit = audit(samples, links)
        source_audit["split_counts"] = dict(sorted(Counter(str(s.split) for s in samples).items()))

    # A group lives in the subset most of its images belong to; its other images follow it to the same split.
    home: dict[str, list[assign_mod.Group]] = defaultdict(list)
    for comp in components:
        sub = Counter(subsets[i] for i in comp).most_common(1)[0][0]
        strata = Counter()
        for i in comp:
            strata.update(assign_mod.sample_strata(samples[i], manifest.classes))
        home[sub].append(assign_mod.Group(comp[0], tuple(comp), strata))

    split_of: dict[int, str] = {}
    targets_doc, extra_doc = {}, {}
    carved_doc = {}
    if config.keep:  # the user's split as it is: the targets are what it holds (and a val, if it has none)
        split_of = {i: s.split for i, s in enumerate(samples)}
        for sub in sorted(home):
            carved = _carve_val(home[sub], split_of, config.target(sub), config.seed)
            if carved:
                carved_doc[sub] = carved
            held = Counter(split_of[i] for g in home[sub] for i in g.members)
            targets_doc[sub] = {k: held.get(k, 0) for k in SPLITS}
    for sub in sorted(home) if not config.keep else ():
        groups = home[sub]
        n = sum(g.size for g in groups)
        target = config.target(sub)
        n_test, n_val = target.counts(n)
        targets = {"train": n - n_test - n_val, "val": n_val, "test": n_test}
        targets_doc[sub] = targets
        chosen = assign_mod.assign(groups, targets, config.seed)
        if target.extra_test:
            moved = _extra_test(groups, chosen, target, manifest, samples, config.seed)
            extra_doc[sub] = {"classes": list(target.extra_test_classes), "requested": target.extra_test,
                              "moved": moved}
        for g in groups:
            for i in g.members:
                split_of[i] = chosen[g.id]

    group_name = _group_names(samples, components)
    out_samples = [s.replace(subset=subsets[i], split=split_of[i], group=s.group or group_name.get(i))
                   for i, s in enumerate(samples)]
    leakage = audit(out_samples, links)
    if not leakage["clean"] and not config.keep:  # assignment is per component: a bug, never a data problem
        raise AssertionError(f"split separated linked images: {leakage['by_reason']}")

    stats = split_statistics(out_samples, manifest.classes)
    # Whole groups can make a target unreachable (e.g. one clip bigger than the test share): say by how much.
    deviation = {sub: {k: stats["counts"].get(sub, {}).get(k, {}).get("images", 0) - n for k, n in t.items()}
                 for sub, t in targets_doc.items()}
    doc = {
        "kind": REPORT_KIND, "schema_version": SCHEMA_VERSION,
        "manifest": manifest.name, "input_version": manifest.content_hash(),
        "mode": "kept" if config.keep else "split",
        "config": config.to_dict(),
        "subsets_from": dict(sorted(subset_how.items())),
        "targets": targets_doc,
        "deviation": deviation,
        "extra_test": extra_doc,
        "val_carved": carved_doc,
        "groups": _groups_summary(components, links),
        **stats,
        "leakage": leakage,
        "source_split_audit": source_audit,
    }
    if dup is not None:
        doc["near_duplicates"] = {"candidates": dup.candidates, "pairs": len(dup.near),
                                  "exact_links": len(dup.exact), "clusters": len(dup.clusters),
                                  "largest_cluster": max((len(c) for c in dup.clusters), default=0),
                                  "label_conflicts": len(dup.conflicts)}
    out = manifest.with_samples(out_samples, stage="split", parent_version=manifest.content_hash(),
                                split_config=config.to_dict())
    doc["output_version"] = out.content_hash()
    return out, SplitReport(doc)


def _check_keepable(manifest: Manifest) -> None:
    missing = [s for s in manifest.samples if s.split is None]
    if missing:
        by_source = Counter(s.source for s in missing)
        raise DataError(f"keep: {len(missing)} of {len(manifest.samples)} images have no split to keep (first: "
                        f"{missing[0].key}; by source: {dict(by_source)})",
                        fix="ingest them with their split (train/ val/ test/ folders, `--split`, or `split:` per "
                            "source in the ingest config), or split without --keep / keep: false")


def _carve_val(groups: list[assign_mod.Group], split_of: dict[int, str], target, seed: int) -> int:
    """keep: a kept split without val (train/ + test/ folders) gets one from its train groups, as a new split
    would (``target.val`` of what test leaves). Only groups wholly in train move, so nothing new leaks."""
    members = [i for g in groups for i in g.members]
    if any(split_of[i] == "val" for i in members) or not target.val:
        return 0
    in_train = [g for g in groups if all(split_of[i] == "train" for i in g.members)]
    n_test = sum(1 for i in members if split_of[i] == "test")
    n_val = min(amount(target.val, len(members) - n_test), sum(g.size for g in in_train))
    if not n_val:
        return 0
    n_train = sum(g.size for g in in_train)
    chosen = assign_mod.assign(in_train, {"train": n_train - n_val, "val": n_val, "test": 0}, seed)
    moved = 0
    for g in in_train:
        if chosen[g.id] == "val":
            for i in g.members:
                split_of[i] = "val"
            moved += g.size
    return moved


def _extra_test(groups, chosen, target, manifest, samples, seed) -> int:
    """Move whole train groups holding one of ``extra_test_classes`` to test, up to ``extra_test`` images."""
    wanted = {manifest.classes.index(c) for c in target.extra_test_classes if c in manifest.classes}
    missing = [c for c in target.extra_test_classes if c not in manifest.classes]
    if missing:
        raise DataError(f"extra_test_classes names classes the manifest does not have: {', '.join(missing)}",
                        fix=f"use one of: {', '.join(manifest.classes)}")
    candidates = [g for g in groups if chosen[g.id] == "train"
                  and any(b.cls in wanted for i in g.members for b in samples[i].boxes)]
    candidates.sort(key=lambda g: assign_mod.tiebreak(seed, "extra", g.id))
    moved = 0
    for g in candidates:
        if moved + g.size <= target.extra_test:
            chosen[g.id] = "test"
            moved += g.size
    return moved


def _group_names(samples: list[Sample], components: list[list[int]]) -> dict[int, str]:
    """Images without a manifest group that share a component get one: ``auto-<first member's image stem>``."""
    names = {}
    for comp in components:
        if len(comp) > 1:
            name = "auto-" + Path(samples[comp[0]].image).stem
            for i in comp:
                names[i] = name
    return names


def _groups_summary(components: list[list[int]], links: list[Link]) -> dict:
    sizes = [len(c) for c in components]
    return {"groups": len(components), "multi_image_groups": sum(1 for n in sizes if n > 1),
            "largest": max(sizes), "images_in_multi_image_groups": sum(n for n in sizes if n > 1),
            "links": dict(sorted(Counter(l.reason for l in links).items()))}


def split_statistics(samples: list[Sample], classes: list[str]) -> dict:
    """Counts per subset / split / class and box-size histograms per split."""
    counts: dict = {}
    sizes: dict = {}
    sides: dict[str, list[float]] = defaultdict(list)
    for s in samples:
        c = counts.setdefault(s.subset, {}).setdefault(s.split, {"images": 0, "boxes": 0, "background": 0,
                                                                  "classes": {}})
        c["images"] += 1
        c["boxes"] += len(s.boxes)
        c["background"] += not s.boxes
        for b in s.boxes:
            name = classes[b.cls] if 0 <= b.cls < len(classes) else str(b.cls)
            c["classes"][name] = c["classes"].get(name, 0) + 1
            bucket = sizes.setdefault(s.split, dict.fromkeys(assign_mod.SIZE_BUCKETS, 0))
            bucket[assign_mod.size_bucket(b.area)] += 1
            sides[s.split].append(float(np.sqrt(max(b.area, 0.0))))
    order = {k: i for i, k in enumerate(SPLITS)}
    for sub in counts:
        counts[sub] = dict(sorted(counts[sub].items(), key=lambda kv: order.get(kv[0], 9)))
        for c in counts[sub].values():
            c["classes"] = dict(sorted(c["classes"].items()))
    hist = {k: {"side_bins": list(SIDE_BINS[:-1]) + ["inf"],
                "counts": [int(x) for x in np.histogram(v, bins=SIDE_BINS)[0]]}
            for k, v in sorted(sides.items(), key=lambda kv: order.get(kv[0], 9))}
    return {"counts": dict(sorted(counts.items())), "box_sizes": dict(sorted(sizes.items(), key=lambda kv: order.get(kv[0], 9))),
            "box_side_histogram": hist}


def apply_list_splits(manifest: Manifest, lists: dict[str, str | os.PathLike], root: str | os.PathLike | None = None
                      ) -> Manifest:
    """Set each sample's split from a dataset's own list files (darknet train.txt / test.txt), matched by image
    path; paths from another machine are resolved by file name under ``root`` (default: the list's folder)."""
    from dsops.formats import darknet

    by_path = {os.path.realpath(manifest.image_path(s)): i for i, s in enumerate(manifest.samples)}
    split_of: dict[int, str] = {}
    for split, path in lists.items():
        images, _ = darknet.read_list(path, root or Path(path).parent)
        for img in images:
            i = by_path.get(os.path.realpath(img))
            if i is None:
                continue  # listed but not in the manifest (e.g. quarantined at ingest)
            if split_of.get(i, split) != split:
                raise DataError(f"{manifest.samples[i].image} is in both the {split_of[i]} and the {split} list",
                                file=str(path), fix="a dataset's own lists should not overlap; fix the lists")
            split_of[i] = split
    if not split_of:
        raise DataError("no image of the manifest is named in the list files", file=str(next(iter(lists.values()))),
                        fix="pass the manifest of the same dataset, or --root where the listed images live")
    return manifest.with_samples([s.replace(split=split_of.get(i)) for i, s in enumerate(manifest.samples)])


def audit_split(manifest: Manifest, config: SplitConfig | None = None, *, cache: str | os.PathLike | None = None,
                progress: Callable | None = None) -> dict:
    """Leakage audit of the split a manifest already carries: every linked pair or group on two sides."""
    config = config or SplitConfig()
    links, dup = collect_links(manifest, config, cache=cache, progress=progress)
    doc = audit(manifest.samples, links)
    doc["split_counts"] = dict(sorted(Counter(str(s.split) for s in manifest.samples).items()))
    return doc
