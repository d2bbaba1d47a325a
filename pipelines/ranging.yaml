# The ranging benchmark (benchmarks/results/ranging-synth.json, the docs' Benchmarks > Monocular ranging: monocular
# ranging as in the paper's Table 9) in one command:
#
#   dsops run pipelines/ranging.yaml                 # outputs, lock file and logs in ./work/ranging/
#   cat work/ranging/range_eval/table.txt            # the table (report.json: schemas/range-eval.schema.json)
#
# synth: the two data sets of pipelines/train/ranging-synth640.yaml's header (2400 renders of the `synth` camera,
# 1920x1080, 12 mm; 1400 at random pose, 1000 facing the camera) -> ingest -> split (train 2030 / val 130 /
# test 240) -> train: ADG-YOLO at 640 with that recipe -> range_eval: benchmarks/ranging.py --refine --calibrate 8
# on the trained run (its best.pt). The results file's rows are the table's columns: exact boxes = truth, simulated
# detector + EKF = sim-ekf, raw boxes = model-raw, EKF with size velocity = model-ekf-sv, --refine = zoom-raw /
# zoom-ekf-sv, f/s calibrated from 8 frames = zoom-cal.
#
# Wall time on 2 CPU cores. Measured (2026-12-15, the recipe's header): training 88 min in bf16 (the record does not
# name the CPU; bf16 at that rate points to one with AMX). Run end to end 2026-12-17 on a 2-core AMD EPYC without
# AMX (fp32), fresh clone, exit 0: 2 h 32 min in all. synth_random 104 s, synth_fixed 75 s, ingest 31 s, split
# 0.5 s, train 8502 s (epochs 1-5 at 3.0-3.3 img/s, 6-11 at 2.2-2.5 img/s with nothing else running: the machine
# slowed), range_eval 418 s. That fp32 model's table is in benchmarks/results/ranging-synth.json (zoom-raw 2.73 % / 2.80 %, against the bf16
# model's 0.98 % / 2.23 %). tests/pipeline/test_ranging_pipeline.py checks that the stages are the recipe header's
# commands and the recipe file's settings, and (shrunk to 24 small images) that its data stages write the same
# manifest and split versions as those commands.
#
# precision: auto, where the recipe says bf16. auto is bf16 on CPUs with bf16 in hardware (AMX, AVX512_BF16; so
# on the measured machine it trains exactly as the table's detector did) and fp32 elsewhere (bf16 emulated with
# AVX2 is slow). On an AVX2-only CPU the detector is therefore trained in fp32: same data, split, recipe and seed,
# but not the measured model; its ranging figures came out worse (above), and training takes longer. The recipe's `deterministic:
# false` and `compile: true` mean no run reproduces the table bit for bit, on any machine. range_eval's inference
# is fp32 either way (as when the table was measured).
name: ranging
stages:
  synth_random:
    kind: synth
    description: 1400 synth-camera renders, drones at random pose (dsops synth ... --pose random --seed 11)
    params:                    # schemas/synth.schema.json
      camera: synth            # 1920x1080, 12 mm lens, 2.9 um pixels
      num_images: 1400
      classes: [drone1, drone2, drone3]
      max_objects: 2
      pose: random
      width_px: [40, 1750]     # log-uniform depth: 17 to 580 px after the 3x letterbox at 640
      formats: [voc]
      seed: 11
    outputs:
      dataset: data-random

  synth_fixed:
    kind: synth
    description: 1000 synth-camera renders, drones facing the camera (box width = W f / (D s) exactly)
    params:
      camera: synth
      num_images: 1000
      classes: [drone1, drone2, drone3]
      max_objects: 2
      pose: fixed
      width_px: [40, 1750]
      formats: [voc]
      seed: 12
    outputs:
      dataset: data-fixed

  ingest:
    kind: ingest
    inputs:
      random: synth_random.dataset
      fixed: synth_fixed.dataset
    params:                    # schemas/stage-ingest.schema.json
      name: ranging-synth
      sources:                 # source names as `dsops ingest` named them from the folders (same manifest version)
        random: {name: data-random, format: voc, subset: custom, annotations: annotations, images: images}
        fixed: {name: data-fixed, format: voc, subset: custom, annotations: annotations, images: images}
      class_map:
        classes: [drone1, drone2, drone3]
    outputs:
      manifest: ingest/manifest.jsonl
      report: ingest/report.json

  split:
    kind: split
    inputs:
      manifest: ingest.manifest
    params:                    # schemas/stage-split.schema.json
      seed: 0
      subsets:
        custom: {test: 0.1, val: 0.06}   # train 2030 / val 130 / test 240
      near_duplicates: {enabled: false}  # --no-near: every frame is a fresh render
    outputs:
      manifest: split/manifest.jsonl
      report: split/report.json

  train:
    kind: train
    description: ADG-YOLO at 640, 11 epochs - pipelines/train/ranging-synth640.yaml with precision auto
    inputs:
      manifest: split.manifest
    params:                    # schemas/train-config.schema.json; the recipe's comments say why each is set
      model: adg-yolo
      imgsz: 640
      epochs: 11
      optimizer: SGD
      batch: 16
      nbs: 16
      lr0: 0.01
      lrf: 0.04
      close_mosaic: 3
      warmup_epochs: 1
      val_interval: 2
      threads: 2
      precision: auto          # the recipe: bf16 (measured on AMX); auto = bf16 there, fp32 without bf16 hardware
      cache: true              # 2400 frames at 640x360 in RAM: 1.3 GB
      compile: true
      deterministic: false
      seed: 0
    outputs:
      run: train/run

  range_eval:
    kind: range_eval
    description: the ranging benchmark's table - benchmarks/ranging.py --model RUN/best.pt --refine --calibrate 8
    inputs:
      model: train.run         # the run folder: its best.pt
    params:                    # schemas/stage-range-eval.schema.json; flights: the six of the table (default)
      refine: true
      calibrate: 8
    outputs:
      report: range_eval/report.json
      plot: range_eval/ranging.png
      table: range_eval/table.txt
