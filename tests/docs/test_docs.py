"""Docs that cannot rot: every `dsops ...` line of the README and the docs parses with dsops' own parser, every
repository path they name exists, every picture comes from a file in the repository, and the README's one result
table is the one in its results file. Generated pages (scripts/docs_reference.py) are checked where they are made.
"""
from __future__ import annotations

import contextlib
import glob
import io
import json
import re
import shlex
import sys
from pathlib import Path

import pytest

from dsops.cli import build_parser

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
import docs_reference  # noqa: E402  (scripts/ is not a package)
import docs_screenshots  # noqa: E402

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^(\s*)```([\w-]*)")
PATH_ROOTS = ("dsops", "schemas", "pipelines", "benchmarks", "scripts", "tests", "docs", "data_cards", ".ci")
PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(re.escape(r) for r in PATH_ROOTS) + r")/[\w./*{},-]*)")
PARSER = build_parser()


def rel(p: Path) -> str:
    return str(p.relative_to(ROOT))


def blocks(text: str):
    """(language, first line number, lines) of each fenced code block."""
    lang, start, body = None, 0, []
    for n, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if m and lang is None:
            lang, start, body = m.group(2) or "", n + 1, []
        elif m and lang is not None:
            yield lang, start, body
            lang = None
        elif lang is not None:
            body.append(line)


def prose(text: str) -> str:
    """The text outside fenced code blocks."""
    out, inside = [], False
    for line in text.splitlines():
        if FENCE.match(line):
            inside = not inside
            continue
        if not inside:
            out.append(line)
    return "\n".join(out)


def command_lines(page: Path):
    """(line number, argv after `dsops`) of every dsops command line in a shell code block of the page."""
    for lang, start, body in blocks(page.read_text()):
        if lang not in ("", "console", "bash", "sh", "shell"):
            continue
        joined, first = "", None
        for i, line in enumerate(body):
            s = line.strip()
            if s.startswith("$ "):
                s = s[2:]
            first = start + i if not joined else first
            if s.endswith("\\"):
                joined += s[:-1] + " "
                continue
            joined += s
            line_no, cmd = first, joined
            joined = ""
            argv = dsops_argv(cmd)
            if argv is not None:
                yield line_no, cmd, argv


def dsops_argv(cmd: str) -> list[str] | None:
    """The dsops arguments of one shell line (after `&&` too), or None when it runs no dsops command."""
    for part in re.split(r"\s*(?:&&|\|\||;)\s*", cmd):
        try:
            words = shlex.split(part, comments=True)
        except ValueError:
            return ["<unbalanced quotes>"]
        if not words:
            continue
        if words[0] in ("dsops", ".venv/bin/dsops"):
            return words[1:]
        if "-m" in words and words.index("-m") + 1 < len(words) and words[words.index("-m") + 1] == "dsops":
            return words[words.index("-m") + 2:]
    return None


def parse_error(argv: list[str]) -> str | None:
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            PARSER.parse_args(argv)
    except SystemExit as e:
        if e.code not in (0, None):
            return err.getvalue().strip().splitlines()[-1]
    return None


CASES = [(rel(p), n, cmd, argv) for p in PAGES for n, cmd, argv in command_lines(p)]


def test_pages_have_commands():
    assert len(PAGES) > 10 and len(CASES) > 50, (len(PAGES), len(CASES))


@pytest.mark.parametrize("page,line,cmd,argv", CASES, ids=[f"{c[0]}:{c[1]}" for c in CASES])
def test_command_parses(page, line, cmd, argv):
    error = parse_error(argv)
    assert error is None, f"{page}:{line}: `{cmd}` does not parse: {error}"


def _commands(parser, prefix=()):
    """Every command path the parser knows: ("train",), ("export", "int8"), ..."""
    import argparse

    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield (*prefix, name)
                yield from _commands(sub, (*prefix, name))


def test_inline_commands_exist():
    """`dsops NAME ...` in prose names a real command (and sub-command where the command has them)."""
    known = set(_commands(PARSER))
    with_subs = {c[0] for c in known if len(c) > 1}
    bad = []
    for page in PAGES:
        for span in re.findall(r"`((?:\.venv/bin/)?dsops [^`]+)`", prose(page.read_text())):
            words = span.split()[1:]
            if not words or words[0].startswith("-") or words[0].isupper():     # `dsops COMMAND --help`
                continue
            if (words[0],) not in known:
                bad.append(f"{rel(page)}: `{span}`")
            elif words[0] in with_subs and len(words) > 1 and not words[1].startswith("-") \
                    and (words[0], words[1]) not in known and words[1].isidentifier():
                bad.append(f"{rel(page)}: `{span}`")
    assert not bad, "unknown commands:\n" + "\n".join(bad)


def _expand(path: str) -> list[str]:
    m = re.search(r"\{([^{}]*)\}", path)
    if not m:
        return [path]
    return [x for alt in m.group(1).split(",") for x in _expand(path[:m.start()] + alt + path[m.end():])]


def test_repository_paths_exist():
    """Every repository path a page names (in code, prose or a command) exists; a glob matches something.
    Placeholders (`<kind>`, an upper-case word such as CPU) are outputs to be written, not checked."""
    missing = []
    for page in PAGES:
        text = re.sub(r"\]\([^)]*\)", "]", page.read_text())     # a link target is a page of the site, not a path
        for raw in set(PATH.findall(text)):
            path = raw.rstrip(".,:)")
            if "<" in path or re.search(r"[A-Z]{2,}", path.split("/")[-1]) or path.endswith("/."):
                continue
            for p in _expand(path):
                if not (glob.glob(str(ROOT / p)) if "*" in p else (ROOT / p).exists()):
                    missing.append(f"{rel(page)}: {p}")
    assert not missing, "paths that do not exist:\n" + "\n".join(sorted(missing))


def test_docs_links_resolve():
    """Every relative link of a docs page leads to a page of the site: a file in docs/ or a generated one (mkdocs
    --strict checks the same, and the anchors, at build time; this catches it in the tests)."""
    docs = (ROOT / "docs").resolve()
    generated = set(docs_reference.pages()) | set(docs_reference.FIGURES)
    bad = []
    for page in sorted(docs.rglob("*.md")):
        for target in re.findall(r"\]\(([^)\s]+)\)", prose(page.read_text())):
            path = target.split("#")[0]
            if not path or "://" in path or path.startswith("mailto:"):
                continue
            dest = (page.parent / path).resolve()
            uri = dest.relative_to(docs).as_posix() if dest.is_relative_to(docs) else None
            if not dest.exists() and uri not in generated:
                bad.append(f"{rel(page)}: ({target})")
    assert not bad, "links to no page:\n" + "\n".join(bad)


def test_readme_links_exist():
    text = (ROOT / "README.md").read_text()
    links = [t.split("#")[0] for t in re.findall(r"\]\(([^)]+)\)", text) if "://" not in t]
    assert links and all((ROOT / t).exists() for t in links if t), [t for t in links if t and not (ROOT / t).exists()]


def test_pictures_come_from_files():
    """Every picture a page shows is a figure the hook copies from a file in the repository (data_cards/...), or a
    file in docs/figures/ that scripts/docs_screenshots.py made and names in SHOTS; nothing else sits there."""
    docs = (ROOT / "docs").resolve()
    known = set(docs_reference.FIGURES) | set(docs_screenshots.SHOTS)
    bad = []
    for page in docs.rglob("*.md"):
        for src in re.findall(r"!\[[^\]]*\]\(([^)\s]+)", page.read_text()):
            target = (page.parent / src).resolve()
            uri = target.relative_to(docs).as_posix() if target.is_relative_to(docs) else src
            if uri not in known:
                bad.append(f"{rel(page)}: {src} (neither docs_reference.FIGURES nor docs_screenshots.SHOTS names it)")
            elif uri in docs_screenshots.SHOTS and not target.is_file():
                bad.append(f"{rel(page)}: {src} (run scripts/docs_screenshots.py {docs_screenshots.SHOTS[uri][0]})")
    for uri, src in docs_reference.FIGURES.items():
        if not (ROOT / src).exists():
            bad.append(f"FIGURES[{uri}]: {src} does not exist")
    for f in sorted((docs / "figures").glob("*")) if (docs / "figures").is_dir() else []:
        if f.relative_to(docs).as_posix() not in docs_screenshots.SHOTS:
            bad.append(f"{rel(f)}: no entry in docs_screenshots.SHOTS says what made it")
    assert not bad, "\n".join(bad)


def test_readme_is_short_and_keeps_the_ci_contract():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; move the rest into a guide"
    setup = [line for line in lines if line.startswith("$ ")][:2]
    assert setup[0] == "$ bash scripts/install.sh && .venv/bin/dsops run pipelines/quickstart.yaml"
    assert setup[1] == "$ bash scripts/install.sh --test && .venv/bin/python -m pytest -q"
    ci = (ROOT / ".ci/run").read_text()
    assert "grep -m2 '^\\$ ' README.md" in ci, ".ci/run no longer takes its test command from the README"
    assert re.search(r"^\.venv/bin/mkdocs build --strict$", ci, re.M), ".ci/run does not build the docs strictly"


def test_readme_result_is_its_results_file():
    """The README's result table, its commit and date are one run of benchmarks/results/quickstart-*.json."""
    text = (ROOT / "README.md").read_text()
    runs = [r for f in sorted((ROOT / "benchmarks/results").glob("quickstart-*.json"))
            for r in json.loads(f.read_text())["runs"]]
    run = next((r for r in runs if f"`{r['commit']}`" in text), None)
    assert run, "the README names no commit of a quickstart results file"
    assert run["date"] in text
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in text.splitlines() if line.startswith("| ") and ("ONNX" in line or "RKNN" in line)}
    assert len(rows) == len(run["backends"])
    for b in run["backends"]:
        cells = rows[b["backend"]]
        assert cells[0] == f"{b['mAP50']:.2f}" and cells[1] == f"{b['mAP50_95']:.2f}", b
        if b["d50"] is not None:
            assert cells[2] == f"{b['d50']:+.2f}".replace("-", "−"), b
        assert cells[4] == f"{b['size_mb']:.2f}", b
        if b.get("ci"):
            assert cells[3] == f"{b['ci'][0]:+.2f} .. {b['ci'][1]:+.2f}".replace("-", "−"), b
    d = run["deploy"]
    minutes, seconds = divmod(run["pipeline_s"], 60)
    for figure in (f"{d['found_pct']} % found", f"{d['extra_per_true']:g} extra", f"{d['id_switches']} ID switches",
                   f"range error {d['range_error_pct']} %", f"{minutes} min {seconds} s"):
        assert figure in " ".join(text.split()), f"README.md does not say `{figure}` (the results file's run)"


RESULTS = ROOT / "benchmarks" / "results"
MAP_RANGE = re.compile(r"(\d+(?:\.\d+)?) ?(?:-|to|\.\.) ?(\d+(?:\.\d+)?) mAP50 points?")


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_prose_figures_are_the_results_files():
    """A measured figure the prose quotes is its results file's: the quickstart's time on 2 cores (README, the
    quickstart guide) and the INT8 loss of ONNX Runtime's own recipe (every "A-B mAP50 points" in a page or a
    --help: the all-int8 rows of the fully trained model in benchmarks/results/int8_recipes-amd-epyc.json)."""
    runs = [r for f in sorted(RESULTS.glob("quickstart-*.json")) for r in json.loads(f.read_text())["runs"]]
    bf16 = min(r["pipeline_s"] for r in runs if r["precision"].startswith("bf16"))
    avx2 = min(r["pipeline_s"] for r in runs if "no AVX-512" in r["machine"])
    bad = []
    for page in (ROOT / "README.md", ROOT / "docs/guides/quickstart.md"):
        text = _flat(page.read_text())
        for minutes, where in ((round(bf16 / 60), "where the CPU has bf16"), (round(avx2 / 60), "on an AVX2-only CPU")):
            if f"about {minutes} minutes {where}" not in text:
                bad.append(f"{rel(page)}: not `about {minutes} minutes {where}` (benchmarks/results/quickstart-*.json)")
    int8 = json.loads((RESULTS / "int8_recipes-amd-epyc.json").read_text())
    losses = [-r["backends"]["ort"]["d50"] for r in int8 if r["recipe"] == "all-int8" and r["model"] == "qsA"]
    want = (f"{min(losses):.1f}", f"{max(losses):.1f}")
    texts = {rel(p): p.read_text() for p in PAGES}
    texts.update({f"dsops {' '.join(c)} --help": _parser_of(c).format_help() for c in _commands(PARSER)})
    for where, text in texts.items():
        for m in MAP_RANGE.finditer(_flat(text)):
            if m.groups() != want:
                bad.append(f"{where}: `{m.group(0)}`, where the results file says {want[0]} to {want[1]}")
    assert not bad, "\n".join(bad)


HISTORY = [(re.compile(r"\b20\d\d-\d\d-\d\d\b"), "a date"), (re.compile(r"`[0-9a-f]{7,12}`"), "a commit hash"),
           (re.compile(r"\bissue (note )?#?\d+", re.I), "an issue number")]


def test_guides_hold_no_run_history():
    """Dated runs, commit hashes and issue numbers belong in results files, not in prose a user reads; the README
    may name the one run its result table is (checked above)."""
    bad = []
    for page in PAGES:
        text = page.read_text()
        for pattern, what in HISTORY:
            for m in pattern.finditer(text):
                if page.name == "README.md" and what in ("a date", "a commit hash"):
                    continue
                line = text[:m.start()].count("\n") + 1
                bad.append(f"{rel(page)}:{line}: {what} ({m.group(0)})")
    assert not bad, "\n".join(bad)


def test_generated_pages_build():
    """The hook's pages are made from the code without error, and name every command, code and stage kind."""
    from dsops.core.codes import CODES
    from dsops.pipeline.registry import known_kinds

    pages = docs_reference.pages()
    assert all(f"`{code}`" in pages["reference/codes.md"] for code in CODES)
    assert all(f"`{kind}`" in pages["reference/stages.md"] for kind in known_kinds())
    headings = set(re.findall(r"^#+ `(dsops [^`]+)`$", pages["reference/cli.md"], re.M))
    missing = [" ".join(("dsops", *c)) for c in _commands(PARSER) if " ".join(("dsops", *c)) not in headings]
    assert not missing, f"commands without a reference entry: {missing}"
    assert "**config file only**" in pages["reference/config.md"]
    results = sorted((ROOT / "benchmarks/results").glob("*.json"))
    shown = "\n".join(v for k, v in pages.items() if k.startswith("benchmarks/"))
    assert all(f"benchmarks/results/{f.name}" in shown for f in results), \
        [f.name for f in results if f"benchmarks/results/{f.name}" not in shown]


def test_help_examples_parse():
    """The examples in each command's --help parse too (they are shown on the command reference page)."""
    bad = []
    for path in _commands(PARSER):
        sub = _parser_of(path)
        for s in re.sub(r"\\\n\s*", " ", sub.description or "").splitlines():
            s = s.strip()
            if not s.startswith("dsops ") or "[" in s.split("#")[0] or "|" in s.split("#")[0]:
                continue
            argv = dsops_argv(s)
            error = parse_error(argv)
            if error:
                bad.append(f"dsops {' '.join(path)} --help: `{s}`: {error}")
    assert not bad, "\n".join(bad)


EXPORT_NAME = re.compile(r"\bmodel[-_](?:fp32|int8|rk3588[-_]int8)\.(?:onnx|rknn)\b")


def test_export_file_names_are_the_ones_written():
    """A page or a --help that names an exported model file names it as `dsops export int8` writes it."""
    from dsops.export.int8 import FP32_NAME, ORT_NAME, RKNN_NAME

    written = {FP32_NAME, ORT_NAME, RKNN_NAME}
    texts = {rel(p): p.read_text() for p in PAGES}
    texts.update({f"dsops {' '.join(c)} --help": _parser_of(c).format_help() for c in _commands(PARSER)})
    bad = [f"{where}: {name}" for where, text in texts.items() for name in set(EXPORT_NAME.findall(text))
           if name not in written]
    assert not bad, f"export writes {sorted(written)}, not:\n" + "\n".join(bad)


def _parser_of(path):
    sub = PARSER
    for name in path:
        sub = dict(next(a for a in sub._actions if hasattr(a, "choices") and isinstance(a.choices, dict)
                        and name in a.choices).choices)[name]
    return sub


# A YAML example labelled with the file it is (`# train.yaml` first line, or a ```yaml title="cam.yaml"```
# block) is checked against that file's schema; one with `stages:` against the pipeline schema; and every stage in
# an example has its params checked against its kind's PARAMS_SCHEMA, as `dsops run` checks them when a pipeline
# loads (a `${param}` value is left out: the pipeline fills it in).
EXAMPLE_SCHEMAS = {"train.yaml": "train-config", "split.yaml": "split-config", "dsops-roots.yaml": "roots",
                   "cam.yaml": "camera", "ingest.yaml": "ingest", "classmap.yaml": "class-map"}
YAML_TITLE = re.compile(r'^[ \t]*```yaml[ \t]+title="([^"]+)"', re.M)


def yaml_examples():
    """(page, line, the file the example is or None, the parsed YAML) of every yaml block of every page."""
    import yaml

    for page in PAGES:
        text = page.read_text()
        titles = {text[:m.start()].count("\n") + 2: m.group(1) for m in YAML_TITLE.finditer(text)}
        for lang, start, body in blocks(text):
            if lang != "yaml":
                continue
            label = re.match(r"#\s*([\w.-]+\.yaml)\b", body[0].strip()) if body else None
            yield rel(page), start, label.group(1) if label else titles.get(start), yaml.safe_load("\n".join(body))


YAML_CASES = list(yaml_examples())


def fill(value, doc: dict):
    """A stage param written as exactly "${name}" becomes the pipeline param's default, as `dsops run` fills it."""
    m = re.fullmatch(r"\$\{(\w+)\}", value) if isinstance(value, str) else None
    declared = (doc.get("params") or {}).get(m.group(1)) if m and isinstance(doc.get("params"), dict) else None
    return declared["default"] if isinstance(declared, dict) and "default" in declared else value


@pytest.mark.parametrize("page,line,name,doc", YAML_CASES, ids=[f"{c[0]}:{c[1]}" for c in YAML_CASES])
def test_yaml_examples_match_their_schemas(page, line, name, doc):
    from dsops.core.errors import UsageError
    from dsops.core.schema import validate
    from dsops.pipeline.registry import known_kinds, load_kind

    checked = []
    try:
        if name in EXAMPLE_SCHEMAS:
            validate(doc, EXAMPLE_SCHEMAS[name])
            checked.append(name)
        if isinstance(doc, dict) and "stages" in doc:
            validate(doc, "pipeline")
            checked.append("pipeline")
        stages = doc.get("stages", doc) if isinstance(doc, dict) else {}
        for stage, spec in (stages.items() if isinstance(stages, dict) else []):
            if not isinstance(spec, dict) or not {"kind", "params", "inputs"} & set(spec):
                continue
            kind = spec.get("kind")
            assert kind in known_kinds(), f"{page}:{line}: stage {stage!r} has no known kind ({kind!r})"
            params = {k: fill(v, doc) for k, v in (spec.get("params") or {}).items()}
            params = {k: v for k, v in params.items() if not (isinstance(v, str) and "${" in v)}
            validate(params, load_kind(kind).params_schema, prefix=("stages", stage, "params"))
            checked.append(f"stage {stage}")
    except UsageError as e:
        pytest.fail(f"{page}:{line}: the example does not validate: {e}")
    if not checked:
        pytest.skip(f"{page}:{line}: a fragment neither labelled with a file of EXAMPLE_SCHEMAS nor a stage")


def test_every_pipeline_is_in_the_pipelines_guide():
    """The pipelines guide lists every pipeline the repository ships (an unlisted one is one a user never finds)."""
    guide = (ROOT / "docs/guides/pipelines.md").read_text()
    missing = [p.name for p in sorted((ROOT / "pipelines").glob("*.yaml")) if f"`pipelines/{p.name}`" not in guide]
    assert not missing, f"docs/guides/pipelines.md does not list: {missing}"


def _whole_pipeline(doc) -> bool:
    """An example that is a whole pipeline: `stages:` whose every input is another stage's output or a ${param}."""
    if not isinstance(doc, dict) or not isinstance(doc.get("stages"), dict):
        return False
    names = set(doc["stages"])
    inputs = [v for s in doc["stages"].values() for v in ((s or {}).get("inputs") or {}).values()]
    return all(isinstance(v, str) and (v.startswith("${") or v.split(".")[0] in names) for v in inputs)


PIPELINE_CASES = [c for c in YAML_CASES if _whole_pipeline(c[3])]


@pytest.mark.parametrize("page,line,name,doc", PIPELINE_CASES, ids=[f"{c[0]}:{c[1]}" for c in PIPELINE_CASES])
def test_pipeline_examples_load(page, line, name, doc, tmp_path):
    """A whole pipeline in a page loads as `dsops run --dry-run` loads it (kinds, inputs, params, ${params}), each
    required param set to an empty folder."""
    import subprocess

    import yaml

    (tmp_path / "p.yaml").write_text(yaml.safe_dump(doc))
    (tmp_path / "folder").mkdir()
    required = [k for k, v in (doc.get("params") or {}).items() if not (isinstance(v, dict) and "default" in v)]
    cmd = [sys.executable, "-m", "dsops", "run", "p.yaml", "--dry-run", *(a for k in required for a in
                                                                          ("--set", f"{k}=folder"))]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"{page}:{line}: the example does not load:\n{r.stdout}{r.stderr}"
