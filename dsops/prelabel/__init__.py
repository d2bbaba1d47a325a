"""The labelling loop: a trained model pre-labels images as LabelImg files, people correct them in LabelImg, and
re-ingest tells each box's origin from the sidecar the pre-labelling wrote.

    from dsops.prelabel import prelabel
    summary = prelabel("frames/", "runs/adg", "voc", "frames/")     # writes a.xml ... + .dsops-prelabel.json

    # a person opens frames/ in LabelImg, fixes boxes, presses Space (Verify) or saves, then:
    dsops ingest frames/ -o m.jsonl       # every box: source human | model | model-edited; deleted ones counted

Modules: ``writer`` (model -> LabelImg files), ``measure`` (how much correction a model's pre-labels would need
on an already labelled set; benchmarks/prelabel.py). Below them, as re-ingest needs them without a model:
dsops.formats.prelabel_sidecar (the JSON record, schemas/prelabel.schema.json) and dsops.ingest.origins (files as a
person left them + sidecar -> box origins).
"""
from dsops.formats.prelabel_sidecar import SIDECAR_NAME
from dsops.prelabel.writer import FORMATS, prelabel

__all__ = ["SIDECAR_NAME", "FORMATS", "prelabel"]
