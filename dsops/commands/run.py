"""`dsops run PIPELINE.yaml`: run the stages whose params, code or inputs changed since the lock file."""
from __future__ import annotations

import contextlib
import logging
import sys

from dsops.commands._common import add_json_flag, emit

NAME = "run"
HELP = "run a pipeline's stages, skipping those whose params, code and inputs are unchanged"
DESCRIPTION = """Run the stages of a pipeline YAML in dependency order, like `dvc repro`.

A stage reruns when its params, code, inputs or outputs differ from its record in the lock file
(WORKDIR/NAME.lock, default workdir: work/NAME under the current folder); the others are skipped.
Outputs are written to a staging folder and moved into place only when the stage succeeds.
Each run writes WORKDIR/logs/run-<UTC time>.log.

A stage that resumes (train) keeps its checkpoints when it is stopped (Ctrl+C, kill -9, a reboot, the OOM
killer): the lock file and --dry-run show it as "interrupted ... after 3/20 epochs: resumes at epoch 4", and
the next run continues from there, to the same weights, when its params, code and inputs are unchanged; if any
changed, or with --force, it starts afresh and says why.

Pipeline params: a pipeline may declare named params in a top-level `params:` section (a default, a
description; no default: required) and use them as ${name} in stage params, inputs, outputs and workdir:
(exactly "${name}": the value with its type; inside a longer string: its text; "$${" is a literal "${").
--set NAME=VALUE sets one, read as the param's `type:` (path, string, integer, number, boolean; default: path
when a stage input uses it, else its default's type). A path is taken relative to the current folder when
given with --set, relative to the pipeline file's folder when it is the default. An unknown NAME or a
required param left unset is an error (exit 2). The lock records each stage's resolved values, so a changed
--set reruns the stages that use it.

  params:
    data: {description: folder with your LabelImg / YOLO annotations}   # required
    epochs: {default: 50}
  stages:
    ingest:
      kind: ingest
      inputs:
        own: ${data}
      params: {name: own}
    train:
      kind: train
      inputs: {manifest: ingest.manifest}
      params: {epochs: "${epochs}"}                           # quoted inside { }

examples:
  dsops run pipelines/quickstart.yaml
  dsops run pipelines/quickstart.yaml --dry-run          # what would run, and why
  dsops run pipelines/quickstart.yaml --force ingest     # rerun ingest (and whatever its outputs change)
  dsops run pipelines/quickstart.yaml --until ingest     # ingest and the stages it needs, no further
  dsops run pipelines/own-data.yaml --set data=../flights/labelled --set time_budget=3600 --workdir work/flights

exit status: 0 ok, 1 a stage failed, 2 the pipeline file is wrong. `dsops stages` lists stage kinds."""


def add_arguments(parser) -> None:
    parser.add_argument("pipeline", help="pipeline YAML (schemas/pipeline.schema.json)")
    parser.add_argument("--force", "-f", action="append", default=[], metavar="STAGE",
                        help="run STAGE even if unchanged (repeatable)")
    parser.add_argument("--until", metavar="STAGE", help="run only STAGE and the stages it depends on")
    parser.add_argument("--dry-run", "-n", action="store_true", help="print what would run and why; change nothing")
    parser.add_argument("--workdir", metavar="DIR", help="folder for outputs, lock file and logs (overrides workdir:)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="set",
                        help="set the pipeline param NAME (its params: section) to VALUE; a path param's VALUE "
                             "is relative to the current folder (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_json_flag(parser)


def run(args) -> int:
    from dsops.pipeline import load_pipeline, run_pipeline
    from dsops.pipeline.params import parse_sets

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.setLevel(logging.WARNING if args.json else logging.INFO)
    logger = logging.getLogger("dsops.pipeline")
    logger.addHandler(handler)
    old_level = logger.level
    logger.setLevel(logging.INFO)
    try:
        pipeline = load_pipeline(args.pipeline, workdir=args.workdir, params=parse_sets(args.set))
        show = not (args.no_progress or args.json)  # off a terminal, bars become a line a minute
        # with --json, stdout carries one JSON document: what a stage prints (the trainer's epochs) goes to stderr
        with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():
            result = run_pipeline(pipeline, force=tuple(args.force), until=args.until, dry_run=args.dry_run,
                                  show_progress=show)
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    emit(args, result.to_dict(), _table(result))
    for s in result.stages:
        if s.error and not args.json:
            print(f"dsops run: stage {s.name} failed:\n{s.error}", file=sys.stderr)
    return 0 if result.ok else 1


def _table(result) -> str:
    rows = [("stage", "kind", "status", "time", "why")]
    for s in result.stages:
        time_s = f"{s.duration_s:.1f}s" if s.duration_s is not None else ""
        rows.append((s.name, s.kind, s.status, time_s, "; ".join(s.reasons)))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r[:4], widths)) + "  " + r[4] for r in rows]
    tail = [f"lock: {result.lock}"] + ([f"log:  {result.log}"] if result.log else [])
    head = f"pipeline {result.pipeline} ({result.status}, {result.duration_s:.1f} s)"
    return "\n".join([head, *lines, *tail])
