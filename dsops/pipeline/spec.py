"""Load a pipeline YAML into checked, ordered stages, before anything runs.

Everything a user can get wrong in the file is caught here with file, line, key path and a fix: schema errors,
unknown stage kinds, params that break the kind's schema, unknown or missing inputs/outputs, references to
unknown stages or outputs, missing input paths, two stages writing one path, and cycles.
"""
from __future__ import annotations

import difflib
import heapq
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from dsops.core.errors import UsageError
from dsops.core.schema import load_yaml, validate, yaml_line
from dsops.pipeline.params import resolve_params
from dsops.pipeline.registry import StageKind, known_kinds, load_kind, unknown_kind_fix

REFERENCE = re.compile(r"^([A-Za-z_][A-Za-z0-9_-]*)\.([A-Za-z_][A-Za-z0-9_]*)$")


@dataclass(frozen=True)
class Input:
    name: str
    path: Path                              # absolute
    written: str                            # as in the YAML
    producer: tuple[str, str] | None = None  # (stage, output) that writes it, if any


@dataclass
class Stage:
    name: str
    kind: StageKind
    params: dict
    inputs: dict[str, Input]
    outputs: dict[str, Path]                # absolute final paths
    index: int                              # position in the file, to keep the file's order where it is free
    upstream: tuple[str, ...] = ()
    pipeline_params: dict = field(default_factory=dict)  # the ${name}s it uses -> their resolved values

    @property
    def key_path(self) -> tuple[str, str]:
        return ("stages", self.name)


@dataclass
class Pipeline:
    file: Path
    name: str
    workdir: Path
    stages: dict[str, Stage] = field(default_factory=dict)  # in run order

    @property
    def lock_path(self) -> Path:
        return self.workdir / f"{self.name}.lock"

    @property
    def log_dir(self) -> Path:
        return self.workdir / "logs"

    @property
    def staging_dir(self) -> Path:
        return self.workdir / ".staging"

    @property
    def hash_cache_path(self) -> Path:
        return self.workdir / ".cache" / "hashes.json"

    @property
    def guard_path(self) -> Path:
        """Holds the pid of the `dsops run` using the workdir."""
        return self.workdir / ".running"

    def with_upstream(self, name: str) -> list[str]:
        """``name`` and every stage it depends on, in run order."""
        need, todo = set(), [name]
        while todo:
            n = todo.pop()
            if n not in need:
                need.add(n)
                todo.extend(self.stages[n].upstream)
        return [n for n in self.stages if n in need]


def load_pipeline(path: str | os.PathLike, *, workdir: str | os.PathLike | None = None,
                  params: dict[str, str] | None = None) -> Pipeline:
    """Read, validate and bind ``path``. ``workdir`` (relative to the cwd) overrides the file's ``workdir:``;
    ``params`` (`dsops run --set NAME=VALUE`, as text) set pipeline params (dsops.pipeline.params)."""
    path = Path(path).resolve()
    doc = load_yaml(path)
    _reject_duplicate_keys(path)
    validate(doc, "pipeline", file=path)

    def is_reference(value) -> bool:
        m = REFERENCE.match(value)
        return bool(m) and m.group(1) in doc["stages"]

    doc, used = resolve_params(doc, path, params or {}, cwd=Path.cwd(), is_reference=is_reference)
    name = doc.get("name", path.stem)
    if workdir is not None:
        wd = Path(workdir).resolve()
    elif "workdir" in doc:
        wd = (path.parent / doc["workdir"]).resolve()
    else:
        wd = (Path.cwd() / "work" / name).resolve()
    pipeline = Pipeline(path, name, wd)
    reserved = (pipeline.lock_path, pipeline.log_dir, pipeline.staging_dir, pipeline.hash_cache_path.parent,
                pipeline.guard_path)
    pipeline.stages = _Binder(path, wd, doc["stages"], reserved).ordered()
    for stage_name, values in used.items():
        pipeline.stages[stage_name].pipeline_params = values
    return pipeline


class _Binder:
    def __init__(self, file: Path, workdir: Path, stages_doc: dict, reserved: tuple[Path, ...]):
        self.file = file
        self.workdir = workdir
        self.reserved = reserved
        self.doc = stages_doc
        self.stages: dict[str, Stage] = {}
        for i, (name, spec) in enumerate(stages_doc.items()):
            self.stages[name] = self._stage(i, name, spec)
        self._check_outputs_disjoint()
        for stage in self.stages.values():
            stage.inputs = {k: self._input(stage, k, v) for k, v in self.doc[stage.name].get("inputs", {}).items()}
            stage.upstream = tuple(dict.fromkeys(i.producer[0] for i in stage.inputs.values() if i.producer))
            self._stage_check(stage)

    def error(self, key_path: list, message: str, fix: str | None = None) -> UsageError:
        dotted = ".".join(str(p) for p in key_path)
        return UsageError(f"{dotted}: {message}", file=str(self.file), line=yaml_line(self.file, key_path), fix=fix)

    # --- one stage ---------------------------------------------------------------------------------------
    def _stage(self, index: int, name: str, spec: dict) -> Stage:
        kp = ["stages", name]
        kind_name = spec.get("kind", name)
        if kind_name not in known_kinds():
            implicit = "" if "kind" in spec else " (the stage name, as no kind: is given)"
            raise self.error(kp + ["kind"] if "kind" in spec else kp, f"unknown stage kind {kind_name!r}{implicit}",
                             fix=unknown_kind_fix(kind_name))
        kind = load_kind(kind_name)
        params = spec.get("params", {})
        if kind.params_schema:
            validate(params, kind.params_schema, file=self.file, prefix=tuple(kp + ["params"]))
        elif params:
            raise self.error(kp + ["params"], f"stage kind {kind.kind!r} takes no params", fix="remove params:")
        declared = set(kind.inputs) | set(kind.optional_inputs)
        given = spec.get("inputs", {})
        if not kind.extra_inputs:
            for k in given:
                if k not in declared:
                    raise self.error(kp + ["inputs", k], f"stage kind {kind.kind!r} has no input {k!r}",
                                     fix=_did_you_mean(k, declared, "inputs"))
        missing = [k for k in kind.inputs if k not in given]
        if missing:
            raise self.error(kp + ["inputs"] if "inputs" in spec else kp,
                             f"required input(s) not given: {', '.join(missing)}",
                             fix=f"add inputs: {{{missing[0]}: STAGE.OUTPUT or a path}}")
        outputs = {}
        for k, v in spec.get("outputs", {}).items():
            if k not in kind.outputs:
                raise self.error(kp + ["outputs", k], f"stage kind {kind.kind!r} has no output {k!r}",
                                 fix=_did_you_mean(k, kind.outputs, "outputs"))
            outputs[k] = (self.workdir / v).resolve()
        for k, default in kind.outputs.items():
            outputs.setdefault(k, (self.workdir / name / default).resolve())
        for k, p in outputs.items():
            if self.workdir.is_relative_to(p):
                raise self.error(kp + ["outputs", k], f"output path {p} is the workdir or contains it",
                                 fix="give the output a path inside the workdir, e.g. NAME/OUTPUT")
            clash = next((r for r in self.reserved if _overlap(p, r)), None)
            if clash is not None:
                raise self.error(kp + ["outputs", k], f"output path {p} overlaps {clash.name}, which the runner "
                                 "keeps in the workdir", fix="choose another path")
        return Stage(name, kind, params, {}, outputs, index)

    def _stage_check(self, stage: Stage) -> None:
        """The kind's own load-time check of params against inputs (e.g. ingest: sources name inputs)."""
        if stage.kind.check is None:
            return
        try:
            stage.kind.check(stage.params, {k: i.path for k, i in stage.inputs.items()})
        except UsageError as e:
            raise self.error(["stages", stage.name, "params"], e.message, e.fix) from None

    def _check_outputs_disjoint(self) -> None:
        seen: list[tuple[Path, str, str]] = []
        for stage in self.stages.values():
            for out, p in stage.outputs.items():
                for q, other, other_out in seen:
                    if _overlap(p, q):
                        how = "the same path" if p == q else "overlapping paths"
                        raise self.error(["stages", stage.name, "outputs", out],
                                         f"{how} as {other}.{other_out} ({p})",
                                         fix="give every output its own path; two stages never write one place")
                seen.append((p, stage.name, out))

    def _input(self, stage: Stage, name: str, written: str) -> Input:
        kp = ["stages", stage.name, "inputs", name]
        m = REFERENCE.match(written)
        if m and m.group(1) in self.stages:
            src, out = m.groups()
            if src == stage.name:
                raise self.error(kp, f"stage {stage.name!r} cannot read its own output {written!r}")
            outputs = self.stages[src].outputs
            if out not in outputs:
                raise self.error(kp, f"stage {src!r} has no output {out!r}", fix=_did_you_mean(out, outputs, "outputs"))
            return Input(name, outputs[out], written, (src, out))
        p = (self.file.parent / written).resolve()
        producer = self._producer(p)
        if producer and producer[0] == stage.name:
            raise self.error(kp, f"input path {written!r} lies in this stage's own output {producer[1]!r}")
        if producer is None and not p.exists():
            near = difflib.get_close_matches(m.group(1), self.stages, n=1) if m else []
            fix = (f"did you mean {near[0]}.{m.group(2)}? (NAME.OUTPUT refers to a stage's output)" if near else
                   "paths are relative to the pipeline file's folder; NAME.OUTPUT refers to an output of stage NAME")
            raise self.error(kp, f"input {written!r} is neither an output of a stage nor an existing path ({p})", fix)
        return Input(name, p, written, producer)

    def _producer(self, p: Path) -> tuple[str, str] | None:
        for s in self.stages.values():
            for out, q in s.outputs.items():
                if _overlap(p, q):
                    return s.name, out
        return None

    # --- order -------------------------------------------------------------------------------------------
    def ordered(self) -> dict[str, Stage]:
        """Topological order; among stages free to go, the one written first goes first."""
        pending = {n: set(s.upstream) for n, s in self.stages.items()}
        ready = [(s.index, n) for n, s in self.stages.items() if not pending[n]]
        heapq.heapify(ready)
        order: list[str] = []
        while ready:
            _, n = heapq.heappop(ready)
            order.append(n)
            for m, deps in pending.items():
                if n in deps:
                    deps.discard(n)
                    if not deps:
                        heapq.heappush(ready, (self.stages[m].index, m))
        if len(order) < len(self.stages):
            cycle = self._cycle({n for n in self.stages if n not in order})
            raise self.error(["stages", cycle[0], "inputs"], "stages form a cycle: " + " -> ".join(cycle),
                             fix="a stage can only read outputs of stages that do not read its own outputs")
        return {n: self.stages[n] for n in order}

    def _cycle(self, left: set[str]) -> list[str]:
        start = min(left, key=lambda n: self.stages[n].index)
        path, n = [start], start
        while True:
            n = next(u for u in self.stages[n].upstream if u in left)
            if n in path:
                return path[path.index(n):] + [n]
            path.append(n)


def _overlap(p: Path, q: Path) -> bool:
    """One is the other or lies inside it."""
    return p.is_relative_to(q) or q.is_relative_to(p)


def _did_you_mean(word: str, choices, what: str) -> str:
    choices = list(choices)
    near = difflib.get_close_matches(word, choices, n=1)
    return (f"did you mean {near[0]!r}? " if near else "") + f"{what}: {', '.join(choices) or '(none)'}"


def _reject_duplicate_keys(path: Path) -> None:
    """yaml.safe_load keeps the last of two equal keys; two stages with one name would silently become one."""
    import yaml

    def walk(node, key_path):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for k, v in node.value:
                if k.value in seen:
                    dotted = ".".join(key_path + [k.value])
                    raise UsageError(f"{dotted}: key given twice (first on line {seen[k.value]})", file=str(path),
                                     line=k.start_mark.line + 1, fix="rename or merge one of them")
                seen[k.value] = k.start_mark.line + 1
                walk(v, key_path + [str(k.value)])
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                walk(v, key_path + [str(i)])

    walk(yaml.compose(path.read_text(encoding="utf-8"), Loader=yaml.SafeLoader), [])
