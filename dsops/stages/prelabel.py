"""Pre-label the images nobody has labelled with a trained model: a LabelImg-ready folder (images + files + sidecar)."""
from __future__ import annotations

from pathlib import Path

KIND = "prelabel"
INPUTS = ("model", "images")       # a run folder (train.run) or model file; a folder of images
OUTPUTS = {"dataset": "dataset"}   # the images (linked or copied), one LabelImg file each, .dsops-prelabel.json
PARAMS_SCHEMA = "stage-prelabel"
DESCRIPTION = ("pre-label unlabelled images with a model as LabelImg VOC / YOLO / CreateML files (a folder to "
               "open in LabelImg; ingest it to get each box's origin)")


def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path], *, context) -> dict:
    from dsops.core.errors import DataError
    from dsops.formats.export import place_image
    from dsops.ingest.classmap import ClassMap
    from dsops.prelabel.writer import existing_annotation, list_inputs, prelabel

    fmt = params.get("format", "voc")
    out = outputs["dataset"]
    out.mkdir(parents=True)
    images = list_inputs(_inside(inputs["images"], params.get("folder", ".")))
    labelled = [p for p in images if existing_annotation(p, p.parent, fmt) is not None]
    todo = [p for p in images if p not in set(labelled)]
    if not todo:
        raise DataError("every image already has an annotation: nothing to pre-label", file=str(inputs["images"]),
                        fix="point the images input at the folder of unlabelled frames")
    for p in todo:  # LabelImg's own layout: the images and their files in one folder (links are followed by ingest)
        place_image(p, out / p.name, params.get("images", "symlink"))
    class_map = ClassMap.from_dict(params["class_map"]) if params.get("class_map") else None
    given = {k: params[k] for k in ("conf", "iou", "max_det", "imgsz") if k in params}  # defaults: prelabel()'s
    s = prelabel(out, inputs["model"], fmt, out, **given, class_map=class_map, progress=context.show_progress,
                 voc_path_dir=context.final_outputs["dataset"])
    context.log.info("pre-labelled %d images (%d boxes, %d without a box); %d already labelled, left out",
                     len(s["written"]), s["boxes"], s["empty"], len(labelled))
    return {"format": fmt, "images": len(s["written"]), "boxes": s["boxes"], "empty": s["empty"],
            "already_labelled": len(labelled), "classes": s["classes"], "model": s["model"], "conf": s["conf"]}


def check(params: dict, inputs: dict[str, Path]) -> None:
    """At pipeline load: params.folder stays inside the images input (only inputs are hashed)."""
    _inside(inputs["images"], params.get("folder", "."))


def _inside(root: Path, sub: str) -> Path:
    import os

    from dsops.core.errors import UsageError

    path = Path(os.path.normpath(os.path.abspath(root / sub)))
    if not path.is_relative_to(Path(os.path.normpath(os.path.abspath(root)))):
        raise UsageError(f"folder: {sub!r} leads outside the images input {root}",
                         fix="make the image folder itself the images input")
    return path
