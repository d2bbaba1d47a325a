"""`dsops rknn setup` / `dsops rknn info`: the isolated RKNN Toolkit 2 environment."""
from __future__ import annotations

import sys

from dsops.commands._common import add_json_flag, emit

NAME = "rknn"
HELP = "create or inspect the isolated RKNN Toolkit 2 environment used by `dsops export int8`"
DESCRIPTION = """RKNN Toolkit 2 pins numpy <= 1.26 and onnx <= 1.18, so it lives in its own virtual environment.

  dsops rknn setup                       # VENV/dsops-rknn-env (or $DSOPS_RKNN_ENV), rknn-toolkit2 2.5.0
  dsops rknn setup --version 2.3.2 --env ~/rknn-env-2.3.2
  dsops rknn info

setup downloads ~125 MB from PyPI (toolkit 38 MB, opencv 50 MB, onnx, onnxruntime) plus torch, which pip takes
from a local CPU wheel when one is configured (--torch to choose); 1.5 GB on disk, 1 to 15 minutes.
"""


def add_arguments(parser) -> None:
    from dsops.export.rknn_env import DEFAULT_VERSION

    sub = parser.add_subparsers(dest="rknn_command", metavar="ACTION", required=True)
    s = sub.add_parser("setup", help="create the environment (reused if it already matches)")
    s.add_argument("--env", help="folder of the environment (default: dsops-rknn-env in the venv dsops runs from, "
                                 "or $DSOPS_RKNN_ENV)")
    s.add_argument("--version", default=DEFAULT_VERSION, help=f"rknn-toolkit2 version (default {DEFAULT_VERSION})")
    s.add_argument("--python", help="base interpreter for the venv, Python 3.8-3.12 (default: this one's base)")
    s.add_argument("--torch", dest="torch_requirement",
                   help="torch requirement for the env (default: this environment's torch release, so pip can "
                        "reuse its wheel; the toolkit imports torch but does not use it for ONNX models)")
    s.add_argument("--force", action="store_true", help="rebuild even if it exists")
    add_json_flag(s)
    s.set_defaults(_sub=_setup)
    i = sub.add_parser("info", help="show the environment's interpreter and versions")
    i.add_argument("--env")
    i.add_argument("--python", help="inspect this interpreter instead")
    add_json_flag(i)
    i.set_defaults(_sub=_info)


def run(args) -> int:
    return args._sub(args)


def _setup(args) -> int:
    from dsops.export.rknn_env import env_path, setup

    log = (lambda line: print(line, file=sys.stderr)) if args.json else print
    record = setup(args.env, version=args.version, python=args.python, torch_requirement=args.torch_requirement,
                   force=args.force, log=log)
    v = record["versions"]
    what = "reused" if record.get("reused") else f"created in {record['seconds']:.0f} s"
    emit(args, {"env": str(env_path(args.env)), **record},
         f"rknn env {env_path(args.env)} {what}: rknn-toolkit2 {v['rknn-toolkit2']}, numpy {v['numpy']}, "
         f"onnx {v['onnx']}, onnxruntime {v['onnxruntime']}, torch {v['torch']}, python {v['python']}")
    return 0


def _info(args) -> int:
    from dsops.export.rknn_env import probe, resolve_python

    python = resolve_python(args.env, args.python)
    v = probe(python)
    emit(args, v, "\n".join(f"{k}: {val}" for k, val in v.items()))
    return 0
