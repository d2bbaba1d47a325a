"""Why a stage must run: its current fingerprint (params, code, inputs, outputs) against its lock entry.

An empty list of reasons means "skip: unchanged". Reasons are short sentences for people, e.g.
``params changed (seed: 1 -> 2)``, ``input manifest changed``, ``output report missing``.
"""
from __future__ import annotations

import json
from pathlib import Path

from dsops.core.io import sha256_json
from dsops.pipeline.hashing import HashCache, code_versions, path_hash
from dsops.pipeline.spec import Stage


def rel(path: Path, workdir: Path) -> str:
    """How a path is written in the lock: relative to the workdir where it can be, else absolute."""
    return path.relative_to(workdir).as_posix() if path.is_relative_to(workdir) else str(path)


def artifact(path: Path, workdir: Path, cache: HashCache) -> dict:
    return {"path": rel(path, workdir), **path_hash(path, cache)}


def static_fingerprint(stage: Stage) -> dict:
    modules = code_versions(stage.kind.code)
    fp = {"kind": stage.kind.kind, "params": stage.params, "params_hash": sha256_json(stage.params),
          "code": {"version": sha256_json(modules), "modules": modules}}
    if stage.pipeline_params:  # only then: the records of stages without ${...} stay as they were
        fp["pipeline_params"] = stage.pipeline_params
    return fp


def reasons_to_run(stage: Stage, entry: dict | None, fp: dict, inputs: dict[str, dict] | None,
                   workdir: Path, cache: HashCache) -> list[str]:
    """``inputs`` is None when an upstream stage will rerun first, so input hashes cannot be known yet."""
    if entry is None:
        return ["never run (no entry in the lock file)"]
    return fingerprint_changes(entry, fp, inputs) + _output_changes(stage, entry["outputs"], workdir, cache)


def fingerprint_changes(entry: dict, fp: dict, inputs: dict[str, dict] | None) -> list[str]:
    """What differs in kind, pipeline params, params, code and inputs between a lock record (a finished run, or
    an interrupted one) and now; inputs are skipped when None (not known yet)."""
    out: list[str] = []
    if entry["kind"] != fp["kind"]:
        out.append(f"kind changed ({entry['kind']} -> {fp['kind']})")
    used, recorded = fp.get("pipeline_params", {}), entry.get("pipeline_params", {})
    for name in sorted(set(used) | set(recorded)):
        if name not in recorded:
            out.append(f"now uses pipeline param {name}")
        elif name not in used:
            out.append(f"no longer uses pipeline param {name}")
        elif _short(used[name], 10**9) != _short(recorded[name], 10**9):
            # in full: a path param's difference is often at its end
            out.append(f"pipeline param {name} changed ({_short(recorded[name], 10**9)} -> "
                       f"{_short(used[name], 10**9)})")
    if entry["params_hash"] != fp["params_hash"]:
        out.append("params changed (" + params_diff(entry["params"], fp["params"]) + ")")
    if entry["code"]["version"] != fp["code"]["version"]:
        old = entry["code"]["modules"]
        changed = [m for m, h in fp["code"]["modules"].items() if old.get(m) != h] + \
                  [m for m in old if m not in fp["code"]["modules"]]
        out.append(f"code changed ({', '.join(changed)})")
    if inputs is not None:
        out += _artifact_changes("input", entry["inputs"], inputs)
    return out


def _artifact_changes(what: str, old: dict, new: dict) -> list[str]:
    out = []
    for k in sorted(set(old) | set(new)):
        if k not in old:
            out.append(f"{what} {k} added")
        elif k not in new:
            out.append(f"{what} {k} removed")
        elif old[k]["path"] != new[k]["path"]:
            out.append(f"{what} {k} path changed ({old[k]['path']} -> {new[k]['path']})")
        elif old[k]["hash"] != new[k]["hash"]:
            out.append(f"{what} {k} changed")
    return out


def _output_changes(stage: Stage, old: dict, workdir: Path, cache: HashCache) -> list[str]:
    out = []
    for k, path in stage.outputs.items():
        if k not in old:
            out.append(f"output {k} not recorded")
        elif old[k]["path"] != rel(path, workdir):
            out.append(f"output {k} path changed ({old[k]['path']} -> {rel(path, workdir)})")
        elif not path.exists():
            out.append(f"output {k} missing")
        elif path_hash(path, cache)["hash"] != old[k]["hash"]:
            out.append(f"output {k} changed since it was written")
    return out


def params_diff(old: dict, new: dict, limit: int = 3) -> str:
    """'a.b: 1 -> 2; c: added' for at most ``limit`` keys, then '+N more'."""
    a, b = _flatten(old), _flatten(new)
    parts = []
    for k in sorted(set(a) | set(b)):
        if k not in a:
            parts.append(f"{k}: added {_short(b[k])}")
        elif k not in b:
            parts.append(f"{k}: removed")
        elif _short(a[k], 10**9) != _short(b[k], 10**9):  # by JSON form: 1 and 1.0 hash differently
            parts.append(f"{k}: {_short(a[k])} -> {_short(b[k])}")
    more = f"; +{len(parts) - limit} more" if len(parts) > limit else ""
    return "; ".join(parts[:limit]) + more or "key order or number form"


def _flatten(d: dict, prefix: str = "") -> dict:
    flat = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            flat.update(_flatten(v, key + "."))
        else:
            flat[key] = v
    return flat


def _short(v, width: int = 40) -> str:
    text = json.dumps(v, ensure_ascii=False, sort_keys=True)
    return text if len(text) <= width else text[: width - 3] + "..."
