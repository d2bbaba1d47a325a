"""`dsops card`: write a data card (data_cards/NAME.md + plots) from a manifest and its reports."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit

NAME = "card"
HELP = "write a data card (Hugging Face-style YAML header, counts, sizes, leakage audit, limits) for a manifest"
DESCRIPTION = """\
Write OUT/NAME.md with a YAML header in the Hugging Face dataset-card style (license, task, size category, source
datasets, annotation creators, splits with counts) and sections for description, provenance (manifest and input
hashes), annotation format and box convention, classes with physical widths, counts per subset / split / class,
box-size and image-size plots (PNG beside the card), the duplicate and leakage audits and the validation summary.
Facts no file holds (license, intended use, limitations) come from --meta (schemas/card.schema.json).

examples:
  dsops card dronenet.split.jsonl --meta data_cards/dronenet.meta.yaml --split-report dronenet.split.report.json \\
      --dedupe-report dedupe.json --validation-report dronenet.report.json
"""


def add_arguments(p) -> None:
    p.add_argument("manifest", help="manifest (.jsonl), usually the split one")
    p.add_argument("--out", default="data_cards", help="folder for NAME.md and its PNGs (default data_cards)")
    p.add_argument("--name", help="card name (default: the manifest's name)")
    p.add_argument("--meta", help="card meta YAML: license, description, intended use, limitations, ...")
    p.add_argument("--split-report", help="report of `dsops split` (counts, leakage audit, shipped-split audit)")
    p.add_argument("--dedupe-report", help="report of `dsops dedupe`")
    p.add_argument("--validation-report", help="report of `dsops ingest` / `dsops validate`")
    add_json_flag(p)


def _json(path: str | None, kind: str):
    import json

    from dsops.core.errors import UsageError

    if not path:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except FileNotFoundError:
        raise UsageError("file not found", file=path) from None
    except json.JSONDecodeError as e:
        raise UsageError(f"not JSON: {e.msg}", file=path, line=e.lineno) from None
    if kind and doc.get("kind") != kind:
        raise UsageError(f"not a {kind} file (kind={doc.get('kind')!r})", file=path,
                         fix="check the order of the --*-report options")
    return doc


def run(args) -> int:
    from dsops.core.manifest import Manifest
    from dsops.core.schema import load_config
    from dsops.curate.cards import write_card

    manifest = Manifest.read(args.manifest)
    meta = load_config(args.meta, "card") if args.meta else None
    path = write_card(manifest, args.out, name=args.name, meta=meta,
                      split_report=_json(args.split_report, "dsops.split-report"),
                      dedupe_report=_json(args.dedupe_report, "dsops.dedupe-report"),
                      validation=_json(args.validation_report, "dsops.validation-report"))
    emit(args, {"card": str(path)}, f"wrote {path}")
    return 0
