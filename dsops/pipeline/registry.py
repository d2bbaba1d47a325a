"""Stage kinds: ``dsops/stages/<kind>.py`` modules, found by name and checked against the stage contract."""
from __future__ import annotations

import difflib
import importlib
import inspect
import pkgutil
from dataclasses import dataclass
from types import ModuleType
from typing import Callable

from dsops.core import schema as core_schema
from dsops.core.errors import DsopsError, UsageError
from dsops.pipeline.imports import import_closure

PACKAGE = "dsops.stages"


@dataclass(frozen=True)
class StageKind:
    """What the runner needs from a stage module, checked once."""

    kind: str
    module: ModuleType
    inputs: tuple[str, ...]
    optional_inputs: tuple[str, ...]
    extra_inputs: bool
    outputs: dict[str, str]          # output name -> default file/folder name
    params_schema: str | None
    code: tuple[str, ...]            # the dsops modules it imports (itself included), then other distributions
    description: str
    run: Callable
    wants_context: bool
    check: Callable | None = None    # check(params, inputs) at load time; raises UsageError
    resumable: bool = False          # RESUMABLE: an interrupted run's staged outputs are kept and handed back

    def to_dict(self) -> dict:
        return {"kind": self.kind, "inputs": list(self.inputs), "optional_inputs": list(self.optional_inputs),
                "extra_inputs": self.extra_inputs, "outputs": dict(self.outputs),
                "params_schema": f"schemas/{self.params_schema}.schema.json" if self.params_schema else None,
                "code": list(self.code), "description": self.description, "resumable": self.resumable}


def known_kinds() -> list[str]:
    import dsops.stages as pkg

    return sorted(i.name for i in pkgutil.iter_modules(pkg.__path__) if not i.name.startswith("_"))


def unknown_kind_fix(kind: str) -> str:
    kinds = known_kinds()
    near = difflib.get_close_matches(kind, kinds, n=1)
    return (f"did you mean {near[0]!r}? " if near else "") + f"known kinds: {', '.join(kinds) or '(none)'}"


def load_kind(kind: str) -> StageKind:
    """Import ``dsops.stages.<kind>`` and check it; UsageError for an unknown kind, DsopsError for a bad module."""
    if kind not in known_kinds():
        raise UsageError(f"unknown stage kind {kind!r}", fix=unknown_kind_fix(kind))
    module = importlib.import_module(f"{PACKAGE}.{kind}")
    return check_module(module, kind)


def check_module(module: ModuleType, kind: str) -> StageKind:
    where = getattr(module, "__file__", None) or module.__name__

    def bad(msg: str) -> DsopsError:
        return DsopsError(f"stage module breaks the stage contract: {msg}", file=where,
                          fix="see the contract in dsops/stages/__init__.py")

    if getattr(module, "KIND", None) != kind:
        raise bad(f"KIND is {getattr(module, 'KIND', None)!r}, expected {kind!r} (the module name)")
    inputs = _names(module, "INPUTS", bad)
    optional = _names(module, "OPTIONAL_INPUTS", bad, default=())
    raw_outputs = getattr(module, "OUTPUTS", None)
    if isinstance(raw_outputs, dict):
        outputs = {str(k): str(v) for k, v in raw_outputs.items()}
    else:
        outputs = {name: name for name in _names(module, "OUTPUTS", bad)}
    if not outputs:
        raise bad("OUTPUTS is empty; a stage that writes nothing cannot be skipped or checked")
    if set(inputs) & set(optional):
        raise bad(f"inputs both required and optional: {sorted(set(inputs) & set(optional))}")
    schema = getattr(module, "PARAMS_SCHEMA", None)
    if schema is not None:
        try:
            core_schema.load_schema(schema)
        except FileNotFoundError:
            raise bad(f"PARAMS_SCHEMA is {schema!r} but schemas/{schema}.schema.json does not exist") from None
    if hasattr(module, "CODE"):
        raise bad("CODE is no longer read: the stage's code version is computed from the modules it imports "
                  "(dsops.pipeline.imports); delete it")
    code = import_closure(module.__name__)
    fn = getattr(module, "run", None)
    if not callable(fn):
        raise bad("no run(params, inputs, outputs) function")
    sig = inspect.signature(fn)
    resumable = bool(getattr(module, "RESUMABLE", False))
    if resumable and "context" not in sig.parameters:
        raise bad("RESUMABLE needs run(params, inputs, outputs, *, context): the context says what the kept "
                  "outputs hold (context.resume) and takes the stage's checkpoints (context.checkpoint)")
    return StageKind(kind=kind, module=module, inputs=inputs, optional_inputs=optional,
                     extra_inputs=bool(getattr(module, "EXTRA_INPUTS", False)), outputs=outputs,
                     params_schema=schema, code=code,
                     description=getattr(module, "DESCRIPTION", "") or _first_line(module.__doc__), run=fn,
                     wants_context="context" in sig.parameters,
                     check=getattr(module, "check", None), resumable=resumable)


def _names(module, attr, bad, default=None) -> tuple[str, ...]:
    value = getattr(module, attr, default)
    if value is None:
        raise bad(f"{attr} is missing")
    if isinstance(value, str) or not all(isinstance(v, str) and v.isidentifier() for v in value):
        raise bad(f"{attr} must be a tuple of identifiers, got {value!r}")
    return tuple(value)


def _first_line(doc: str | None) -> str:
    lines = (doc or "").strip().splitlines()
    return lines[0] if lines else ""
