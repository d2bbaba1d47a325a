# Card facts for DroneNet that no manifest holds; `dsops card ... --meta data_cards/dronenet.meta.yaml`.
title: DroneNet (public generalization set)
license: unknown
license_note: >-
  no license is published with the repository chuanenlin/drone-net; dsops uses it for tests and benchmarks only
  and never redistributes it.
description: >-
  2664 RGB JPEG photos of DJI-style multirotors (mostly about 390x280 px, stock photos with a shutterstock.com
  caption strip at the bottom), one box of class Drone per image in the normalized YOLO labels. 2664 images is
  also the size of the ADG-YOLO paper's generalization subset (2363 train / 301 test there).
intended_use: >-
  the generalization subset for ADG-YOLO-style detectors: train / test of a single generic `drone` class, and
  the public set dsops' ingest, dedupe, split and card tests run on.
source_datasets: ["github.com/chuanenlin/drone-net (commit 29729da)"]
homepage: https://github.com/chuanenlin/drone-net
annotation_creators: [expert-generated]
annotation_tool: darknet-style YOLO txt (tool not recorded)
tags: [drones, uav, multirotor, object-detection, generalization-subset]
limitations:
  - "The normalized-labels folder keeps one box per image; labels/ (pixel boxes) has 2758 boxes: 74 images show more than one drone, of which only one is labelled here."
  - "53 normalized boxes stick out past the image edge by a hair; ingest clips them (warnings box-clipped)."
  - "Many images come from the same stock-photo shoot (file-name prefix such as bangkok-thailand-june-18-2016-260nw): burst shots of one drone are near duplicates. The shipped train.txt / test.txt put such pairs on both sides (see the audit); dsops' split keeps every near-duplicate cluster on one side."
  - "Every image carries the same caption strip (shutterstock.com and an id), which pulls perceptual hashes together and lends 10-30 ORB matches to any pair; the closest calls among confirmed near duplicates (about 30-40 inliers) include some different photos of similar drones on plain sky, so clusters err towards grouping too much (largest 8 images)."
  - "train.txt / test.txt hold absolute paths of the author's machine; only the base names resolve. 9 images are in neither list."
  - "Mostly large boxes (COCO large: 84 %); few small, distant drones, unlike the paper's custom-target subset."
