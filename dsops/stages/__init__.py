"""Pipeline stages: one module per stage kind, run by `dsops run` (see dsops/pipeline/).

The stage contract. ``dsops/stages/<kind>.py`` defines::

    KIND = "split"                         # must equal the module name
    INPUTS = ("manifest",)                 # required input names; the pipeline binds each to a path or NAME.OUTPUT
    OUTPUTS = ("manifest", "report")       # output names; the pipeline may give each a path (file or folder)
    PARAMS_SCHEMA = "stage-split"          # schemas/stage-split.schema.json validates ``params`` (or None: no params)
    def run(params: dict, inputs: dict[str, Path], outputs: dict[str, Path]) -> dict:  # JSON-able summary

Optional, all compatible with the above:

    OPTIONAL_INPUTS = ("weights",)         # inputs that may be left unbound (absent from ``inputs`` then)
    EXTRA_INPUTS = True                    # accept any further named inputs (ingest: one per source folder)
    OUTPUTS = {"manifest": "manifest.jsonl", "report": "report.json"}
                                           # a dict gives each output a default file name; an output the pipeline
                                           # does not place goes to WORKDIR/<stage name>/<default name>
    DESCRIPTION = "one line for `dsops stages`"
    def check(params, inputs) -> None:     # at pipeline load, before anything runs: cross-checks the schema cannot
                                           # express (inputs: resolved paths that may not exist yet); raise
                                           # UsageError, reported with the pipeline file and stages.NAME.params
    def run(params, inputs, outputs, *, context): ...
                                           # ``context`` (dsops.pipeline.context.StageContext) gives the stage
                                           # name, a logger, ``progress(iterable, total=, desc=)`` bars and
                                           # ``final_outputs`` (where each output will sit after the move; use it
                                           # for paths recorded *inside* outputs, e.g. a manifest's source root)
    RESUMABLE = True                       # a long stage that can continue an interrupted run (train); needs
                                           # ``context``: call ``context.checkpoint(done, total, unit)`` whenever
                                           # the staged outputs hold a state to resume from, and read
                                           # ``context.resume`` (a Progress, or None: start from nothing)

How the runner treats a stage:
- It checks the module (kind, names, schema) and binds the YAML to it when the pipeline is loaded, before
  anything runs; an unknown kind, input or output is an error listing what exists, with did-you-mean.
- ``params`` arrive validated against PARAMS_SCHEMA, exactly as written. One default per setting: a setting that
  feeds a config dataclass or a function keyword is passed only when given (``{k: params[k] for k in KEYS if k in
  params}``), so the dataclass / signature default applies; only the stage's own settings (gates such as
  ``max_errors``) default in ``params.get(KEY, DEFAULT)``. A ``default`` in the schema documents it and
  tests/stages/test_params_defaults.py checks that it is the code's.
- ``inputs`` are final, existing paths. ``outputs`` are fresh paths in a staging folder (WORKDIR/.staging/<stage>/):
  nothing exists there yet, a folder output is created by the stage. Every output must exist when ``run`` returns;
  the runner then moves them over the old ones. If ``run`` raises, nothing moves: earlier outputs stay.
- Raise dsops.core.errors.DataError (bad data) or UsageError (bad params) with file, line, what and fix; the run
  stops with that message. Other exceptions are bugs and stop the run with their traceback.
- The stage's code version is computed, never listed: dsops.pipeline.imports reads the stage module's imports
  (module level and inside functions, ``importlib.import_module`` of dsops names) and follows them through dsops,
  with the ``__init__`` of every package on the way; each dsops module found contributes its source, each other
  distribution imported (``albumentations``, ``torch``) its installed version. Import what you use, by name: code
  reached some other way (``exec``, a path computed at run time) is not seen. A module that still defines CODE is
  refused, so a stale hand list cannot come back.
- The stage reruns when its params, code version, inputs (content hash; a manifest by its content version) or
  outputs (missing, or changed since they were written) differ from the lock file.
- A RESUMABLE stage that stops after a checkpoint (Ctrl+C, an error, kill -9, a reboot) keeps its staging folder
  and an ``interrupted`` record in the lock (params, code, inputs, the last checkpoint). The next run hands the
  same staged paths back, holding what they held, with ``context.resume`` set, when kind, params, code and inputs
  are the record's; else (or with --force) it removes them and starts afresh, with the reason in the log. The
  stage resumes from its own files (train: last.pt): the checkpoint in the lock is for people and --dry-run.
- The summary dict goes into the lock file, the run log and `dsops run --json`; keep it small (counts, metrics).
"""
