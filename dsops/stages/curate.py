"""Curate a manifest: validate it against its files, find duplicates and label conflicts, regenerate its data card.

FiftyOne stays out of this stage on purpose (CI runs it without the App); `dsops view` / `dsops tags pull` are the
interactive side.
"""
from __future__ import annotations

from pathlib import Path

from dsops.core.errors import DataError

KIND = "curate"
INPUTS = ("manifest",)
OPTIONAL_INPUTS = ("split_report",)   # a split stage's report: the card shows its counts and leakage audit
OUTPUTS = {"report": "dedupe.json", "validation": "validation.json", "card": "card"}
PARAMS_SCHEMA = "stage-curate"
DESCRIPTION = "validate + dedupe (exact, near, label conflicts) + data card (CARD/NAME.md and plots)"


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    import json
    import time

    from dsops.core.io import atomic_write_json
    from dsops.core.manifest import Manifest
    from dsops.curate import dedupe
    from dsops.similarity import duplicates
    from dsops.curate.cards import write_card
    from dsops.ingest.validate import validate_manifest
    from dsops.stages.split import cache_path

    manifest = Manifest.read(inputs["manifest"])
    validation = validate_manifest(manifest, decode=params.get("decode", False), progress=context.show_progress)
    max_errors = params.get("max_errors", 0)
    if validation.errors > max_errors:
        raise DataError(f"validation found {validation.errors} errors (max_errors {max_errors}):\n"
                        + validation.summary(), file=str(inputs["manifest"]),
                        fix=f"see `dsops validate {inputs['manifest']}`; fix the data, or raise max_errors")
    cfg = duplicates.DedupeConfig(**{k: params[k] for k in ("threshold", "verify", "min_inliers") if k in params})
    t0 = time.perf_counter()
    res = duplicates.find_duplicates(manifest, cfg, cache=cache_path(params, context), progress=context.progress)
    report = dedupe.dedupe_report(manifest, res, cfg, time.perf_counter() - t0)
    limit = params.get("max_label_conflicts")
    if limit is not None and len(res.conflicts) > limit:
        shown = "\n".join(f"  {c['kind']}: {c['a']} vs {c['b']}" for c in res.conflicts[:10])
        raise DataError(f"{len(res.conflicts)} duplicate pairs have disagreeing boxes (max_label_conflicts "
                        f"{limit}):\n{shown}", file=str(inputs["manifest"]),
                        fix=f"see `dsops dedupe {inputs['manifest']} --report R`; fix the labels or raise the limit")
    split_report = None
    if "split_report" in inputs:
        split_report = json.loads(Path(inputs["split_report"]).read_text(encoding="utf-8"))
    atomic_write_json(outputs["report"], report)
    validation.write(outputs["validation"])
    card = write_card(manifest, outputs["card"], meta=params.get("card"), split_report=split_report,
                      dedupe_report=report, validation=validation.to_dict())
    s = report["summary"]
    context.log.info("curate: %d near pairs, %d clusters, %d label conflicts; card %s", s["near_pairs"],
                     s["clusters"], s["label_conflicts"], card.name)
    return {"manifest_version": manifest.version, "errors": validation.errors, "warnings": validation.warnings,
            "near_pairs": s["near_pairs"], "clusters": s["clusters"], "largest_cluster": s["largest_cluster"],
            "label_conflicts": s["label_conflicts"]}
