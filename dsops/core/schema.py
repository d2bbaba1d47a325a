"""Load YAML safely and check it against the JSON Schemas in ``schemas/``, with errors that name file, key, fix."""
from __future__ import annotations

import difflib
import json
import os
from functools import lru_cache
from pathlib import Path

from dsops.core.errors import UsageError

SCHEMA_DIR = Path(__file__).resolve().parents[1] / "schemas"   # dsops/schemas: a link to the repo's schemas/, packaged


@lru_cache(maxsize=None)
def load_schema(name: str) -> dict:
    """``name`` is the file stem, e.g. "pipeline" for schemas/pipeline.schema.json."""
    path = SCHEMA_DIR / f"{name}.schema.json"
    with open(path, encoding="utf-8") as f:
        return json.load(f)


@lru_cache(maxsize=None)
def _registry():
    """Every schema in schemas/ by its $id, so one schema can $ref another ("class-map.schema.json")."""
    from referencing import Registry, Resource
    from referencing.jsonschema import DRAFT202012

    resources = []
    for p in sorted(SCHEMA_DIR.glob("*.schema.json")):
        doc = json.loads(p.read_text(encoding="utf-8"))
        if "$id" in doc:
            resources.append((doc["$id"], Resource.from_contents(doc, default_specification=DRAFT202012)))
    return Registry().with_resources(resources)


def load_yaml(path: str | os.PathLike):
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError("file not found", file=str(path)) from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark
        raise UsageError(f"not valid YAML: {e.problem} (column {mark.column + 1})" if mark else str(e),
                         file=str(path), line=(mark.line + 1) if mark else None) from None


def yaml_line(path: str | os.PathLike, key_path: list) -> int | None:
    """Best-effort 1-based line of a key path (e.g. ["stages", "ingest", "inputs"]) in a YAML file."""
    return _yaml_line(Path(path), list(key_path))


def _yaml_line(path: Path, key_path: list) -> int | None:
    """Best-effort line of a key path in a YAML file, from the composed node tree."""
    import yaml

    try:
        node = yaml.compose(path.read_text(encoding="utf-8"), Loader=yaml.SafeLoader)
    except Exception:  # the file parsed once already; a failure here only loses the line number
        return None
    line = None
    for part in key_path:
        if isinstance(node, yaml.MappingNode):
            nxt = next((v for k, v in node.value if k.value == str(part)), None)
            if nxt is None:
                break
            line = next(k for k, v in node.value if v is nxt).start_mark.line + 1
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(part, int) and part < len(node.value):
            node = node.value[part]
            line = node.start_mark.line + 1
        else:
            break
    return line


def validate(obj, schema_name: str, *, file: str | os.PathLike | None = None, prefix: tuple = ()) -> None:
    """Raise UsageError for the first (most specific) schema violation, naming the key path and what is allowed.

    ``prefix`` is where ``obj`` sits inside ``file`` (e.g. ``("stages", "split", "params")``), so a part of a
    larger document is reported with its full key path and line.
    """
    import jsonschema

    schema = load_schema(schema_name)
    validator = jsonschema.Draft202012Validator(schema, registry=_registry())
    errors = sorted(validator.iter_errors(obj), key=lambda e: (len(list(e.absolute_path)), e.path and str(e.path)))
    if not errors:
        return
    err = jsonschema.exceptions.best_match(errors)
    key_path = list(prefix) + list(err.absolute_path)
    dotted = ".".join(str(p) for p in key_path) or "(top level)"
    fix = _suggest(err)
    line = _yaml_line(Path(file), key_path + _offending_key(err)) if file and str(file).endswith((".yaml", ".yml")) \
        else None
    raise UsageError(f"{dotted}: {err.message}", file=str(file) if file else f"<{schema_name}>", line=line,
                     fix=fix or f"see schemas/{schema_name}.schema.json")


def _offending_key(err) -> list:
    """For errors about a key itself (unknown key, bad key name), the key, so the line points at it."""
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        allowed = err.schema.get("properties", {})
        extra = [k for k in err.instance if k not in allowed]
        return extra[:1]
    if "propertyNames" in err.schema_path and isinstance(err.instance, str):
        return [err.instance]
    return []


def _suggest(err) -> str | None:
    if err.validator == "additionalProperties" and isinstance(err.instance, dict):
        allowed = list(err.schema.get("properties", {}))
        extra = [k for k in err.instance if k not in allowed]
        hints = []
        for k in extra:
            near = difflib.get_close_matches(str(k), allowed, n=1)
            hints.append(f"{k!r}: did you mean {near[0]!r}?" if near else f"{k!r} is not a known key")
        return "; ".join(hints) + f" (allowed: {', '.join(allowed)})"
    if err.validator == "enum":
        near = difflib.get_close_matches(str(err.instance), [str(v) for v in err.validator_value], n=1)
        return (f"did you mean {near[0]!r}? " if near else "") + f"allowed: {', '.join(map(str, err.validator_value))}"
    return None


def load_config(path: str | os.PathLike, schema_name: str):
    """safe_load a YAML file and validate it; the common path for every user-written config."""
    obj = load_yaml(path)
    validate(obj, schema_name, file=path)
    return obj
