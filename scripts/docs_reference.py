"""The docs site's generated pages: the reference (CLI, config keys, files, validation codes, stage kinds) read from
the code, and the benchmark pages read from ``benchmarks/results/*.json``. Nothing here is written twice: a page is
rebuilt from its source on every ``mkdocs build`` (this file is a mkdocs hook, see ``hooks:`` in mkdocs.yml), so it
cannot drift from the code.

    python scripts/docs_reference.py OUT_DIR     # write the generated pages to OUT_DIR to read them as text
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:                    # the hook runs inside mkdocs, maybe not from the repo root
    sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results"
WIDTH = "100"                                    # argparse wraps help at $COLUMNS: the same page on any terminal

# Pictures a page shows, each produced from a file in the repository (docs test: every image has a source here).
FIGURES = {
    "figures/quickstart.box_sizes.png": "data_cards/quickstart.box_sizes.png",
    "figures/quickstart.image_sizes.png": "data_cards/quickstart.image_sizes.png",
    "figures/dronenet.box_sizes.png": "data_cards/dronenet.box_sizes.png",
    "figures/dronenet.image_sizes.png": "data_cards/dronenet.image_sizes.png",
}


# --- small markdown helpers -----------------------------------------------------------------------------------
def cell(v) -> str:
    """A value as one table cell: pipes escaped, newlines folded."""
    s = "" if v is None else str(v)
    return s.replace("|", "\\|").replace("\n", " ")


def code(v) -> str:
    return f"`{v}`" if v not in (None, "") else ""


def table(header: list[str], rows: list[list], align: str | None = None) -> str:
    align = align or "l" * len(header)
    sep = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(sep) + " |"]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def fmt(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


# --- the CLI ----------------------------------------------------------------------------------------------------
def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def _option_rows(parser: argparse.ArgumentParser) -> list[list]:
    rows = []
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.help == argparse.SUPPRESS:
            continue
        names = ", ".join(f"`{o}`" for o in a.option_strings) or f"`{a.metavar or a.dest}`"
        if a.choices and not isinstance(a.choices, dict):
            names += " {" + ", ".join(str(c) for c in a.choices) + "}"
        default = a.default if a.default not in (None, False, [], argparse.SUPPRESS) else ""
        helptext = (a.help or "").replace("%%", "%")
        if "%(default)" in helptext:
            helptext = helptext.replace("%(default)s", str(a.default))
        rows.append([names, code(default), helptext + (" (required)" if a.required and a.option_strings else "")])
    return rows


def _command_section(path: str, parser: argparse.ArgumentParser, level: int) -> str:
    out = [f"{'#' * level} `{path}`\n"]
    desc = parser.description or ""
    usage = parser.format_usage().strip()
    out.append(f"```text\n{usage}\n```\n")
    if desc:
        out.append(f"```text\n{desc.rstrip()}\n```\n")
    rows = _option_rows(parser)
    if rows:
        out.append(table(["argument", "default", "meaning"], rows))
    for name, sub in _subparsers(parser).items():
        out.append(_command_section(f"{path} {name}", sub, level + 1))
    return "\n".join(out)


def cli_page() -> str:
    os.environ["COLUMNS"] = WIDTH
    from dsops.cli import build_parser

    parser = build_parser()
    commands = _subparsers(parser)
    out = ["# Command reference\n",
           "Generated from dsops' own argparse parser (`dsops/cli.py`, one module per command in "
           "`dsops/commands/`): each command's usage, its description and every option with its default. "
           "`dsops COMMAND --help` prints the same. Every command that reports takes `--json`; exit codes are "
           "0 ok, 1 data errors or failed checks, 2 usage errors.\n",
           table(["command", "what it does"],
                 [[f"[`dsops {n}`](#dsops-{n})", _help_of(parser, n)] for n in commands])]
    for name, sub in commands.items():
        out.append(_command_section(f"dsops {name}", sub, 2))
    return "\n".join(out)


def _help_of(parser, name: str) -> str:
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for ca in a._choices_actions:
                if ca.dest == name:
                    return ca.help or ""
    return ""


def train_flags() -> dict[str, str]:
    """Training config key -> the `dsops train` flag that sets it (keys missing here: config file only)."""
    from dsops.cli import build_parser
    from dsops.commands import train as train_cmd

    sub = _subparsers(build_parser())["train"]
    flags = {}
    for a in sub._actions:
        if a.dest in train_cmd.OVERRIDES and a.option_strings:
            flags[a.dest] = " / ".join(o for o in a.option_strings if o.startswith("--"))
    return flags


def export_flags() -> dict[str, str]:
    from dsops.cli import build_parser
    from dsops.commands import export as export_cmd

    int8 = _subparsers(_subparsers(build_parser())["export"])["int8"]
    by_dest = {a.dest: a.option_strings[0] for a in int8._actions if a.option_strings}
    flags = {}
    for k in export_cmd.FLAG_KEYS:
        key, dest = (k, k) if isinstance(k, str) else k
        flags[key] = by_dest.get(dest, "")
    flags["ort.enabled"], flags["rknn.enabled"] = "--no-ort", "--no-rknn"
    return flags


# --- config keys --------------------------------------------------------------------------------------------
def _schema(name: str) -> dict:
    return json.loads((ROOT / "schemas" / f"{name}.schema.json").read_text())


def _schema_type(p: dict) -> str:
    if "enum" in p:
        return " | ".join(json.dumps(v) for v in p["enum"])
    t = p.get("type", "")
    return " | ".join(t) if isinstance(t, list) else t


def config_page() -> str:
    from dsops.export.config import ExportConfig
    from dsops.train.config import TrainConfig

    tschema = _schema("train-config")["properties"]
    tflags = train_flags()
    rows = []
    for f in dataclasses.fields(TrainConfig):
        p = tschema.get(f.name, {})
        flag = tflags.get(f.name)
        rows.append([f"`{f.name}`", code(json.dumps(getattr(TrainConfig(), f.name))), _schema_type(p),
                     f"`{flag}`" if flag else "**config file only**", p.get("description", "")])
    only = [f"`{f.name}`" for f in dataclasses.fields(TrainConfig) if f.name not in tflags]
    out = ["# Configuration keys\n",
           "Generated from the config dataclasses (`dsops/train/config.py`, `dsops/export/config.py`: the defaults) "
           "and their JSON Schemas (`schemas/train-config.schema.json`, `schemas/stage-export.schema.json`: types "
           "and meanings). A config file holds any subset of these keys; a flag given on the command line wins over "
           "the file.\n",
           "## Training (`dsops train --config FILE`, the train stage's `config`)\n",
           f"Keys with no flag can only be set in a config file: {', '.join(only)}.\n",
           "```yaml\n# train.yaml: any of the keys below\noptimizer: SGD\nnbs: 16\nchannels_last: false\n```\n",
           table(["key", "default", "type", "flag", "meaning"], rows)]
    eschema = _schema("stage-export")["properties"]
    eflags = export_flags()
    rows = []
    cfg = ExportConfig()
    for f in dataclasses.fields(ExportConfig):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            sub_schema = eschema.get(f.name, {}).get("properties", {})
            for g in dataclasses.fields(value):
                key = f"{f.name}.{g.name}"
                p = sub_schema.get(g.name, {})
                rows.append([f"`{key}`", code(json.dumps(getattr(value, g.name))), _schema_type(p),
                             code(eflags.get(key)), p.get("description", "")])
        else:
            p = eschema.get(f.name, {})
            rows.append([f"`{f.name}`", code(json.dumps(value)), _schema_type(p), code(eflags.get(f.name)),
                         p.get("description", "")])
    out += ["## Export (`dsops export int8 --config FILE`, the export stage's params)\n",
            "Nested keys are written nested in the file (`calib: {count: 40}`).\n",
            table(["key", "default", "type", "flag", "meaning"], rows)]
    return "\n".join(out)


# --- files (schemas/) ---------------------------------------------------------------------------------------
def _prop_rows(props: dict, prefix: str = "", depth: int = 0) -> list[list]:
    rows = []
    for name, p in props.items():
        if not isinstance(p, dict):
            continue
        key = prefix + name
        default = code(json.dumps(p["default"])) if "default" in p else ""
        rows.append([f"`{key}`", _schema_type(p), default, p.get("description", "")])
        if depth < 1 and isinstance(p.get("properties"), dict):
            rows += _prop_rows(p["properties"], key + ".", depth + 1)
    return rows


def files_page() -> str:
    out = ["# Files dsops reads and writes\n",
           "Generated from the JSON Schemas in `schemas/`: every config a user writes and every file dsops emits is "
           "validated against one of them. Top-level keys and one level below are listed; the schema file has the "
           "rest. An editor with JSON Schema support (VS Code's YAML extension) can check a config against the "
           "same file.\n"]
    schemas = sorted((ROOT / "schemas").glob("*.schema.json"))
    out.append(table(["file", "schema"], [[_schema_title(s), f"[`{s.name}`](#{_anchor(s)})"] for s in schemas]))
    for s in schemas:
        d = json.loads(s.read_text())
        out.append(f"## {s.name.removesuffix('.schema.json')} {{ #{_anchor(s)} }}\n")
        out.append(f"**{d.get('title', s.name)}** (`schemas/{s.name}`)\n")
        if d.get("description"):
            out.append(d["description"] + "\n")
        rows = _prop_rows(d.get("properties", {}))
        if rows:
            out.append(table(["key", "type", "default", "meaning"], rows))
    return "\n".join(out)


def _schema_title(s: Path) -> str:
    return json.loads(s.read_text()).get("title", s.name)


def _anchor(s: Path) -> str:
    return "schema-" + s.name.removesuffix(".schema.json")


# --- validation codes and stage kinds ----------------------------------------------------------------------
def codes_page() -> str:
    from dsops.core.codes import CODES

    out = ["# Validation codes\n",
           "Generated from the code table (`dsops/core/codes.py`); `dsops validate --codes` prints the same. An "
           "**error** quarantines the image it names (its boxes are dropped, the code is the reason); a **warning** "
           "keeps the image, repaired where it says so (a clipped box); **info** is counted and changes nothing. "
           "Codes are stable: reports and scripts key on them.\n"]
    for sev in ("error", "warning", "info"):
        rows = [[f"`{k}`", c.meaning, c.fix] for k, c in CODES.items() if c.severity.value == sev]
        out += [f"## {sev.capitalize()} ({len(rows)})\n", table(["code", "meaning", "fix"], rows)]
    return "\n".join(out)


def stages_page() -> str:
    from dsops.pipeline.registry import known_kinds, load_kind

    out = ["# Stage kinds\n",
           "Generated from the stage registry (`dsops/pipeline/registry.py`, one module per kind in "
           "`dsops/stages/`); `dsops stages` prints the same. A pipeline stage names its `kind`; its `params` are "
           "checked against the schema named here when the pipeline loads, before anything runs.\n"]
    rows = []
    for kind in known_kinds():
        k = load_kind(kind)
        params = f"[`{k.params_schema}`](files.md#schema-{k.params_schema})" if k.params_schema else ""
        ins = ", ".join([*(f"`{i}`" for i in k.inputs), *(f"`{i}` (optional)" for i in k.optional_inputs),
                         *(["any other name (one per source)"] if k.extra_inputs else [])]) or "none"
        outs = ", ".join(f"`{n}` (`{d}`)" for n, d in k.outputs.items())
        rows.append([f"`{kind}`", k.description.split("\n\n")[0].replace("\n", " "), ins, outs, params])
    out.append(table(["kind", "what it does", "inputs", "outputs (default name)", "params"], rows))
    return "\n".join(out)


# --- benchmarks -----------------------------------------------------------------------------------------------
def _git_date(path: Path) -> str:
    """The day a results file was first committed: the date of the measurement where the file records none."""
    try:
        out = subprocess.run(["git", "log", "--diff-filter=A", "--format=%as", "--", str(path)], cwd=ROOT,
                             capture_output=True, text=True, timeout=10).stdout.split()
    except (OSError, subprocess.SubprocessError):
        out = []
    return f"{out[-1]} (committed; the file records no date)" if out else "not recorded"


def _cpu_of(d: dict, path: Path) -> str:
    cpu = d.get("cpu")
    if isinstance(cpu, dict):
        isa = ", ".join(cpu.get("isa", []))
        return f"{cpu.get('model', '?')}, {cpu.get('cores', '?')} cores; {isa}"
    if isinstance(cpu, str):
        return cpu
    import re

    m = re.search(r"(amd|intel|arm)-[a-z0-9-]+", path.stem)
    return f"{m.group(0) if m else path.stem} (from the file name; the file records no CPU)"


def _flags(args: dict, skip=("out", "work", "reference_python")) -> str:
    parts = []
    for k, v in args.items():
        if k in skip or v is None or v is False or v == []:
            continue
        flag = "--" + k.replace("_", "-")
        if v is True:
            parts.append(flag)
        elif isinstance(v, list):
            if k == "variant":
                parts += [f"--variant '{x}'" if " " in x else f"--variant {x}" for x in v]
            else:
                parts.append(flag + " " + " ".join(str(x) for x in v))
        else:
            parts.append(f"{flag} {v}")
    return " ".join(parts)


def _train_file(path: Path, d: dict) -> str:
    a = d.get("args", {})
    ref = " --reference-python REF/bin/python" if a.get("reference_python") else ""
    cmd = f".venv/bin/python benchmarks/train.py {_flags(a)}{ref} --out {path.relative_to(ROOT)}"
    rows = []
    for r in d.get("rows", []):
        rows.append([r.get("row", ""), r.get("precision", ""), fmt(r.get("img_s"), 1), fmt(r.get("wall_s"), 0),
                     fmt(r.get("mAP50")), fmt(r.get("mAP50_95"))])
    schedule = (f"DroneNet {a.get('images')} train / {a.get('val_images')} val, {a.get('imgsz')} px, batch "
                f"{a.get('batch')}, {a.get('epochs') or ('2 (fast)' if a.get('fast') else 10)} epochs, seed "
                f"{a.get('seed')}" + (", img/s only (`--fast`)" if a.get("fast") else ""))
    return "\n".join([
        f"### {path.stem}\n",
        f"- machine: {_cpu_of(d, path)}; torch {d.get('versions', {}).get('torch', '?')}",
        f"- date: {d.get('date', _git_date(path))}",
        f"- schedule: {schedule}",
        f"- results file: `benchmarks/results/{path.name}`\n",
        f"```console\n$ {cmd}\n```\n",
        table(["row", "precision", "train img/s", "wall s", "val mAP50", "val mAP50-95"], rows, "llrrrr")])


def _kernels_file(path: Path, d: dict) -> str:
    a = d.get("args", {})
    cmd = f".venv/bin/python benchmarks/train_kernels.py {_flags(a)} --json {path.relative_to(ROOT)}"
    rows = [[r.get("kind"), r.get("pass"), fmt(r.get("ms"), 1), r.get("calls"), fmt(r.get("gflop"), 2)]
            for r in d.get("rows", [])]
    step = d.get("step_ms")
    batch = a.get("batch") or 0
    return "\n".join([
        f"### {path.stem}\n",
        f"- machine: {_cpu_of(d, path)}; torch {d.get('torch', '?')}",
        f"- date: {d.get('date', _git_date(path))}",
        f"- one forward + backward: {fmt(step, 1)} ms ({fmt(batch * 1000 / step, 1) if step else '–'} img/s), "
        f"convolutions {fmt(d.get('conv_ms'), 1)} ms; SGEMM {fmt(d.get('sgemm_gflop_s'), 0)} GFLOP/s; "
        f"page faults {d.get('page_faults')}; ceiling with everything but the convolutions free "
        f"{fmt(d.get('ceiling_img_s'), 1)} img/s",
        f"- results file: `benchmarks/results/{path.name}`\n",
        f"```console\n$ {cmd}\n```\n",
        table(["kernel", "pass", "ms", "calls", "GFLOP"], rows, "llrrr")])


# What the model labels of the INT8 results files stand for (the files keep the label only).
INT8_MODELS = {
    "qs1120-s0": "the quickstart (1120 frames, 15 epochs), train seed 0", "qs1120-s1": "the same, train seed 1",
    "qs1120-s2": "the same, train seed 2", "qs1120-s3": "the same, train seed 3",
    "qs1120-bf16": "the quickstart, train seed 0, training forced to bf16 (emulated on that CPU)",
    "qsA": "the 800-frame quickstart of before (288 train frames, 30 epochs), fp32",
    "qs800": "the 800-frame quickstart of before (288 train frames, 30 epochs), fp32",
    "qs-bf16": "the 800-frame quickstart, training forced to bf16", "qs0e20": "a quickstart model stopped at epoch 20",
    "small-s0": "a small quickstart at 160 px, seed 0", "small-s1": "a small quickstart at 160 px, seed 1",
    "dronenet": "ADG-YOLO on DroneNet photos, 320 px, 20 epochs",
}


def _int8_file(path: Path, runs: list) -> str:
    models = sorted({r["model"] for r in runs})
    recipes = sorted({r["recipe"] for r in runs})
    seeds = sorted({r["seed"] for r in runs})
    more = "more-test" in path.name
    cmd = (".venv/bin/python benchmarks/int8_recipes.py " + " ".join(f"--model {m}=RUN:MANIFEST" for m in models)
           + f" --recipes {' '.join(recipes)} --seeds {' '.join(map(str, seeds))}"
           + (" --more-test more-test.jsonl" if more else "") + f" --out {path.relative_to(ROOT)}")
    rows = []
    for r in runs:
        b = r.get("backends", {})
        o, k = b.get("ort", {}), b.get("rknn", {})
        ci = lambda x: f"{x['ci'][0]:+.2f} .. {x['ci'][1]:+.2f}" if x.get("ci") else ""  # noqa: E731
        rows.append([r["model"], r["recipe"], r["seed"], r.get("images"), fmt(r["fp32"][0], 2),
                     f"{o['d50']:+.2f}" if "d50" in o else "", ci(o), f"{k['d50']:+.2f}" if "d50" in k else "",
                     ci(k)])
    return "\n".join([
        f"### {path.stem}\n",
        f"- machine: {_cpu_of({}, path)}",
        f"- date: {_git_date(path)}",
        f"- results file: `benchmarks/results/{path.name}` (RUN:MANIFEST: each model's run folder and split "
        "manifest; the file keeps the models' labels only)\n",
        f"```console\n$ {cmd}\n```\n",
        "ΔmAP50 in points against ONNX FP32 on the test images, with its paired-bootstrap 95 % interval; "
        "calibration seed = the seed of the 20-image draw.\n",
        table(["model label", "what it is"], [[f"`{m}`", INT8_MODELS.get(m, "")] for m in models]),
        table(["model", "recipe", "calibration seed", "test images", "FP32 mAP50", "ORT ΔmAP50", "ORT interval",
               "RKNN ΔmAP50", "RKNN interval"], rows, "llrrrrlrl")])


def _prelabel_file(path: Path, d: dict) -> str:
    confs = " ".join(str(c["conf"]) for c in d.get("by_conf", []))
    cmd = f".venv/bin/python benchmarks/prelabel.py --model RUN --dataset MANIFEST --split test --conf {confs}"
    rows = []
    for c in d.get("by_conf", []):
        n, s = c["counts"], c["share"]
        rows.append([c["conf"], f"{n['ok']} ({100 * s['ok']:.1f} %)", f"{n['move']} ({100 * s['move']:.1f} %)",
                     n["relabel"], f"{n['missed']} ({100 * s['missed']:.1f} %)",
                     f"{c['false']} ({100 * c['false_share_of_predicted']:.1f} %)",
                     f"{c['untouched_images']}/{c['images']}", fmt(c["corrections_per_image"], 2),
                     fmt(c["median_iou_matched"], 3)])
    return "\n".join([
        f"### {path.stem}\n",
        f"- machine: {_cpu_of(d, path)}",
        f"- date: {_git_date(path)}",
        f"- model: `{d.get('model')}` at {d.get('imgsz')}; data: {d.get('dataset')} ({d.get('images')} images)",
        f"- results file: `benchmarks/results/{path.name}`\n",
        f"```console\n$ {cmd}\n```\n",
        "Each labelled image is pre-labelled as if unlabelled and matched to its own boxes (IoU >= 0.5): **ok** = "
        "same class and IoU >= 0.9 (nothing to do), **move** = IoU 0.5-0.9, **relabel** = other class, "
        "**missed**, **false** = a pre-label to delete.\n",
        table(["conf", "ok", "move", "relabel", "missed", "false (of pre-labels)", "untouched images",
               "corrections / image", "median IoU"], rows, "rrrrrrrrr")])


def _quickstart_file(path: Path, d: dict) -> str:
    out = [f"### {path.stem}\n", d.get("note", "") + "\n"]
    for run in d["runs"]:
        out += [f"#### {run['machine']}, {run['precision']}\n",
                f"- date: {run['date']}; commit `{run['commit']}` (fresh clone); pipeline {run['pipeline_s']} s, "
                f"training {run['train_s']} s; exit {run['exit']}, gate {'passed' if run['gate_passed'] else 'failed'}",
                f"- results file: `benchmarks/results/{path.name}`\n",
                f"```console\n$ {run['command']}\n```\n",
                table(["backend", "mAP50", "mAP50-95", "ΔmAP50", "95 % interval", "size MB"],
                      [[b["backend"], fmt(b["mAP50"], 2), fmt(b["mAP50_95"], 2),
                        f"{b['d50']:+.2f}" if b.get("d50") is not None else "–",
                        f"{b['ci'][0]:+.2f} .. {b['ci'][1]:+.2f}" if b.get("ci") else "–", fmt(b["size_mb"], 2)]
                       for b in run["backends"]], "lrrrrr")]
        g = run.get("deploy")
        if g:
            out.append(f"Deployed system (`deploy_eval`, seeds 0-2): found {g['found_pct']} % of frames (goal >= 95), "
                       f"{g['extra_per_true']} extra objects per true one (<= 0.05), {g['id_switches']} ID switches "
                       f"(0), mean range error {g['range_error_pct']} % (<= 5).\n")
    return "\n".join(out)


def _ranging_file(path: Path, d: dict) -> str:
    paper = d["paper"]
    out = [f"### {path.stem}\n", d["note"] + "\n",
           f"The paper: {paper['near_pct']:.2f} % (0.5-5 m), {paper['far_pct']:.2f} % (2-50 m).\n"]
    for run in d["runs"]:
        took = (f"; pipeline {run['pipeline_s']} s" if run.get("pipeline_s") else "") + \
            (f", training {run['train_s']} s" if run.get("train_s") else "")
        ms = run.get("detector_ms") or {}
        out += [f"#### {run['model']}\n",
                f"- machine: {run['machine']}; date: {run['date']}"
                + (f"; commit `{run['commit']}`" if run.get("commit") else "") + took,
                f"- detector time per frame: {ms.get('whole_frame', '?')} ms whole frame, "
                f"{ms.get('refined', '?')} ms with one refined target" if ms else "",
                f"- results file: `benchmarks/results/{path.name}`\n",
                f"```console\n$ {run['command']}\n```\n",
                table(["boxes from", "0.5-5 m (%)", "2-50 m (%)"],
                      [[r["boxes"], fmt(r["near_pct"], 2), fmt(r["far_pct"], 2)] for r in run["rows"]], "lrr")]
    return "\n".join(line for line in out if line != "")


def _own_data_file(path: Path, d: dict) -> str:
    out = [f"### {path.stem}\n", d["note"] + "\n",
           f"- machine: {d['machine']}; date: {d['date']}; commit `{d['commit']}` (fresh clone)",
           f"- results file: `benchmarks/results/{path.name}`\n", f"```console\n$ {d['command']}\n```\n"]
    if d["kind"] == "dsops.benchmark.own_data_recipes":
        out.append(table(["recipe", "command", "imgsz", "epochs", "estimate s", "wall s", "val mAP50", "test mAP50",
                          "test mAP50-95"],
                         [[r["recipe"], code(r["command"]), r["imgsz"], r["epochs"], fmt(r["estimate_s"], 0),
                           r["wall_s"], fmt(r["val_mAP50"]), fmt(r["test"]["mAP50"]), fmt(r["test"]["mAP50_95"])]
                          for r in d["runs"]], "llrrrrrrr"))
        return "\n".join(out)
    out.append(table(["step", "command", "exit", "wall s"],
                     [[s["step"], code(s["command"]), s["exit"], s["wall_s"]] for s in d["steps"]], "llrr"))
    t = d.get("train")
    if t:
        out.append(f"\nTraining: recipe {t['recipe']} ({', '.join(f'{k} {v}' for k, v in t['chosen'].items())}), "
                   f"{t['epochs']} epochs at {t['imgsz']} px, {t['precision']}, {t['optimizer']}; the estimate before "
                   f"epoch 1: {t['planned_epochs']} epochs in {fmt(t['estimate_s'], 0)} s; the command took "
                   f"{t['command_wall_s']} s.\n")
    e = d.get("evaluate")
    if e:
        out.append(f"`dsops eval`: {e['images']} {e['split']} images, mAP50 {fmt(e['mAP50'])}, mAP50-95 "
                   f"{fmt(e['mAP50_95'])}, P {fmt(e['precision'])}, R {fmt(e['recall'])}.\n")
    x = d.get("export")
    if x:
        out.append(f"`dsops export int8` at {x['imgsz']} px on {x['eval_images']} {x['eval_split']} images, gate "
                   f"{'passed' if x['gate_passed'] else 'failed'}:\n")
        out.append(table(["backend", "mAP50", "mAP50-95", "ΔmAP50", "95 % interval", "size MB"],
                         [[b["backend"], fmt(b["mAP50"], 2), fmt(b["mAP50_95"], 2),
                           f"{b['d_mAP50']:+.2f}" if b["d_mAP50"] is not None else "–",
                           f"{b['d_mAP50_ci'][0]:+.2f} .. {b['d_mAP50_ci'][1]:+.2f}" if b["d_mAP50_ci"] else "–",
                           fmt(b["size_mb"], 2)] for b in x["backends"]], "lrrrrr"))
    return "\n".join(out)


BENCHMARKS = {
    # page -> (title, intro, file glob, renderer)
    "quickstart": ("The quickstart", "End-to-end runs of `pipelines/quickstart.yaml` from a fresh clone.",
                   "quickstart-*.json", _quickstart_file),
    "own-data": ("Your own folder", "`benchmarks/own_data.py`: an annotated folder through the four commands of "
                 "[Your own LabelImg folder](../guides/own-data.md), each given nothing but a time budget; and the "
                 "budget recipe against the paper's at the same time.", "own-data-*.json", _own_data_file),
    "train": ("Training speed and accuracy",
              "`benchmarks/train.py`: dsops' trainer (one row per precision and variant) against Ultralytics on the "
              "same DroneNet images and schedule; val mAP of every row scored by dsops' evaluator. Newest first.",
              "train-[!k]*.json", _train_file),
    "train-kernels": ("One training step, by kernel",
                      "`benchmarks/train_kernels.py`: one forward + backward of ADG-YOLO, its convolutions timed from "
                      "oneDNN's own log (and, in the `-ops` file, the other ATen operators by self time).",
                      "train-kernels-*.json", _kernels_file),
    "int8": ("INT8 recipes", "`benchmarks/int8_recipes.py`: each recipe's INT8 loss against FP32, per model and "
             "calibration draw, every export evaluated on the model's whole test split (the `more-test` file: on "
             "1500 more rendered test images besides). `default` is the recipe `dsops export int8` uses; "
             "`all-int8` is ONNX Runtime's own default (every node INT8); the others change one setting "
             "(`benchmarks/int8_recipes.py --help`). Until 2026-12-18 the export's default calibration draw was "
             "random, so `default` rows of files from then are random draws; `default-stratified` is today's "
             "default.", "int8_recipes*.json",
             _int8_file),
    "ranging": ("Monocular ranging", "`benchmarks/ranging.py` (the `range_eval` stage kind, `pipelines/ranging.yaml` "
                "from nothing): distance by similar triangles from the detector's boxes on rendered approaches, "
                "as the paper's Table 9 measures it.", "ranging-*.json", _ranging_file),
    "prelabel": ("Pre-label corrections", "`benchmarks/prelabel.py`: how much correction a model's pre-labels need.",
                 "prelabel-*.json", _prelabel_file),
}


def _int8_recipes() -> str:
    """The recipes' settings, read from benchmarks/int8_recipes.py's RECIPES literal (the script is not imported)."""
    import ast

    tree = ast.parse((ROOT / "benchmarks" / "int8_recipes.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "RECIPES" for t in node.targets):
            recipes = ast.literal_eval(node.value)
            rows = [[f"`{name}`", ", ".join(f"{sec}.{k}: {v}" for sec, d in r.items() for k, v in d.items())
                     or "the export defaults"] for name, r in recipes.items()]
            return "Recipes (settings changed from the export defaults, `benchmarks/int8_recipes.py`):\n\n" + \
                table(["recipe", "settings"], rows)
    return ""


def _date_key(path: Path) -> str:
    try:
        d = json.loads(path.read_text())
    except ValueError:
        return ""
    return d.get("date", "") if isinstance(d, dict) else ""


def benchmark_pages() -> dict[str, str]:
    pages = {}
    index = ["# Benchmarks\n",
             "Every figure here is read from a results file in `benchmarks/results/` when the site is built; the "
             "file keeps the machine, the date and the arguments, and the command above each table reproduces it. "
             "Figures measured on one CPU do not carry to another: each table names its own.\n"]
    for page, (title, intro, pattern, render) in BENCHMARKS.items():
        files = sorted(RESULTS.glob(pattern), key=lambda p: (_date_key(p), p.name), reverse=True)
        if not files:
            continue
        body = [f"# {title}\n", intro + "\n"]
        if page == "int8":
            body.append(_int8_recipes())
        for f in files:
            body.append(render(f, json.loads(f.read_text())))
        pages[f"benchmarks/{page}.md"] = "\n".join(body)
        index.append(f"- [{title}]({page}.md): {len(files)} results file{'s' * (len(files) > 1)}")
    pages["benchmarks/index.md"] = "\n".join(index) + "\n"
    return pages


# --- everything -------------------------------------------------------------------------------------------------
def pages() -> dict[str, str]:
    out = {"reference/cli.md": cli_page(), "reference/config.md": config_page(), "reference/files.md": files_page(),
           "reference/codes.md": codes_page(), "reference/stages.md": stages_page()}
    out.update(benchmark_pages())
    return out


def on_files(files, config):
    """mkdocs hook: add the generated pages and the figures to the site's files (nothing is written to docs/)."""
    from mkdocs.structure.files import File

    for uri, text in pages().items():
        files.append(File.generated(config, uri, content=text))
    for uri, src in FIGURES.items():
        files.append(File.generated(config, uri, abs_src_path=str(ROOT / src)))
    return files


if __name__ == "__main__":
    out_dir = Path(sys.argv[1] if len(sys.argv) > 1 else "build/docs-generated")
    for uri, text in pages().items():
        (out_dir / uri).parent.mkdir(parents=True, exist_ok=True)
        (out_dir / uri).write_text(text)
        print(out_dir / uri)
