# DroneNet (the public drone photos in ../shared/datasets/drone-net, the paper's "generalization subset" size)
# ingested and validated: a real-data check of the annotation pipeline. It reads the folder in place; nothing
# of it is copied into the project.
#
#   dsops run pipelines/dronenet.yaml              # outputs, lock file and logs in ./work/dronenet/
name: dronenet
stages:
  ingest:
    kind: ingest
    inputs:
      dronenet: ../../shared/datasets/drone-net
    params:
      name: dronenet
      sources:
        dronenet:
          format: yolo
          subset: generalization
          annotations: normalized-labels   # labels/ holds pixel boxes in YOLO order; the normalized ones are YOLO
          images: images
          classes: drone.names
      class_map:
        rename: {Drone: drone}
        classes: [drone]
  validate:
    kind: validate
    inputs:
      manifest: ingest.manifest
    params:
      max_errors: 0
