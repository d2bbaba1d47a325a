"""Pipeline parameters: named values declared in a top-level ``params:`` section, written ``${name}`` in the
stages' params, inputs and outputs and in ``workdir:``, and set from the command line by ``dsops run --set``.

An example is in `dsops run --help` (dsops/commands/run.py), the users' reference. The rules:

- A value that is exactly ``${name}`` becomes the parameter's value with its type (``epochs: ${epochs}`` stays a
  number); inside a longer string ``${name}`` is replaced by the value's text. ``$${`` writes a literal ``${``.
  That is all: no expressions, no defaults inline, no nesting.
- A parameter's type is its ``type:``, else ``path`` when a stage input uses it, else its default's type, else
  string. A ``--set`` value is read as that type (``--set epochs=5`` is the integer 5).
- A path is made absolute: a ``--set`` value against the current folder (what a user typed where they stand), a
  default against the pipeline file's folder (like every path written in the file). A value naming a stage's
  output (``NAME.OUTPUT``) stays that reference.
"""
from __future__ import annotations

import difflib
import json
import re
from pathlib import Path
from typing import Callable

from dsops.core.errors import UsageError
from dsops.core.schema import yaml_line

REF = re.compile(r"\$(\$?)\{([^{}]*)\}")
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
PYTHON_TYPES = {"path": str, "string": str, "integer": int, "number": (int, float), "boolean": bool}
STAGE_KEYS = ("params", "inputs", "outputs")     # the parts of a stage where ${name} is replaced
TRUE, FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def parse_sets(items: list[str]) -> dict[str, str]:
    """``--set NAME=VALUE`` flags -> {NAME: VALUE}."""
    given: dict[str, str] = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise UsageError(f"--set {item}: expected NAME=VALUE", fix="e.g. --set data=path/to/folder")
        if name in given:
            raise UsageError(f"--set {name} given twice ({given[name]!r}, {value!r})", fix="keep one of them")
        given[name] = value
    return given


def resolve_params(doc: dict, file: Path, given: dict[str, str], *, cwd: Path,
                   is_reference: Callable[[str], bool]) -> tuple[dict, dict[str, dict]]:
    """``doc`` with every ``${name}`` replaced, and per stage the parameters it used: {stage: {name: value}}."""
    declared = doc.get("params", {})

    def error(key_path: list, message: str, fix: str | None = None) -> UsageError:
        dotted = ".".join(str(p) for p in key_path)
        return UsageError(f"{dotted}: {message}", file=str(file), line=yaml_line(file, key_path), fix=fix)

    refs = list(_references(doc))
    for name, kp in refs:
        if not NAME.match(name):
            raise error(kp, f"${{{name}}} is not a parameter reference (names are letters, digits and _)",
                        fix="write ${name}, or $${ for a literal ${")
        if name not in declared:
            raise error(kp, f"${{{name}}}: no such pipeline param", fix=_did_you_mean(name, declared))
    for name in given:
        if name not in declared:
            raise UsageError(f"--set {name}: the pipeline has no param {name!r}", file=str(file),
                             fix=_did_you_mean(name, declared))
    as_input = {name for name, kp in refs if kp[0] == "stages" and kp[2] == "inputs"}
    values = {}
    for name, spec in declared.items():
        kp = ["params", name]
        kind = spec.get("type") or ("path" if name in as_input else
                                    _type_of(spec["default"]) if "default" in spec else "string")
        if name in given:
            value, base = _read(given[name], kind, name), cwd
            if kind == "path":
                value = str(Path(value).expanduser())   # `--set data=~/x`: the shell leaves that ~ alone
        elif "default" in spec:
            value, base = spec["default"], file.parent
            if isinstance(value, bool) != (kind == "boolean") or not isinstance(value, PYTHON_TYPES[kind]):
                raise error(kp + ["default"], f"default {value!r} is not of type {kind}",
                            fix=f"give a {kind} default, or change type:")
        else:
            about = f" ({spec['description']})" if spec.get("description") else ""
            raise error(kp, f"pipeline param {name!r}{about} is required: it has no default",
                        fix=f"pass --set {name}=VALUE to `dsops run`, or give it a default:")
        if kind == "path" and not is_reference(value):
            value = str((base / value).resolve())
        values[name] = value

    used: dict[str, dict] = {}
    out = dict(doc)
    if isinstance(doc.get("workdir"), str):
        out["workdir"] = _substitute(doc["workdir"], values, set())
    out["stages"] = {}
    for stage, spec in doc["stages"].items():
        names: set[str] = set()
        out["stages"][stage] = {k: _walk(v, lambda s: _substitute(s, values, names)) if k in STAGE_KEYS else v
                                for k, v in spec.items()}
        if names:
            used[stage] = {n: values[n] for n in sorted(names)}
    return out, used


def _references(doc: dict):
    """(name, key path) of every ``${name}`` where it is replaced."""
    places = [(["workdir"], doc["workdir"])] if isinstance(doc.get("workdir"), str) else []
    for stage, spec in doc["stages"].items():
        places += [(["stages", stage, k], spec[k]) for k in STAGE_KEYS if k in spec]
    while places:
        kp, value = places.pop()
        if isinstance(value, dict):
            places += [(kp + [k], v) for k, v in value.items()]
        elif isinstance(value, list):
            places += [(kp + [i], v) for i, v in enumerate(value)]
        elif isinstance(value, str):
            yield from ((m.group(2), kp) for m in REF.finditer(value) if not m.group(1))


def _walk(value, fn):
    if isinstance(value, dict):
        return {k: _walk(v, fn) for k, v in value.items()}
    if isinstance(value, list):
        return [_walk(v, fn) for v in value]
    return fn(value) if isinstance(value, str) else value


def _substitute(text: str, values: dict, used: set[str]):
    whole = REF.fullmatch(text)
    if whole and not whole.group(1):
        used.add(whole.group(2))
        return values[whole.group(2)]

    def one(m: re.Match) -> str:
        if m.group(1):
            return m.group(0)[1:]        # $${x} -> ${x}
        used.add(m.group(2))
        value = values[m.group(2)]
        return value if isinstance(value, str) else json.dumps(value)

    return REF.sub(one, text)


def _type_of(value) -> str:
    if isinstance(value, bool):
        return "boolean"
    return "integer" if isinstance(value, int) else "number" if isinstance(value, float) else "string"


def _read(text: str, kind: str, name: str):
    """A --set value as the parameter's type."""
    try:
        if kind == "integer":
            return int(text)
        if kind == "number":
            return float(text) if any(c in text for c in ".eE") or text.lower() in ("inf", "nan") else int(text)
    except ValueError:
        raise UsageError(f"--set {name}={text}: not {'an' if kind == 'integer' else 'a'} {kind}",
                         fix=f"give {name} a {kind}") from None
    if kind == "boolean":
        if text.lower() not in TRUE + FALSE:
            raise UsageError(f"--set {name}={text}: not a boolean", fix=f"use one of {', '.join(TRUE + FALSE)}")
        return text.lower() in TRUE
    return text


def _did_you_mean(name: str, declared) -> str:
    near = difflib.get_close_matches(name, list(declared), n=1)
    listed = ", ".join(declared) if declared else "(none: declare it in the pipeline's params: section)"
    return (f"did you mean {near[0]!r}? " if near else "") + f"pipeline params: {listed}"
