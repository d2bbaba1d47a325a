# YOLO11 (Ultralytics, 2024): the baseline ADG-YOLO starts from. Layer numbers in comments are the ones the
# ADG-YOLO paper refers to.
description: YOLO11 detector (C3k2 + C2PSA backbone, PAN neck, DFL head with depth-wise class branch)
default_scale: n
scales: # [depth, width, max_channels]
  n: [0.50, 0.25, 1024]
  s: [0.50, 0.50, 1024]
  m: [0.50, 1.00, 512]
  l: [1.00, 1.00, 512]
  x: [1.00, 1.50, 512]
head_style: v11
backbone:
  - [-1, 1, Conv, [64, 3, 2]]            # 0-P1/2
  - [-1, 1, Conv, [128, 3, 2]]           # 1-P2/4
  - [-1, 2, C3k2, [256, false, 0.25]]    # 2
  - [-1, 1, Conv, [256, 3, 2]]           # 3-P3/8
  - [-1, 2, C3k2, [512, false, 0.25]]    # 4
  - [-1, 1, Conv, [512, 3, 2]]           # 5-P4/16
  - [-1, 2, C3k2, [512, true]]           # 6
  - [-1, 1, Conv, [1024, 3, 2]]          # 7-P5/32
  - [-1, 2, C3k2, [1024, true]]          # 8
  - [-1, 1, SPPF, [1024, 5]]             # 9
  - [-1, 2, C2PSA, [1024]]               # 10
head:
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 11
  - [[-1, 6], 1, Concat, [1]]                 # 12 cat backbone P4
  - [-1, 2, C3k2, [512, false]]               # 13
  - [-1, 1, nn.Upsample, [null, 2, nearest]]  # 14
  - [[-1, 4], 1, Concat, [1]]                 # 15 cat backbone P3
  - [-1, 2, C3k2, [256, false]]               # 16 (P3/8-small)
  - [-1, 1, Conv, [256, 3, 2]]                # 17
  - [[-1, 13], 1, Concat, [1]]                # 18 cat head P4
  - [-1, 2, C3k2, [512, false]]               # 19 (P4/16-medium)
  - [-1, 1, Conv, [512, 3, 2]]                # 20
  - [[-1, 10], 1, Concat, [1]]                # 21 cat head P5
  - [-1, 2, C3k2, [1024, true]]               # 22 (P5/32-large)
  - [[16, 19, 22], 1, Detect, [nc]]           # 23 Detect(P3, P4, P5)
