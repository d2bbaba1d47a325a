# Second phase of the ranging detector (see ranging-synth640.yaml): 5 more epochs from the first phase's best.pt
# at a lower learning rate, the same data; about 35 minutes on 2 cores.
#   dsops train runs/rng/rng.split.jsonl --config pipelines/train/ranging-synth640-ft.yaml --out runs/rng/adg640ft \
#       --weights runs/rng/adg640/best.pt
model: adg-yolo
imgsz: 640
epochs: 5
batch: 16
nbs: 16
lr0: 0.004
lrf: 0.05
close_mosaic: 2
warmup_epochs: 0
val_interval: 5
workers: 1
threads: 2
precision: bf16
cache: true
compile: true
deterministic: false
seed: 1
