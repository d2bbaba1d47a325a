"""Split a manifest into subsets and leak-free, stratified train / val / test splits, with the split report."""
from __future__ import annotations

from pathlib import Path

KIND = "split"
INPUTS = ("manifest",)
OUTPUTS = {"manifest": "manifest.jsonl", "report": "report.json"}
PARAMS_SCHEMA = "stage-split"
DESCRIPTION = "subsets + stratified, group-aware train/val/test split (near duplicates, clips kept together)"


def cache_path(params: dict, context) -> Path | None:
    """The hash cache: params.cache (relative paths inside the workdir), default WORKDIR/cache/dedupe.json."""
    value = params.get("cache", "cache/dedupe.json")
    if value is None:
        return None
    path = Path(value)
    return path if path.is_absolute() else Path(context.workdir) / path


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.manifest import Manifest
    from dsops.split import SplitConfig, split_manifest

    manifest = Manifest.read(inputs["manifest"])
    config = SplitConfig.from_dict({k: v for k, v in params.items() if k != "cache"})
    out, report = split_manifest(manifest, config, cache=cache_path(params, context), progress=context.progress)
    out.write(outputs["manifest"])
    report.write(outputs["report"])
    doc = report.to_dict()
    summary = {"manifest_version": out.version,
               "counts": {sub: {k: report.counts(sub, k) for k in splits} for sub, splits in doc["targets"].items()},
               "multi_image_groups": doc["groups"]["multi_image_groups"],
               "cross_split_pairs": doc["leakage"]["cross_split_pairs"]}
    context.log.info("split %s: %s", out.version, summary["counts"])
    if config.keep and not doc["leakage"]["clean"]:
        context.log.warning("the kept split leaks: %d cross-split duplicate pairs, %d straddling groups (see %s)",
                            doc["leakage"]["cross_split_pairs"], doc["leakage"]["straddling_groups"],
                            outputs["report"])
    off = {f"{sub}/{k}": d for sub, v in doc["deviation"].items() for k, d in v.items() if abs(d) > 1}
    if off:
        context.log.warning("split targets missed by whole groups (achieved - target): %s", off)
    return summary
