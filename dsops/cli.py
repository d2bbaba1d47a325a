"""The `dsops` command line. Each command lives in ``dsops/commands/<name>.py`` and defines:

    NAME = "ingest"            # the sub-command
    HELP = "one line"          # shown in `dsops --help`
    def add_arguments(parser): ...
    def run(args) -> int: ...  # 0 ok, 1 data errors / failed checks; raise UsageError for 2

Command modules import heavy libraries (torch, cv2, fiftyone) inside ``run`` only, so `dsops --help` stays fast.
What they share (--json output, argument choices, config-over-flags) is ``dsops/commands/_common.py``; a module
whose name starts with ``_`` is no command.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from dsops import __version__
from dsops.core.errors import DsopsError


def _command_modules():
    import dsops.commands as pkg

    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"dsops.commands.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dsops", description="Drone-detection data to calibrated INT8 models.")
    parser.add_argument("--version", action="version", version=f"dsops {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except DsopsError as e:
        print(f"dsops {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
