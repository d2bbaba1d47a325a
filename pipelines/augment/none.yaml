# No augmentation (letterbox and mosaic only): for ablations and determinism checks.
version: 1
transforms: []
