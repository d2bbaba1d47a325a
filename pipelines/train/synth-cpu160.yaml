# Short CPU schedule on 200 synthetic 320x240 frames, yolo11n at 160: .venv/bin/python benchmarks/train_synth.py
model: yolo11n
imgsz: 160
epochs: 25
optimizer: SGD          # as when its figures were measured (auto would pick AdamW for so short a run)
batch: 16
nbs: 16
close_mosaic: 5
warmup_epochs: 2
val_interval: 5
threads: 1
precision: bf16
seed: 0
