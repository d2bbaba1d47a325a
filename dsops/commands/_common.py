"""What the command modules share: ``--json`` output, arguments whose choices are read from the code that owns
them (the core types, the format registry, the training config, the exported heads), and a config file with the
flags that were given laid over it. Progress bars are ``dsops.core.progress`` (the library below uses them too).

Every command's ``add_arguments`` runs on each `dsops` call: nothing imported here may pull in torch.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from typing import Iterable

from dsops import formats
from dsops.core.errors import UsageError
from dsops.core.types import HEADS, SPLITS, SUBSETS
from dsops.train.config import PRECISIONS

DEDUPE_CACHE = ".dsops/cache/dedupe.json"   # split and dedupe share it: what one hashed, the other reads back


# --- output -------------------------------------------------------------------------------------------------
def add_json_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON document on stdout instead of a summary")


def emit(args, doc: dict, summary: str) -> None:
    """Print ``doc`` as JSON when --json was given, else the human summary."""
    if getattr(args, "json", False):
        json.dump(doc, sys.stdout, indent=2, default=str)
        sys.stdout.write("\n")
    else:
        print(summary)


# --- arguments with choices from one source ----------------------------------------------------------------
def add_split_arg(p, flag: str = "--split", **kw) -> None:
    p.add_argument(flag, choices=SPLITS, **kw)


def add_subset_arg(p, flag: str = "--subset", **kw) -> None:
    p.add_argument(flag, choices=SUBSETS, **kw)


def add_precision_arg(p, **kw) -> None:
    p.add_argument("--precision", choices=PRECISIONS, **kw)


def add_format_arg(p, flag: str = "--format", *, writing: bool = False, **kw) -> None:
    """An annotation format of the registry: one it writes (``writing``), or one it reads, or auto (detect it)."""
    p.add_argument(flag, choices=list(formats.WRITERS) if writing else ["auto", *formats.NAMES], **kw)


def add_head_arg(p) -> None:
    p.add_argument("--head", choices=HEADS, default="rknn",
                   help="rknn: nine raw maps for the NPU (default); decoded: [1, 4 + nc, A] boxes and scores")


def add_dedupe_cache_arg(p) -> None:
    p.add_argument("--cache", default=DEDUPE_CACHE,
                   help=f"perceptual-hash and pair-check cache file, shared by split and dedupe (default "
                        f"{DEDUPE_CACHE}); '' for none")


def add_width_arg(p) -> None:
    p.add_argument("--width", action="append", metavar="CLASS=M", help="physical width override (repeatable)")


def parse_widths(items: list[str] | None) -> dict:
    """--width CLASS=METRES items -> {class: metres, or None for CLASS=none (no distance for it)}."""
    out = {}
    for it in items or []:
        name, sep, val = it.partition("=")
        if not sep or not name:
            raise UsageError(f"--width {it!r} is not CLASS=METRES", fix="e.g. --width drone3=0.30 (or drone=none)")
        if val.strip().lower() in ("none", "unknown", ""):
            out[name] = None
            continue
        try:
            w = float(val)
        except ValueError:
            raise UsageError(f"--width {it!r}: {val!r} is not a number", fix="e.g. --width drone3=0.30") from None
        if w <= 0:
            raise UsageError(f"--width {it!r}: the width must be positive metres")
        out[name] = w
    return out


# --- config file, then flags -------------------------------------------------------------------------------
def flags_given(args, dests: Iterable[str]) -> dict:
    """The flags among ``dests`` that were given, by dest: a flag left at its default (None) is not."""
    return {d: getattr(args, d) for d in dests if getattr(args, d) is not None}


def merge_flags(config: dict | None, args, keys: Iterable[str | tuple[str, str]]) -> dict:
    """A copy of ``config`` (a config file's dict; None: none) with each given flag laid over it. ``keys``: dest
    names that are also the config key, or ("section.key", dest) pairs; a flag not given keeps the file's value."""
    out = copy.deepcopy(config or {})
    for key in keys:
        path, dest = (key, key) if isinstance(key, str) else key
        value = getattr(args, dest)
        if value is None:
            continue
        *sections, last = path.split(".")
        d = out
        for s in sections:
            d = d.setdefault(s, {})
        d[last] = value
    return out
