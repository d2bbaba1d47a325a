# Your own annotated folder -> a board-ready INT8 model: ingest -> validate -> split -> curate -> train -> evaluate
# -> export. The folder is anything `dsops ingest` reads: LabelImg VOC XML, YOLO txt + classes.txt, CreateML JSON,
# an Ultralytics data.yaml layout (docs/guides/own-data.md). The split is made afresh so near duplicates never
# straddle train and test; the report audits the folders' own train/ val/ test/ split (split param keep: true keeps it).
#
#   dsops run pipelines/own-data.yaml --set data=PATH/TO/FOLDER                       # outputs in ./work/own-data/
#   dsops run pipelines/own-data.yaml --set data=PATH --set time_budget=3600          # an hour of training
#   dsops run pipelines/own-data.yaml --set data=PATH --set name=birds --workdir work/birds   # a second folder
#   dsops run pipelines/own-data.yaml --set data=PATH --dry-run                       # what would run, and why
#
# A rerun skips every stage whose inputs and params are unchanged; a train stage stopped by Ctrl+C or a crash
# resumes from its last epoch. Stage kinds and their params: `dsops stages`; schema: schemas/pipeline.schema.json.
name: own-data
params:
  data:
    type: path
    description: the annotated folder (LabelImg VOC, YOLO, CreateML, Ultralytics layout)
  name:
    default: own-data
    description: the dataset's name in the manifest (a second folder also wants its own --workdir)
  time_budget:
    type: number
    default: 1800
    description: seconds of training; the budget recipe fits the input size and schedule to them (train --help)
stages:
  ingest:
    kind: ingest
    inputs:
      data: ${data}          # train/ val/ test/ subfolders become one source each, their split recorded
    params:                  # schemas/stage-ingest.schema.json
      name: ${name}
    outputs:
      manifest: ingest/manifest.jsonl
      report: ingest/report.json

  validate:
    kind: validate
    inputs:
      manifest: ingest.manifest
    params:                  # schemas/stage-validate.schema.json
      max_errors: 0          # stop here, with each bad file and its reason, before training sees the data
    outputs:
      report: validate/report.json

  split:
    kind: split
    description: test, val and train without near duplicates across them; the folders' own split is audited
    inputs:
      manifest: ingest.manifest
    params: {seed: 0}        # schemas/stage-split.schema.json: fractions, subsets, near-duplicate grouping
    outputs:
      manifest: split/manifest.jsonl
      report: split/report.json

  curate:
    kind: curate
    inputs:
      manifest: split.manifest
      split_report: split.report
    params: {}               # schemas/stage-curate.schema.json: dedupe thresholds, validation gate, data card
    outputs:
      report: curate/dedupe.json
      validation: curate/validation.json
      card: curate/card

  train:
    kind: train
    description: ADG-YOLO within the time budget (recipe budget; recipe paper is the paper's 640 px, 500 epochs)
    inputs:
      manifest: split.manifest
    params:                  # schemas/train-config.schema.json
      model: adg-yolo
      time_budget: ${time_budget}
      seed: 0
    outputs:
      run: train/run

  evaluate:
    kind: evaluate
    inputs:
      run: train.run
      manifest: split.manifest
    params: {}               # test, else val where the folder has none; at the trained input size
    outputs:
      report: evaluate/report.json
      markdown: evaluate/report.md
      predictions: evaluate/predictions.jsonl

  export:
    kind: export
    description: FP32 ONNX, ONNX Runtime INT8 and RKNN INT8 for the RK3588S, calibrated on 20 val images
    inputs:
      run: train.run
      manifest: split.manifest
    params:                  # schemas/stage-export.schema.json (input size: the trained one)
      calib: {count: 20, seed: 0}
    outputs:
      export: export
