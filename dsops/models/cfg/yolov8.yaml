# YOLOv8 (Ultralytics, 2023): a further baseline, C2f blocks and the YOLOv8-style head.
description: YOLOv8 detector (C2f backbone and neck, DFL head)
default_scale: n
scales: # [depth, width, max_channels]
  n: [0.33, 0.25, 1024]
  s: [0.33, 0.50, 1024]
  m: [0.67, 0.75, 768]
  l: [1.00, 1.00, 512]
  x: [1.00, 1.25, 512]
head_style: v8
backbone:
  - [-1, 1, Conv, [64, 3, 2]]            # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]]           # 1-P2/4
  - [-1, 3, C2f, [128, true]]            # 2
  - [-1, 1, Conv, [256, 3, 2]]           # 3-P3/8
  - [-1, 6, C2f, [256, true]]            # 4
  - [-1, 1, Conv, [512, 3, 2]]           # 5-P4/16
  - [-1, 6, C2f, [512, true]]            # 6
  - [-1, 1, Conv, [1024, 3, 2]]          # 7-P5/32
  - [-1, 3, C2f, [1024, true]]           # 8
  - [-1, 1, SPPF, [1024, 5]]             # 9
head:
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 10
  - [[-1, 6], 1, Concat, [1]]                 # 11 cat backbone P4
  - [-1, 3, C2f, [512]]                       # 12
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 13
  - [[-1, 4], 1, Concat, [1]]                 # 14 cat backbone P3
  - [-1, 3, C2f, [256]]                       # 15 (P3/8-small)
  - [-1, 1, Conv, [256, 3, 2]]                # 16
  - [[-1, 12], 1, Concat, [1]]                # 17 cat head P4
  - [-1, 3, C2f, [512]]                       # 18 (P4/16-medium)
  - [-1, 1, Conv, [512, 3, 2]]                # 19
  - [[-1, 9], 1, Concat, [1]]                 # 20 cat head P5
  - [-1, 3, C2f, [1024]]                      # 21 (P5/32-large)
  - [[15, 18, 21], 1, Detect, [nc]]           # 22 Detect(P3, P4, P5)
