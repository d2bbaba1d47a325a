# dsops quickstart: synthetic drones -> manifest -> validation -> split -> curate -> train -> evaluate -> INT8 export
# -> deploy_eval, on 2 CPU cores (4 min on an AMD EPYC Zen 5 in bf16, 12-15 min on a Zen 3 in fp32; test mAP50 0.88,
# INT8 within 1 point; see the README), nothing downloaded.
#
#   dsops run pipelines/quickstart.yaml              # outputs, lock file and logs in ./work/quickstart/
#   dsops run pipelines/quickstart.yaml              # again: every stage is skipped (nothing changed)
#   dsops run pipelines/quickstart.yaml --dry-run    # after an edit: what would run, and why
#
# Inputs are STAGE.OUTPUT or paths relative to this file; outputs are relative to the workdir.
# Stage kinds and their params: `dsops stages`; the file's schema: schemas/pipeline.schema.json.
name: quickstart
stages:
  synth:
    kind: synth
    description: LabelImg-style VOC + YOLO labels and exact truth for 1120 synthetic 640x480 frames
    params:                    # schemas/synth.schema.json
      num_images: 1120         # 574 train, 64 val, 482 test: a test split large enough for the INT8 gate
      camera: synth-vga        # 640x480, 4 mm lens, 2.9 um pixels
      classes: [drone1, drone2, drone3]
      max_objects: 3
      background_fraction: 0.1
      width_px: [20, 150]      # box widths from far to near (a short CPU schedule learns >= 20 px drones)
      seed: 0
    outputs:
      dataset: synth/dataset

  ingest:
    kind: ingest
    inputs:
      synth: synth.dataset     # one input per annotation source
    params:                    # schemas/stage-ingest.schema.json
      name: quickstart
      sources:
        synth: {format: voc, subset: custom, annotations: annotations, images: images}
      class_map:
        classes: [drone1, drone2, drone3]   # fixes the class ids (VOC files only carry names)
    outputs:
      manifest: ingest/manifest.jsonl
      report: ingest/report.json

  validate:
    kind: validate
    inputs:
      manifest: ingest.manifest
    params:                    # schemas/stage-validate.schema.json
      max_errors: 0            # any error fails the run here, before training sees the data
    outputs:
      report: validate/report.json

  split:
    kind: split
    inputs:
      manifest: ingest.manifest
    params:                    # schemas/stage-split.schema.json
      seed: 0
      subsets:
        # ~480 test frames, so the INT8 gate's bootstrap interval (about +-0.5 mAP50 points) is narrower than its
        # 1-point limit; val (calibration, in-training validation) is 10 % of what stays for train
        custom: {test: 0.43, val: 0.1}
    outputs:
      manifest: split/manifest.jsonl
      report: split/report.json

  curate:
    kind: curate
    inputs:
      manifest: split.manifest
      split_report: split.report
    params: {}                 # schemas/stage-curate.schema.json: dedupe thresholds, validation gate, card
    outputs:
      report: curate/dedupe.json
      validation: curate/validation.json
      card: curate/card

  train:
    kind: train
    description: ADG-YOLO on the split's train part, validated on val every 5 epochs; bf16 with AMX or AVX512_BF16
    inputs:
      manifest: split.manifest
    params:                    # schemas/train-config.schema.json (defaults: the paper's recipe)
      model: adg-yolo
      imgsz: 320
      # 574 frames seen 15 times rather than 288 seen 30 times: the same 540 steps (optimizer auto -> AdamW) in the
      # same time, and the deployed model no longer takes a cloud for a drone (measured when this recipe was
      # chosen; no results file keeps that run)
      epochs: 15
      batch: 16
      nbs: 16                  # no gradient accumulation: more steps for a short schedule
      close_mosaic: 3
      warmup_epochs: 1
      val_interval: 5
      seed: 0
    outputs:
      run: train/run

  evaluate:
    kind: evaluate
    inputs:
      run: train.run
      manifest: split.manifest
    params: {split: test}      # schemas/stage-evaluate.schema.json: COCO mAP50 / mAP50-95, P, R per class, speed
    outputs:
      report: evaluate/report.json
      markdown: evaluate/report.md
      predictions: evaluate/predictions.jsonl

  export:
    kind: export
    description: FP32 ONNX, ONNX Runtime INT8 and RKNN INT8 (RK3588S, simulator-evaluated), 20 val images to calibrate
    inputs:
      run: train.run
      manifest: split.manifest
    params:                    # schemas/stage-export.schema.json
      imgsz: 320
      calib: {count: 20, seed: 0}
      max_map50_drop: 1.0      # the run fails if INT8 loses > 1 mAP50 point and the loss's 95 % interval excludes 0
    outputs:
      export: export

  deploy_eval:
    kind: deploy_eval
    description: the deployed system on rendered flights with exact truth - detect + EKF track + range with the INT8 model
    inputs:
      model: export.export     # model_file: model-int8.onnx (ONNX Runtime INT8)
    params:                    # schemas/stage-deploy-eval.schema.json
      # drone1 through the 4 mm lens: 142 px at 6 m, 21 px at 40 m, inside the 20-150 px the model trained on
      axial_m: [6.0, 40.0]
      crossing_m: [8.0, 11.0]  # two drones crossing, 107 and 78 px
      # the far drones (21-45 px) reach the 320 px network at 10-22 px, where this short schedule barely finds
      # them: re-detect each target on a crop around it, and search around the track's prediction when the whole
      # frame misses it (`dsops detect --refine`, its default crop: the box fills 30 % of it, at most 2x zoom)
      refine: true
      size_velocity: true      # the approach shrinks the box 7x in 2 s; the paper's random-walk size lags that ramp
      # both flights once per seed (background, drone build, elevation, light), scores pooled: one seed is one draw
      # of those, and one measured model's range error spans 2.7-11.7 % over seeds 0-5 (no results file keeps
      # that run)
      seeds: [0, 1, 2]
    outputs:
      report: deploy_eval/report.json
      plot: deploy_eval/flights.png
