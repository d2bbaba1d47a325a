"""`dsops run` and `dsops stages` from the command line: exit codes, human and JSON output."""
from __future__ import annotations

import json

from dsops.cli import main
from dsops.core.schema import validate


def test_exit_codes_0_ok_1_stage_failed_2_bad_pipeline(toy_pipeline, capsys):
    assert main(["run", str(toy_pipeline)]) == 0
    out = capsys.readouterr().out
    assert "make    toy_make    ran" in out and "lock: " in out and "log:  " in out

    toy_pipeline.write_text(toy_pipeline.read_text() + "    params: {mode: raise}\n")
    assert main(["run", str(toy_pipeline)]) == 1
    captured = capsys.readouterr()
    assert "report  toy_report  failed" in captured.out
    assert "stage report failed:" in captured.err and "the count is unacceptable" in captured.err

    toy_pipeline.write_text(toy_pipeline.read_text().replace("kind: toy_make", "kind: toy_mkae"))
    assert main(["run", str(toy_pipeline)]) == 2
    err = capsys.readouterr().err
    assert "toy.yaml:5: stages.make.kind: unknown stage kind 'toy_mkae'" in err and "did you mean 'toy_make'" in err


def test_json_output_matches_its_schema(toy_pipeline, capsys):
    assert main(["run", str(toy_pipeline), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    validate(doc, "run")
    assert doc["status"] == "ok" and [s["status"] for s in doc["stages"]] == ["ran"] * 3
    assert doc["stages"][1]["summary"] == {"count": 6} and doc["stages"][1]["duration_s"] >= 0


def test_unknown_force_or_until_stage_is_a_usage_error(toy_pipeline, capsys):
    assert main(["run", str(toy_pipeline), "--force", "cuont"]) == 2
    assert "no stage 'cuont'" in capsys.readouterr().err
    assert main(["run", str(toy_pipeline), "--until", "reprot", "--dry-run"]) == 2
    assert "did you mean 'report'?" in capsys.readouterr().err


def test_stages_lists_every_kind_with_its_contract(toy_stages, capsys):
    assert main(["stages", "--json"]) == 0
    kinds = {k["kind"]: k for k in json.loads(capsys.readouterr().out)["stages"]}
    assert {"synth", "ingest", "validate", "toy_make"} <= set(kinds)
    assert kinds["validate"]["inputs"] == ["manifest"] and kinds["validate"]["outputs"] == {"report": "report.json"}
    assert kinds["ingest"]["extra_inputs"] and kinds["ingest"]["params_schema"] == "schemas/stage-ingest.schema.json"
    assert main(["stages", "ingest"]) == 0
    assert "inputs:  class_map?, ..." in capsys.readouterr().out
    assert main(["stages", "ingset"]) == 2
    assert "did you mean 'ingest'?" in capsys.readouterr().err
