"""A wrong pipeline file is refused before anything runs, with file, line, key path and a fix."""
from __future__ import annotations

import pytest

from dsops.core.errors import UsageError
from dsops.pipeline import load_pipeline

from .pipeline_toys import TOY_PIPELINE


def load_error(tmp_path, text) -> UsageError:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(UsageError) as e:
        load_pipeline(path)
    assert e.value.file == str(path)
    assert not (tmp_path / "work").exists()   # nothing ran, nothing was written
    return e.value


@pytest.mark.parametrize("old, new, line, expect", [
    ("kind: toy_count", "kind: toy_cout", 8, ["stages.count.kind: unknown stage kind 'toy_cout'",
                                                "did you mean 'toy_count'?"]),
    ("make.items", "make.itmes", 9, ["stages.count.inputs.items: stage 'make' has no output 'itmes'",
                                     "did you mean 'items'?"]),
    ("make.items", "mkae.items", 9, ["neither an output of a stage nor an existing path",
                                     "did you mean make.items?"]),
    ("params: {scale: 2}", "params: {scael: 2}", 10, ["stages.count.params", "did you mean 'scale'?"]),
    ("params: {n: 3}", "params: {n: -1}", 6, ["stages.make.params.n: -1 is less than the minimum of 0"]),
    ("params: {n: 3}", "params: {}", 6, ["'n' is a required property"]),
    ("inputs: {items: make.items}", "inputs: {itmes: make.items}", 9,
     ["stages.count.inputs.itmes: stage kind 'toy_count' has no input 'itmes'", "did you mean 'items'?"]),
    ("inputs: {items: make.items}", "inputs: {extra: make.items}", 9, ["required input(s) not given: items"]),
    ("outputs: {report: reports/report.txt}", "outputs: {report: count/count.json}", 14,
     ["stages.report.outputs.report: the same path as count.count"]),
    ("outputs: {report: reports/report.txt}", "outputs: {report: make}", 14, ["overlapping paths as make.items"]),
    ("outputs: {report: reports/report.txt}", "outputs: {reprot: r.txt}", 14, ["did you mean 'report'?"]),
    ("workdir: work", "workdri: work", 2, ["'workdri': did you mean 'workdir'?"]),
    ("  count:\n", "  count.x:\n", 7, ["stages"]),
])
def test_bad_pipeline_is_refused_with_where_and_fix(tmp_path, toy_stages, old, new, line, expect):
    assert old in TOY_PIPELINE
    err = load_error(tmp_path, TOY_PIPELINE.replace(old, new))
    text = str(err)
    for part in expect:
        assert part in text
    assert err.line == line


def test_cycle_is_named(tmp_path, toy_stages):
    err = load_error(tmp_path, """\
stages:
  a: {kind: toy_count, inputs: {items: b.count}}
  b: {kind: toy_count, inputs: {items: a.count}}
""")
    assert "stages form a cycle: a -> b -> a" in str(err) and err.line == 2


def test_duplicate_stage_name_is_refused(tmp_path, toy_stages):
    err = load_error(tmp_path, TOY_PIPELINE + "  make:\n    kind: toy_make\n    params: {n: 1}\n")
    assert "stages.make: key given twice (first on line 4)" in str(err) and err.line == 15


def test_missing_input_path_is_refused(tmp_path, toy_stages):
    err = load_error(tmp_path, "stages:\n  c: {kind: toy_count, inputs: {items: data/nowhere}}\n")
    assert "input 'data/nowhere' is neither an output of a stage nor an existing path" in str(err)


def test_kind_defaults_to_the_stage_name(tmp_path, toy_stages):
    path = tmp_path / "p.yaml"
    path.write_text("stages:\n  toy_make: {params: {n: 1}}\n")
    assert load_pipeline(path).stages["toy_make"].kind.kind == "toy_make"


def test_order_follows_dependencies_then_the_file(tmp_path, toy_stages):
    path = tmp_path / "p.yaml"
    path.write_text("""\
stages:
  report: {kind: toy_report, inputs: {count: count.count}}
  other: {kind: toy_make, params: {n: 1}}
  count: {kind: toy_count, inputs: {items: make.items}}
  make: {kind: toy_make, params: {n: 2}}
""")
    p = load_pipeline(path, workdir=tmp_path / "w")
    assert list(p.stages) == ["other", "make", "count", "report"]
    assert p.workdir == tmp_path / "w" and p.lock_path == tmp_path / "w" / "p.lock"
    assert p.stages["count"].outputs["count"] == tmp_path / "w" / "count" / "count.json"


def test_default_workdir_is_work_name_under_the_cwd(tmp_path, toy_stages, monkeypatch):
    path = tmp_path / "pipes" / "demo.yaml"
    path.parent.mkdir()
    path.write_text("stages:\n  m: {kind: toy_make, params: {n: 1}}\n")
    monkeypatch.chdir(tmp_path)
    assert load_pipeline(path).workdir == tmp_path / "work" / "demo"


def test_a_kinds_own_check_runs_at_load_time(tmp_path):
    (tmp_path / "data").mkdir()
    err = load_error(tmp_path, """\
stages:
  ingest:
    inputs: {d: data}
    params: {name: x, sources: {e: {format: voc}}}
""")
    assert "stages.ingest.params: sources names 'e', which is not an input" in str(err) and err.line == 4


def test_an_output_cannot_take_the_runners_own_places(tmp_path, toy_stages):
    err = load_error(tmp_path, "stages:\n  m: {kind: toy_make, params: {n: 1}, outputs: {items: logs/x}}\n")
    assert "overlaps logs, which the runner keeps in the workdir" in str(err)
