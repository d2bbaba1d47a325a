"""Ingest annotation sources (one input per source folder) into a manifest and a balanced validation report."""
from __future__ import annotations

from pathlib import Path

from dsops.core.errors import UsageError

KIND = "ingest"
INPUTS = ()
OPTIONAL_INPUTS = ("class_map",)   # a class-map YAML file (schemas/class-map.schema.json)
EXTRA_INPUTS = True                # every other input is one annotation source (a folder, data.yaml, list, JSON)
OUTPUTS = {"manifest": "manifest.jsonl", "report": "report.json"}
PARAMS_SCHEMA = "stage-ingest"
CODE = ("dsops.ingest", "dsops.formats", "dsops.core", "cv2", "PIL")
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
    options = {k: params[k] for k in ("hair_fraction", "hair_px") if k in params}
    manifest, report = ingest(specs, name=params["name"], class_map=class_map, decode=params.get("decode", True),
                              progress=context.show_progress, **options)
    manifest.write(outputs["manifest"])
    report.write(outputs["report"])
    context.log.info("%s", report.summary())
    counts = report.counts()
    return {"version": manifest.version, "images": len(manifest), "classes": manifest.classes,
            "quarantined": counts["images"]["quarantined"], "boxes": counts["boxes"]["kept"],
            "boxes_dropped": counts["boxes"]["dropped"], "errors": counts["findings"]["error"],
            "warnings": counts["findings"]["warning"], "balanced": report.balanced}


def source_specs(sources: dict, inputs: dict[str, Path]) -> list:
    """One SourceSpec per source input, in input order; params.sources[NAME] says how to read input NAME."""
    from dsops.ingest.ingest import SourceSpec

    unknown = [k for k in sources if k not in inputs]
    if unknown:
        raise UsageError(f"params.sources names {unknown[0]!r}, which is not an input of this stage",
                         fix=f"inputs: {', '.join(inputs) or '(none)'}; each key of sources must be one of them")
    if not inputs:
        raise UsageError("ingest has no source inputs", fix="add inputs: {NAME: a folder or STAGE.OUTPUT}")
    specs = []
    for name, root in inputs.items():
        s = sources.get(name, {})
        sub = {k: str(root / s[k]) for k in ("images", "classes", "labels") if k in s}
        specs.append(SourceSpec(path=str(root / s.get("annotations", ".")), format=s.get("format", "auto"),
                                subset=s.get("subset"), name=s.get("name", name), **sub))
    return specs
