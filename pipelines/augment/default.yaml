# Default training augmentation (applied after letterbox / 4-image mosaic). Boxes follow every spatial transform;
# boxes pushed partly outside the frame are clipped (DroneNet has boxes a hair outside the image).
# Schema: schemas/augment-pipeline.schema.json. Any albumentations 2.0.8 transform name works here.
version: 1
min_visibility: 0.1     # drop a box when less than this fraction of it stays in the frame
min_size: 2.0           # drop a box narrower or shorter than this many pixels
transforms:
  - name: HueSaturationValue       # the HSV jitter of YOLO training (h 0.015, s 0.7, v 0.4 of full range)
    params: {hue_shift_limit: 3, sat_shift_limit: 60, val_shift_limit: 40}
    p: 0.8
  - name: HorizontalFlip
    p: 0.5
  - name: Affine                   # scale 0.5-1.5, translate +-10 %
    params: {scale: [0.5, 1.5], translate_percent: [-0.1, 0.1], fill: 114}
    p: 1.0
  - name: Blur
    params: {blur_limit: [3, 5]}
    p: 0.05
  - name: GaussNoise
    params: {std_range: [0.02, 0.06]}
    p: 0.05
