# The detector for the model-* columns of benchmarks/ranging.py: ADG-YOLO at 640 on 2400 renders of the
# `synth` camera (1920x1080, 2.9 um pitch, 12 mm), drones 40-1750 px wide (log-uniform depth), half random
# pose, half facing the camera; a CPU budget of about 45 minutes on 2 cores. The data, as run here:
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
#   then the second phase, ranging-synth640-ft.yaml, and benchmarks/ranging.py --model runs/rng/adg640ft/best.pt
# Measured here: 5.0-5.9 img/s (compiled, cached); val mAP50 0.868 / mAP50-95 0.558 after these 6 epochs.
model: adg-yolo
imgsz: 640
epochs: 6
batch: 16
nbs: 16                # no accumulation: 127 optimizer steps an epoch instead of 32 in so short a schedule
close_mosaic: 2
warmup_epochs: 1
val_interval: 2
workers: 1
threads: 2
precision: bf16
cache: true            # 2400 frames at 640x360: 1.6 GB
compile: true
deterministic: false
seed: 0
