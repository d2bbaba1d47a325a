# The DroneNet CPU run reported in the training issue note (imgsz 320, 400 training images, 18 epochs, bf16).
#   dsops ingest ../shared/datasets/drone-net/normalized-labels --images ../shared/datasets/drone-net/images \
#       --classes ../shared/datasets/drone-net/drone.names --subset generalization --name dronenet -o runs/dronenet/dronenet.jsonl
#   dsops split runs/dronenet/dronenet.jsonl -o runs/dronenet/dronenet.split.jsonl      # 2363 train / 301 test
#   dsops train runs/dronenet/dronenet.split.jsonl --out runs/dronenet/adg320 --config pipelines/train/dronenet-cpu320.yaml
#   dsops eval runs/dronenet/adg320 --split test
# The split has no val part (the paper's 2363/301): validation runs on test, as the paper's trainer does.
model: adg-yolo
imgsz: 320
epochs: 18
batch: 16
nbs: 16
max_train_images: 400
val_split: test
val_interval: 6
close_mosaic: 3
workers: 1
threads: 1
precision: bf16
seed: 0
