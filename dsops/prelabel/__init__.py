"""The labelling loop: a trained model pre-labels images as LabelImg files, people correct them in LabelImg, and
re-ingest tells each box's origin from the sidecar the pre-labelling wrote.

    from dsops.prelabel import prelabel
    summary = prelabel("frames/", "runs/adg", "voc", "frames/")     # writes a.xml ... + .dsops-prelabel.json

    # a person opens frames/ in LabelImg, fixes boxes, presses Space (Verify) or saves, then:
    dsops ingest frames/ -o m.jsonl       # every box: source human | model | model-edited; deleted ones counted

Modules: ``sidecar`` (the JSON record, schemas/prelabel.schema.json), ``writer`` (model -> LabelImg files),
``review`` (files as a person left them + sidecar -> box origins), ``measure`` (how much correction a model's
pre-labels would need on an already labelled set; benchmarks/prelabel.py).
"""
from dsops.prelabel.sidecar import SIDECAR_NAME
from dsops.prelabel.writer import FORMATS, prelabel

__all__ = ["SIDECAR_NAME", "FORMATS", "prelabel"]
