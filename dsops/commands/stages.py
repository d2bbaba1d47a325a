"""`dsops stages`: the stage kinds a pipeline can use, with their inputs, outputs and params schema."""
from __future__ import annotations

from dsops.commands._common import add_json_flag, emit

NAME = "stages"
HELP = "list the stage kinds a pipeline can use (inputs, outputs, params schema)"


def add_arguments(parser) -> None:
    parser.add_argument("kind", nargs="*", help="show only these kinds")
    add_json_flag(parser)


def run(args) -> int:
    from dsops.pipeline.registry import known_kinds, load_kind

    kinds = [load_kind(k) for k in (args.kind or known_kinds())]
    lines = []
    for k in kinds:
        ins = list(k.inputs) + [f"{n}?" for n in k.optional_inputs] + (["..."] if k.extra_inputs else [])
        lines += [f"{k.kind}: {k.description}",
                  f"  inputs:  {', '.join(ins) or '(none)'}",
                  f"  outputs: {', '.join(f'{n} ({d})' for n, d in k.outputs.items())}",
                  f"  params:  {k.to_dict()['params_schema'] or '(none)'}"]
    emit(args, {"stages": [k.to_dict() for k in kinds]}, "\n".join(lines) or "no stage kinds")
    return 0
