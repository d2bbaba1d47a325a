# The labelling loop: train on the frames people labelled, pre-label the new ones as LabelImg files, re-ingest.
#
#   dsops run pipelines/labelling-loop.yaml          # outputs in ./work/labelling-loop/
#
# Here both batches are synthetic: `labelled` stands for the frames labelled so far, `new_frames` for the next
# batch (its rendered annotations are not used by the loop; benchmarks/prelabel.py can score the pre-labels against
# them). The prelabel stage's output, work/labelling-loop/prelabel/dataset/, is a LabelImg folder: images (links),
# one VOC file each, and .dsops-prelabel.json. Review a copy of it in LabelImg (Open Dir; Space = Verify Image on
# every image you checked), then ingest your copy: every box comes back as human, model (unreviewed or accepted) or
# model-edited, deleted boxes are counted, and `exclude_unreviewed: true` in a train config leaves unreviewed
# images out. (Edit the copy, not the stage output: a changed output makes the stage rerun and rewrite it.)
name: labelling-loop
stages:
  labelled:
    kind: synth
    params:                    # schemas/synth.schema.json
      num_images: 300
      camera: synth-vga
      classes: [drone1, drone2, drone3]
      max_objects: 3
      background_fraction: 0.1
      width_px: [20, 150]
      seed: 0
    outputs:
      dataset: labelled/dataset

  new_frames:
    kind: synth
    description: the next batch of frames, nobody has labelled them yet
    params:
      num_images: 100
      camera: synth-vga
      classes: [drone1, drone2, drone3]
      max_objects: 3
      background_fraction: 0.1
      width_px: [20, 150]
      seed: 1
    outputs:
      dataset: new_frames/dataset

  ingest:
    kind: ingest
    inputs:
      labelled: labelled.dataset
    params:
      name: labelled
      sources:
        labelled: {format: voc, subset: custom, annotations: annotations, images: images}
      class_map: {classes: [drone1, drone2, drone3]}
    outputs:
      manifest: ingest/manifest.jsonl
      report: ingest/report.json

  split:
    kind: split
    inputs:
      manifest: ingest.manifest
    params:
      seed: 0
      subsets:
        custom: {test: 0.2, val: 0.1}
    outputs:
      manifest: split/manifest.jsonl
      report: split/report.json

  train:
    kind: train
    description: ADG-YOLO on the labelled frames (the quickstart's CPU recipe)
    inputs:
      manifest: split.manifest
    params:                    # schemas/train-config.schema.json
      model: adg-yolo
      imgsz: 320
      epochs: 30
      batch: 16
      nbs: 16
      close_mosaic: 5
      warmup_epochs: 2
      val_interval: 10
      seed: 0
    outputs:
      run: train/run

  prelabel:
    kind: prelabel
    inputs:
      model: train.run         # its best.pt (an .onnx / INT8 export works the same)
      images: new_frames.dataset
    params:                    # schemas/stage-prelabel.schema.json
      folder: images
      format: voc
      conf: 0.25
    outputs:
      dataset: prelabel/dataset

  reingest:
    kind: ingest
    description: labelled frames + pre-labelled ones; the manifest records each box's origin (meta.ingest.review)
    inputs:
      labelled: labelled.dataset
      prelabelled: prelabel.dataset
    params:
      name: labelling-loop
      sources:
        labelled: {format: voc, subset: custom, annotations: annotations, images: images}
        prelabelled: {format: voc, subset: custom}
      class_map: {classes: [drone1, drone2, drone3]}
    outputs:
      manifest: reingest/manifest.jsonl
      report: reingest/report.json
