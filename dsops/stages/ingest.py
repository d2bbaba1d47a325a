"""Ingest annotation sources (one input per source folder) into a manifest and a balanced validation report."""
from __future__ import annotations

from pathlib import Path

from dsops.core.errors import DataError, UsageError

KIND = "ingest"
INPUTS = ()
OPTIONAL_INPUTS = ("class_map",)   # a class-map YAML file (schemas/class-map.schema.json)
EXTRA_INPUTS = True                # every other input is one annotation source (a folder, data.yaml, list, JSON)
OUTPUTS = {"manifest": "manifest.jsonl", "report": "report.json"}
PARAMS_SCHEMA = "stage-ingest"
CODE = ("dsops.ingest", "dsops.formats", "dsops.core", "dsops.prelabel", "cv2", "PIL")  # prelabel: box origins
DESCRIPTION = "read annotation sources (VOC, YOLO, ...) into a manifest + report; bad images are quarantined"


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.ingest.classmap import ClassMap
    from dsops.ingest.ingest import ingest

    source_inputs = {k: v for k, v in inputs.items() if k not in OPTIONAL_INPUTS}
    specs = source_specs(params.get("sources", {}), source_inputs)
    class_map = ClassMap.load(inputs["class_map"]) if "class_map" in inputs else None
    if "class_map" in params:
        if class_map is not None:
            raise UsageError("class map given twice: as the input class_map and as params.class_map",
                             fix="keep one of them")
        class_map = ClassMap.from_dict(params["class_map"])
    options = {k: params[k] for k in ("hair_fraction", "hair_px", "follow_links") if k in params}
    manifest, report = ingest(specs, name=params["name"], class_map=class_map, decode=params.get("decode", True),
                              progress=context.show_progress, **options)
    report.write(outputs["report"])
    if not report.images_accepted:
        raise DataError(f"no image was accepted ({report.images_seen} seen, {report.images_quarantined} "
                        "quarantined): an empty manifest would only fail later", file=str(outputs["report"]),
                        fix="read the report's findings (`dsops validate --codes` explains each code)")
    manifest.write(outputs["manifest"])
    context.log.info("%s", report.summary())
    counts = report.counts()
    return {"version": manifest.version, "images": len(manifest), "classes": manifest.classes,
            "quarantined": counts["images"]["quarantined"], "boxes": counts["boxes"]["kept"],
            "boxes_dropped": counts["boxes"]["dropped"], "errors": counts["findings"]["error"],
            "warnings": counts["findings"]["warning"], "balanced": report.balanced}


def check(params: dict, inputs: dict[str, Path]) -> None:
    """At pipeline load: every params.sources key is a source input and its sub-paths stay inside it."""
    source_paths(params.get("sources", {}), {k: v for k, v in inputs.items() if k not in OPTIONAL_INPUTS})


def source_specs(sources: dict, inputs: dict[str, Path]) -> list:
    """One SourceSpec per source input, in input order; params.sources[NAME] says how to read input NAME."""
    from dsops.ingest.ingest import SourceSpec

    return [SourceSpec(path=str(paths.pop("annotations")), format=sources.get(name, {}).get("format", "auto"),
                       subset=sources.get(name, {}).get("subset"), name=sources.get(name, {}).get("name", name),
                       split=sources.get(name, {}).get("split"), **{k: str(v) for k, v in paths.items()})
            for name, paths in source_paths(sources, inputs).items()]


def source_paths(sources: dict, inputs: dict[str, Path]) -> dict[str, dict[str, Path]]:
    unknown = [k for k in sources if k not in inputs]
    if unknown:
        raise UsageError(f"sources names {unknown[0]!r}, which is not an input of this stage",
                         fix=f"inputs: {', '.join(inputs) or '(none)'}; each key of sources must be one of them")
    if not inputs:
        raise UsageError("ingest has no source inputs", fix="add inputs: {NAME: a folder or STAGE.OUTPUT}")
    out = {}
    for name, root in inputs.items():
        s = {"annotations": ".", **sources.get(name, {})}
        out[name] = {k: _inside(root, s[k], f"sources.{name}.{k}")
                     for k in ("annotations", "images", "classes", "labels") if k in s}
    return out


def _inside(root: Path, sub: str, key: str) -> Path:
    """Sub-paths must stay inside their input: only inputs are hashed, so a file outside would go unnoticed.
    Checked as spelled (``..`` applied, links not resolved): a symlinked folder the user placed in the input is
    part of it, and the input hash reads through it."""
    import os

    path = Path(os.path.normpath(os.path.abspath(root / sub)))
    if not path.is_relative_to(Path(os.path.normpath(os.path.abspath(root)))):
        raise UsageError(f"{key}: {sub!r} leads outside the input folder {root}",
                         fix="make the folder holding both annotations and images the input, "
                             "or add the other folder as an input of its own")
    return path
