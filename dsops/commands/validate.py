"""`dsops validate`: check annotation sources or an existing manifest; exit 1 when anything is an error."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit

NAME = "validate"
HELP = "check annotation sources (or a manifest against its files) and report every problem with a stable code"
DESCRIPTION = """\
Check every image and annotation without writing a manifest; each problem gets a stable code, severity, file,
line or element, message and fix (codes: dsops/core/codes.py). Exit status 1 when there is any error.

examples:
  dsops validate data/normalized-labels --images data/images --classes data/drone.names
  dsops validate dronenet.jsonl            # the manifest's images still exist, unchanged, boxes valid
"""


def add_arguments(p) -> None:
    from dsops.commands.ingest import add_source_arguments

    add_source_arguments(p)
    p.add_argument("--report", help="write the full report (JSON, schemas/validation-report.schema.json)")
    p.add_argument("--codes", action="store_true", help="list every validation code with its severity and exit")
    add_json_flag(p)


def run(args) -> int:
    if args.codes:
        from dsops.core.codes import CODES

        emit(args, {k: {"severity": c.severity.value, "meaning": c.meaning, "fix": c.fix} for k, c in CODES.items()},
             "\n".join(f"{c.severity.value:<8} {k:<26} {c.meaning}" for k, c in CODES.items()))
        return 0
    from dsops.ingest import run as run_ingest
    from dsops.ingest.validate import validate_manifest

    if len(args.sources) == 1 and args.sources[0].endswith(".jsonl") and not args.config:
        from dsops.core.manifest import Manifest

        report = validate_manifest(Manifest.read(args.sources[0]), decode=not args.header_only)
    else:
        from dsops.commands.ingest import config_from_args

        report = run_ingest(config_from_args(args))[1]
    if args.report:
        report.write(args.report)
    emit(args, report.to_dict() if args.json else {}, report.summary())
    return 1 if report.errors or not report.balanced else 0
