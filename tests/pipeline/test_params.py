"""Pipeline params: a `params:` section, ${name} in stage params / inputs / outputs, `dsops run --set NAME=VALUE`,
the errors for a wrong name or a missing value, where a path param's value is taken from, and the lock's record
of the values (a changed --set reruns the stages that use it)."""
from __future__ import annotations

import json

import pytest

from dsops.cli import main
from dsops.core.errors import UsageError
from dsops.core.schema import validate
from dsops.pipeline import load_pipeline, run_pipeline

PIPELINE = """\
workdir: work
params:
  n: {default: 3, description: how many items}
  text: {default: x}
  words: {description: a file of words}
stages:
  make:
    kind: toy_make
    params:
      n: ${n}
      text: ${text}-${n}
  count:
    kind: toy_count
    inputs:
      items: make.items
      extra: ${words}
"""


@pytest.fixture
def pipe(tmp_path, toy_stages):
    path = tmp_path / "pipelines" / "p.yaml"
    path.parent.mkdir()
    path.write_text(PIPELINE)
    (tmp_path / "pipelines" / "words.txt").write_text("a b")
    (tmp_path / "here").mkdir()
    (tmp_path / "here" / "words.txt").write_text("a b c d")
    return path


def test_values_keep_their_type_whole_and_become_text_inside_a_string(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent)
    p = load_pipeline(pipe, params={"words": "words.txt", "n": "4"})
    assert p.stages["make"].params == {"n": 4, "text": "x-4"}
    assert p.stages["make"].pipeline_params == {"n": 4, "text": "x"}
    p = load_pipeline(pipe, params={"words": "words.txt"})
    assert p.stages["make"].params == {"n": 3, "text": "x-3"}          # the defaults


def test_a_set_path_is_relative_to_the_current_folder_a_default_to_the_pipeline_file(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent.parent / "here")
    p = load_pipeline(pipe, params={"words": "words.txt"})
    assert p.stages["count"].inputs["extra"].path == pipe.parent.parent / "here" / "words.txt"
    pipe.write_text(PIPELINE.replace("words: {description: a file of words}", "words: {default: words.txt}"))
    assert load_pipeline(pipe).stages["count"].inputs["extra"].path == pipe.parent / "words.txt"


def test_a_changed_set_value_reruns_the_stages_that_use_it_and_the_lock_records_it(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent)
    first = run_pipeline(load_pipeline(pipe, params={"words": "words.txt"}))
    assert [s.status for s in first.stages] == ["ran", "ran"]
    lock = json.loads(first.lock.read_text())
    validate(lock, "lock")
    assert lock["stages"]["count"]["pipeline_params"] == {"words": str(pipe.parent / "words.txt")}
    assert lock["stages"]["make"]["pipeline_params"] == {"n": 3, "text": "x"}
    again = run_pipeline(load_pipeline(pipe, params={"words": "words.txt"}))
    assert [s.status for s in again.stages] == ["skipped", "skipped"]

    res = run_pipeline(load_pipeline(pipe, params={"words": "../here/words.txt"}))
    assert [s.status for s in res.stages] == ["skipped", "ran"]
    old, new = pipe.parent / "words.txt", pipe.parent.parent / "here" / "words.txt"
    assert res.stages[1].reasons == [f'pipeline param words changed ("{old}" -> "{new}")',
                                     f"input extra path changed ({old} -> {new})"]
    assert json.loads((pipe.parent / "work" / "count" / "count.json").read_text()) == {"count": 3 + 4}
    res = run_pipeline(load_pipeline(pipe, params={"words": "words.txt", "n": "5"}))
    assert res.stages[0].reasons == ["pipeline param n changed (3 -> 5)",
                                     'params changed (n: 3 -> 5; text: "x-3" -> "x-5")']


def test_an_unknown_set_name_a_missing_required_param_and_a_bad_value_are_usage_errors(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent)
    with pytest.raises(UsageError, match=r"--set word: the pipeline has no param 'word'") as e:
        load_pipeline(pipe, params={"word": "words.txt"})
    assert "did you mean 'words'?" in e.value.fix
    with pytest.raises(UsageError, match=r"params.words: pipeline param 'words' \(a file of words\) is required") \
            as e:
        load_pipeline(pipe)
    assert e.value.line == 5 and "--set words=VALUE" in e.value.fix
    with pytest.raises(UsageError, match=r"--set n=three: not an integer"):
        load_pipeline(pipe, params={"words": "words.txt", "n": "three"})


def test_a_reference_to_an_undeclared_param_names_its_key_and_line(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent)
    pipe.write_text(PIPELINE.replace("extra: ${words}", "extra: ${word}"))
    with pytest.raises(UsageError, match=r"stages.count.inputs.extra: \$\{word\}: no such pipeline param") as e:
        load_pipeline(pipe, params={"words": "words.txt"})
    assert e.value.line == 16 and "did you mean 'words'?" in e.value.fix


def test_a_literal_and_a_typed_default_checked_against_its_type(pipe, monkeypatch):
    monkeypatch.chdir(pipe.parent)
    pipe.write_text(PIPELINE.replace("text: ${text}-${n}", "text: $${text}"))
    assert load_pipeline(pipe, params={"words": "words.txt"}).stages["make"].params["text"] == "${text}"
    pipe.write_text(PIPELINE.replace("n: {default: 3,", "n: {type: integer, default: three,"))
    with pytest.raises(UsageError, match=r"params.n.default: default 'three' is not of type integer"):
        load_pipeline(pipe, params={"words": "words.txt"})
    pipe.write_text(PIPELINE.replace("n: {default: 3,", "n: {default: 3, kind: int,"))
    with pytest.raises(UsageError, match=r"params.n: Additional properties"):   # the schema checks the section
        load_pipeline(pipe)


def test_dsops_run_set_from_the_command_line(pipe, capsys, monkeypatch):
    monkeypatch.chdir(pipe.parent.parent / "here")
    assert main(["run", str(pipe), "--set", "words=words.txt", "--set", "n=2", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [s["summary"] for s in doc["stages"]][1] == {"count": 2 + 4}
    assert main(["run", str(pipe), "--set", "nn=2"]) == 2
    assert "did you mean 'n'?" in capsys.readouterr().err
    assert main(["run", str(pipe), "--set", "words"]) == 2
    assert "--set words: expected NAME=VALUE" in capsys.readouterr().err


def test_run_help_documents_params_and_set(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = capsys.readouterr().out
    assert "--set NAME=VALUE" in out and "own: ${data}" in out and "relative to the" in out


def test_an_ingest_input_can_be_a_set_folder(tmp_path, capsys, monkeypatch):
    import cv2
    import numpy as np

    data = tmp_path / "mine" / "labelimg"
    data.mkdir(parents=True)
    for i in range(2):
        cv2.imwrite(str(data / f"{i}.jpg"), np.full((24, 32, 3), 40 + 50 * i, np.uint8))
        (data / f"{i}.txt").write_text("0 0.5 0.5 0.2 0.2\n")
    (data / "classes.txt").write_text("drone\n")
    pipe = tmp_path / "pipelines" / "own.yaml"
    pipe.parent.mkdir()
    pipe.write_text("params:\n  data: {description: your LabelImg folder}\nstages:\n  ingest:\n"
                    "    inputs:\n      own: ${data}\n    params: {name: own, sources: {own: {subset: custom}}}\n")
    monkeypatch.chdir(tmp_path / "mine")
    assert main(["run", str(pipe), "--set", "data=labelimg", "--workdir", str(tmp_path / "work"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["stages"][0]["summary"]["images"] == 2, doc
    lock = json.loads((tmp_path / "work" / "own.lock").read_text())
    assert lock["stages"]["ingest"]["pipeline_params"] == {"data": str(data)}
