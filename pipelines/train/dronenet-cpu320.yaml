# The DroneNet CPU run reported in the training issue note: ADG-YOLO at 320 on 400 of the 2230 training images,
# 30 epochs, bf16, RAM cache + torch.compile, best.pt chosen on val, reported on test.
#   dsops ingest ../shared/datasets/drone-net/normalized-labels --images ../shared/datasets/drone-net/images \
#       --classes ../shared/datasets/drone-net/drone.names --subset generalization --name dronenet -o runs/dronenet/dronenet.jsonl
#   dsops split runs/dronenet/dronenet.jsonl -o runs/dronenet/dronenet.split-val.jsonl --config split-val.yaml
#       # split-val.yaml: {seed: 0, subsets: {generalization: {test: 301, val: 133}}} -> 2230 / 133 / 301
#   dsops train runs/dronenet/dronenet.split-val.jsonl --out runs/dronenet/adg320e30 --config pipelines/train/dronenet-cpu320.yaml
#   dsops eval runs/dronenet/adg320e30 --split test
model: adg-yolo
imgsz: 320
epochs: 30
optimizer: SGD          # as when the figures named above were measured (auto would pick AdamW for so short a run)
batch: 16
nbs: 16
max_train_images: 400
val_interval: 5
close_mosaic: 5
warmup_epochs: 2
threads: 2
precision: bf16
cache: true
compile: true
deterministic: false
seed: 0
