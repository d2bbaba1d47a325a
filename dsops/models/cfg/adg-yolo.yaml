# ADG-YOLO (Drones 2025, 9, 707): YOLO11 with every C3k2 (layers 2, 4, 6, 8, 13, 16, 19, 22) replaced by C3Ghost
# (GhostBottlenecks, e = 0.5) and every stride-2 Conv after the stem (layers 3, 5, 7, 17, 20) replaced by ADown.
# The stem Convs 0-1, SPPF and C2PSA stay. With no C3k2 left the reference builds the YOLOv8-style head (head_style
# v8), which is what makes the paper's GFLOPs rise with C3Ghost. See dsops/models/MODEL_CARD.md.
description: ADG-YOLO (C3Ghost + ADown on YOLO11, YOLOv8-style head)
default_scale: n
scales: # [depth, width, max_channels]
  n: [0.50, 0.25, 1024]
  s: [0.50, 0.50, 1024]
  m: [0.50, 1.00, 512]
  l: [1.00, 1.00, 512]
  x: [1.00, 1.50, 512]
head_style: v8
backbone:
  - [-1, 1, Conv, [64, 3, 2]]            # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]]           # 1-P2/4
  - [-1, 2, C3Ghost, [256]]              # 2
  - [-1, 1, ADown, [256]]                # 3-P3/8
  - [-1, 2, C3Ghost, [512]]              # 4
  - [-1, 1, ADown, [512]]                # 5-P4/16
  - [-1, 2, C3Ghost, [512]]              # 6
  - [-1, 1, ADown, [1024]]               # 7-P5/32
  - [-1, 2, C3Ghost, [1024]]             # 8
  - [-1, 1, SPPF, [1024, 5]]             # 9
  - [-1, 2, C2PSA, [1024]]               # 10
head:
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 11
  - [[-1, 6], 1, Concat, [1]]                 # 12 cat backbone P4
  - [-1, 2, C3Ghost, [512]]                   # 13
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 14
  - [[-1, 4], 1, Concat, [1]]                 # 15 cat backbone P3
  - [-1, 2, C3Ghost, [256]]                   # 16 (P3/8-small)
  - [-1, 1, ADown, [256]]                     # 17
  - [[-1, 13], 1, Concat, [1]]                # 18 cat head P4
  - [-1, 2, C3Ghost, [512]]                   # 19 (P4/16-medium)
  - [-1, 1, ADown, [512]]                     # 20
  - [[-1, 10], 1, Concat, [1]]                # 21 cat head P5
  - [-1, 2, C3Ghost, [1024]]                  # 22 (P5/32-large)
  - [[16, 19, 22], 1, Detect, [nc]]           # 23 Detect(P3, P4, P5)
