# The docs site. Build: `.venv/bin/mkdocs build --strict` (CI runs it after the tests; seconds, nothing fetched).
# The reference and benchmark pages are generated from the code and benchmarks/results/ by the hook below at every
# build; nothing generated is written into docs/.
site_name: dsops
site_description: Drone-detection data to a calibrated INT8 model on the RK3588S NPU
docs_dir: docs
site_dir: site
strict: true
hooks:
  - scripts/docs_reference.py
theme:
  name: material
  font: false               # no Google Fonts: the site is read offline and fetches nothing
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Guides:
      - Install: guides/install.md
      - Quickstart: guides/quickstart.md
      - Your own LabelImg folder: guides/own-data.md
      - Ingest and validation: guides/ingest.md
      - Split and audit: guides/split.md
      - Curation in FiftyOne: guides/curate.md
      - The labelling loop: guides/labelling-loop.md
      - Training: guides/training.md
      - Training on GPUs: guides/gpus.md
      - Export and INT8: guides/export.md
      - Detect, track, range: guides/deploy.md
      - Deploy on the RK3588S: guides/board.md
      - Pipelines: guides/pipelines.md
  - Reference:
      - Commands: reference/cli.md
      - Configuration keys: reference/config.md
      - Files: reference/files.md
      - Validation codes: reference/codes.md
      - Stage kinds: reference/stages.md
  - Benchmarks:
      - benchmarks/index.md
      - The quickstart: benchmarks/quickstart.md
      - Your own folder: benchmarks/own-data.md
      - Training: benchmarks/train.md
      - One training step: benchmarks/train-kernels.md
      - INT8 recipes: benchmarks/int8.md
      - Monocular ranging: benchmarks/ranging.md
      - Pre-label corrections: benchmarks/prelabel.md
  - Contributing: contributing.md
