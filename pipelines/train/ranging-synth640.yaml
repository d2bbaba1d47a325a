# The detector for the model-* / zoom-* columns of benchmarks/ranging.py: ADG-YOLO at 640 on 2400 renders of the
# `synth` camera (1920x1080, 2.9 um pitch, 12 mm), drones 40-1750 px wide (log-uniform depth), half random
# pose, half facing the camera; one 11-epoch run, about 90 minutes on 2 CPU cores. pipelines/ranging.yaml runs
# the commands below as one pipeline (with precision auto). The data, as run here:
#   dsops synth runs/rng/data-random --camera synth -n 1400 --classes drone1,drone2,drone3 --max-objects 2 \
#       --pose random --width-px 40:1750 --formats voc --seed 11
#   dsops synth runs/rng/data-fixed  --camera synth -n 1000 --classes drone1,drone2,drone3 --max-objects 2 \
#       --pose fixed  --width-px 40:1750 --formats voc --seed 12
#   dsops ingest --config runs/rng/ingest.yaml -o runs/rng/rng.jsonl
#       # ingest.yaml: {name: ranging-synth, class_map: {classes: [drone1, drone2, drone3]}, sources:
#       #   [{path: data-random/annotations, format: voc, images: data-random/images, subset: custom},
#       #    {path: data-fixed/annotations, format: voc, images: data-fixed/images, subset: custom}]}
#   dsops split runs/rng/rng.jsonl -o runs/rng/rng.split.jsonl --config runs/rng/split.yaml --no-near
#       # split.yaml: {seed: 0, subsets: {custom: {test: 0.1, val: 0.06}}} -> train 2030 / val 130 / test 240
#   dsops train runs/rng/rng.split.jsonl --config pipelines/train/ranging-synth640.yaml --out runs/rng/adg640
#   benchmarks/ranging.py --model runs/rng/adg640/best.pt --refine --calibrate 8
# Measured here (2026-12-15, 2 cores): 3.3 img/s in the first two epochs (the compile and a second job), then
# 4.0-4.8 img/s; 88 min in all. val mAP50 0.933 / mAP50-95 0.665, test (240 frames) 0.966 / 0.704. The earlier
# two-phase recipe (6 epochs, then 5 from its best.pt at lr0 0.004) reached val 0.922 / 0.653 in the same time.
model: adg-yolo
imgsz: 640
epochs: 11
optimizer: SGD          # as when the figures named above were measured (auto would pick AdamW for so short a run)
batch: 16
nbs: 16                # no accumulation: 127 optimizer steps an epoch instead of 32 in so short a schedule
lr0: 0.01
lrf: 0.04              # linear decay to 4e-4: the low-lr tail is where box precision comes from
close_mosaic: 3
warmup_epochs: 1
val_interval: 2
threads: 2
precision: bf16
cache: true            # 2400 frames at 640x360: 1.3 GB
compile: true
deterministic: false
seed: 0
