"""One default per setting: every ``default`` a stage's params schema states is the default the code applies.

A stage setting either feeds a config dataclass field or a function keyword (then the dataclass / signature holds
the default and the stage passes only what the YAML gives), or it is the stage's own (a gate such as
``max_errors``: then the stage's ``params.get(KEY, DEFAULT)`` holds it). The schema's ``default`` documents it; this
test reads all three so they cannot drift, and fails on a schema default nothing checks.
"""
from __future__ import annotations

import ast
import dataclasses
import inspect
from pathlib import Path

import pytest

from dsops.core.schema import load_schema
from dsops.pipeline.imports import import_closure, module_file
from dsops.pipeline.registry import known_kinds, load_kind


def _bindings() -> dict:
    """kind -> [(schema keys, dataclass or function their defaults live in)]."""
    from dsops.similarity.duplicates import DedupeConfig
    from dsops.curate.tags import apply_tags
    from dsops.deploy.flights import FlightsConfig
    from dsops.deploy.ranging_eval import RangingConfig
    from dsops.evaluate.run import evaluate_weights
    from dsops.export.config import ExportConfig
    from dsops.ingest.ingest import IngestConfig, ingest
    from dsops.ingest.validate import validate_manifest
    from dsops.prelabel.writer import prelabel
    from dsops.split.config import SplitConfig
    from dsops.synth.dataset import SynthConfig
    from dsops.train.config import TrainConfig

    return {"augment": [], "curate": [(("threshold", "verify", "min_inliers"), DedupeConfig)],
            "deploy_eval": [(None, FlightsConfig)],
            "evaluate": [(("split", "subset", "imgsz", "conf", "iou", "batch", "precision"), evaluate_weights)],
            "export": [(None, ExportConfig)], "ingest": [(("decode", "follow_links"), IngestConfig), (("decode",), ingest)],
            "split": [(None, SplitConfig)], "synth": [(None, SynthConfig)],
            "tags": [(("drop_excluded",), apply_tags)],
            "prelabel": [(("conf", "iou", "max_det", "imgsz"), prelabel)],
            "range_eval": [(None, RangingConfig)],
            "train": [(None, TrainConfig)], "validate": [(("decode",), validate_manifest)]}


def _resolve(node: dict, schema_name: str) -> tuple[dict, str]:
    """Follow ``$ref`` (same file or another schemas/ file) to the node it names."""
    while "$ref" in node:
        target, _, pointer = node["$ref"].partition("#")
        if target:
            schema_name = target.removesuffix(".schema.json")
        node = load_schema(schema_name)
        for part in pointer.strip("/").split("/") if pointer.strip("/") else []:
            node = node[part]
    return node, schema_name


def schema_defaults(schema_name: str) -> dict[str, tuple]:
    """key path ("near_duplicates.threshold") -> (default,) of every property that states one."""
    out: dict[str, tuple] = {}

    def walk(node: dict, name: str, prefix: str) -> None:
        node, name = _resolve(node, name)
        for key, prop in node.get("properties", {}).items():
            prop, pname = _resolve(prop, name)
            if "default" in prop:
                out[prefix + key] = (prop["default"],)
            if "properties" in prop:
                walk(prop, pname, f"{prefix}{key}.")

    walk(load_schema(schema_name), schema_name, "")
    return out


_MISSING = object()


def code_default(owner, path: str):
    """The default of ``path`` in a dataclass (nested dataclass fields followed) or a function's keyword."""
    if inspect.isfunction(owner):
        p = inspect.signature(owner).parameters.get(path)
        return _MISSING if p is None or p.default is inspect.Parameter.empty else p.default
    head, _, rest = path.partition(".")
    f = {f.name: f for f in dataclasses.fields(owner)}.get(head)
    if f is None:
        return _MISSING
    value = f.default if f.default is not dataclasses.MISSING else (
        f.default_factory() if f.default_factory is not dataclasses.MISSING else _MISSING)
    if not rest:
        return value
    return code_default(type(value), rest) if dataclasses.is_dataclass(value) else _MISSING


def _plain(v):
    """JSON's view of a default: tuples are lists, a dataclass its dict."""
    if dataclasses.is_dataclass(v):
        return {k: _plain(x) for k, x in dataclasses.asdict(v).items()}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def literal_defaults(kind: str) -> tuple[dict[str, list], set[str]]:
    """(KEY -> [DEFAULT, ...] of each ``params.get(KEY, DEFAULT)``, the KEYs of ``params.get(KEY)``) in the stage
    module and the stage modules it imports (curate uses split's cache_path): the stage's own defaults."""
    out: dict[str, list] = {}
    asked: set[str] = set()
    for name in import_closure(f"dsops.stages.{kind}"):
        if not name.startswith("dsops.stages."):
            continue
        tree = ast.parse(Path(module_file(name)).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get" \
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "params" and node.args \
                    and isinstance(node.args[0], ast.Constant):
                if len(node.args) > 1:
                    out.setdefault(node.args[0].value, []).append(ast.literal_eval(node.args[1]))
                else:                      # params.get(KEY): "given?", or a setting whose default is None
                    asked.add(node.args[0].value)
    return out, asked


@pytest.mark.parametrize("kind", known_kinds())
def test_each_schema_default_is_the_one_the_code_applies(kind):
    bindings = _bindings()
    assert kind in bindings, f"say in _bindings() which dataclass / function the {kind} stage's params feed"
    schema = load_kind(kind).params_schema
    stated = schema_defaults(schema) if schema else {}
    literals, asked = literal_defaults(kind)
    checked = set()
    for keys, owner in bindings[kind]:
        for path, (default,) in stated.items():
            if keys is not None and path.split(".")[0] not in keys:
                continue
            value = code_default(owner, path)
            if value is _MISSING:
                assert keys is None, f"{kind}: {path} is bound to {owner.__name__}, which has no default for it"
                continue
            assert _plain(value) == default, \
                f"{kind}: schemas/{schema}.schema.json says {path} defaults to {default!r}, " \
                f"{owner.__qualname__} to {value!r}"
            assert path.split(".")[0] not in literals, \
                f"{kind}: {path} defaults in {owner.__qualname__}; the stage must not repeat it in params.get"
            checked.add(path)
    for key, values in literals.items():
        if key in stated:
            assert all(v == stated[key][0] for v in values), \
                f"{kind}: params.get({key!r}, ...) defaults {values}, the schema {stated[key][0]!r}"
            checked.add(key)
        else:
            assert any(p.startswith(key + ".") for p in stated), \
                f"{kind}: params.get({key!r}, {values}) has a default the schema does not state"
    checked |= {k for k in asked if k in stated and stated[k][0] is None}
    unchecked = sorted(set(stated) - checked)
    assert not unchecked, f"{kind}: schema defaults no code default was compared with: {unchecked}"


def test_the_checker_sees_a_drift():
    """The comparison above is not vacuous: a dataclass default that differs from the schema is caught."""
    @dataclasses.dataclass
    class Drifted:
        threshold: int = 11

    assert code_default(Drifted, "threshold") == 11 != schema_defaults("stage-curate")["threshold"][0]
    assert schema_defaults("stage-split")["near_duplicates.threshold"] == (10,)
