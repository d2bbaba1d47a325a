"""The runner's `dvc repro` semantics on toy stages: skip unchanged, rerun what changed and what follows."""
from __future__ import annotations

import json
import os

import pytest

from dsops.core.schema import validate
from dsops.pipeline import load_pipeline, run_pipeline


def statuses(result) -> dict[str, str]:
    return {s.name: s.status for s in result.stages}


def reasons(result, name) -> list[str]:
    return next(s.reasons for s in result.stages if s.name == name)


def run(path, **kw):
    return run_pipeline(load_pipeline(path), **kw)


def edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def test_second_run_skips_all_and_param_edit_reruns_that_stage_and_those_after(toy_pipeline):
    first = run(toy_pipeline)
    assert statuses(first) == {"make": "ran", "count": "ran", "report": "ran"}
    work = toy_pipeline.parent / "work"
    assert (work / "reports" / "report.txt").read_text() == "count=6\n"
    assert statuses(run(toy_pipeline)) == {"make": "skipped", "count": "skipped", "report": "skipped"}

    edit(toy_pipeline, "params: {scale: 2}", "params: {scale: 3}")
    third = run(toy_pipeline)
    assert statuses(third) == {"make": "skipped", "count": "ran", "report": "ran"}
    assert reasons(third, "count") == ["params changed (scale: 2 -> 3)"]
    assert reasons(third, "report") == ["input count changed"]
    assert (work / "reports" / "report.txt").read_text() == "count=9\n"


def test_dry_run_says_why_and_changes_nothing(toy_pipeline):
    dry = run(toy_pipeline, dry_run=True)
    assert set(statuses(dry).values()) == {"would-run"}
    assert not (toy_pipeline.parent / "work").exists()
    run(toy_pipeline)
    edit(toy_pipeline, "params: {n: 3}", "params: {n: 4, text: y}")
    lock_before = (toy_pipeline.parent / "work" / "toy.lock").read_text()
    dry = run(toy_pipeline, dry_run=True)
    assert statuses(dry) == {"make": "would-run", "count": "would-run", "report": "would-run"}
    assert reasons(dry, "make") == ["params changed (n: 3 -> 4; text: added \"y\")"]
    assert reasons(dry, "count") == ["upstream make would run"]
    assert (toy_pipeline.parent / "work" / "toy.lock").read_text() == lock_before
    assert len(list((toy_pipeline.parent / "work" / "make" / "items").iterdir())) == 3


def test_unchanged_upstream_output_lets_downstream_skip(toy_pipeline):
    run(toy_pipeline)
    forced = run(toy_pipeline, force=("make",))
    # make reran and wrote the same bytes, so count's input hash is unchanged
    assert statuses(forced) == {"make": "ran", "count": "skipped", "report": "skipped"}
    assert reasons(forced, "make") == ["forced (--force)"]


def test_until_runs_the_stage_and_what_it_needs(toy_pipeline):
    res = run(toy_pipeline, until="count")
    assert statuses(res) == {"make": "ran", "count": "ran", "report": "excluded"}
    assert not (toy_pipeline.parent / "work" / "reports").exists()
    assert statuses(run(toy_pipeline)) == {"make": "skipped", "count": "skipped", "report": "ran"}


def test_deleted_or_edited_output_reruns_its_stage(toy_pipeline):
    run(toy_pipeline)
    work = toy_pipeline.parent / "work"
    (work / "reports" / "report.txt").unlink()
    res = run(toy_pipeline)
    assert statuses(res)["report"] == "ran" and reasons(res, "report") == ["output report missing"]
    (work / "make" / "items" / "item0.txt").write_text("tampered")
    res = run(toy_pipeline)
    assert reasons(res, "make") == ["output items changed since it was written"]
    assert (work / "make" / "items" / "item0.txt").read_text() == "x"


@pytest.mark.parametrize("mode, message", [
    ("raise", "the count is unacceptable"),
    ("partial", "returned without writing output(s) report"),
    ("bug", "ZeroDivisionError: division by zero in toy_report"),
])
def test_failing_stage_stops_keeps_earlier_outputs_and_leaves_no_partial_output(toy_pipeline, mode, message):
    work = toy_pipeline.parent / "work"
    run(toy_pipeline)
    lock = json.loads((work / "toy.lock").read_text())
    edit(toy_pipeline, "params: {scale: 2}", "params: {scale: 5}")
    edit(toy_pipeline, "outputs: {report: reports/report.txt}",
         f"outputs: {{report: reports/report.txt}}\n    params: {{mode: {mode}}}")
    res = run(toy_pipeline)
    assert statuses(res) == {"make": "skipped", "count": "ran", "report": "failed"}
    assert not res.ok and res.status == "failed"
    assert message in res.stages[-1].error
    assert (work / "reports" / "report.txt").read_text() == "count=6\n"   # the old output, not "half a rep"
    assert not (work / ".staging").exists()
    after = json.loads((work / "toy.lock").read_text())
    assert after["stages"]["report"] == lock["stages"]["report"]           # failed: old record kept
    assert after["stages"]["count"]["params"] == {"scale": 5}               # succeeded before it: recorded
    log = res.log.read_text()
    assert "report: failed" in log


def test_code_change_reruns_the_stage(tmp_path, toy_stages, monkeypatch):
    import importlib

    import dsops.stages

    kinds = tmp_path / "kinds"
    kinds.mkdir()
    src = kinds / "toy_edit.py"
    src.write_text('KIND = "toy_edit"\nINPUTS = ()\nOUTPUTS = ("out",)\nPARAMS_SCHEMA = None\n'
                   'def run(params, inputs, outputs):\n    outputs["out"].write_text("1")\n')
    monkeypatch.setattr(dsops.stages, "__path__", [*dsops.stages.__path__, str(kinds)])
    monkeypatch.delitem(__import__("sys").modules, "dsops.stages.toy_edit", raising=False)
    importlib.invalidate_caches()
    pipe = tmp_path / "p.yaml"
    pipe.write_text("workdir: w\nstages:\n  e: {kind: toy_edit}\n")
    assert statuses(run(pipe)) == {"e": "ran"}
    assert statuses(run(pipe)) == {"e": "skipped"}
    src.write_text(src.read_text() + "# a change\n")
    res = run(pipe)
    assert statuses(res) == {"e": "ran"} and reasons(res, "e") == ["code changed (dsops.stages.toy_edit)"]


def test_external_input_file_change_reruns(tmp_path, toy_stages):
    (tmp_path / "words.txt").write_text("a b")
    pipe = tmp_path / "p.yaml"
    pipe.write_text("workdir: w\nstages:\n  make: {kind: toy_make, params: {n: 1}}\n"
                    "  count: {kind: toy_count, inputs: {items: make.items, extra: words.txt}}\n")
    assert statuses(run(pipe))["count"] == "ran"
    assert json.loads((tmp_path / "w" / "count" / "count.json").read_text()) == {"count": 3}
    (tmp_path / "words.txt").write_text("a b c")
    res = run(pipe)
    assert statuses(res) == {"make": "skipped", "count": "ran"} and reasons(res, "count") == ["input extra changed"]


def test_lock_file_matches_its_schema_and_records_every_stage(toy_pipeline):
    res = run(toy_pipeline)
    lock = json.loads(res.lock.read_text())
    validate(lock, "lock")
    entry = lock["stages"]["count"]
    assert entry["inputs"]["items"]["path"] == "make/items" and entry["inputs"]["items"]["type"] == "dir"
    assert entry["outputs"]["count"]["path"] == "count/count.json"
    # the code version covers what the stage imports, found by dsops.pipeline.imports, and nothing it does not
    assert {"dsops", "dsops.stages", "dsops.stages.toy_count", "dsops.core", "dsops.core.io"} <= \
        set(entry["code"]["modules"])
    assert not any(m.startswith(("dsops.formats", "dsops.train")) for m in entry["code"]["modules"])
    assert entry["summary"] == {"count": 6}
    # the stage saw its final location through the context, though it wrote to staging
    assert lock["stages"]["make"]["summary"]["final"] == str(toy_pipeline.parent / "work" / "make" / "items")
    validate(res.to_dict(), "run")


def test_a_second_run_on_the_same_workdir_is_refused(toy_pipeline):
    from dsops.core.errors import UsageError

    work = toy_pipeline.parent / "work"
    work.mkdir()
    (work / ".running").write_text(str(os.getppid()))            # a live process holds the workdir
    with pytest.raises(UsageError, match=r"another dsops run \(pid \d+\) is using this workdir"):
        run(toy_pipeline)
    (work / ".running").write_text("999999999")                  # a dead one: its marker is stale
    assert run(toy_pipeline).ok and not (work / ".running").exists()


def test_ctrl_c_in_a_stage_leaves_no_partial_output_and_frees_the_workdir(toy_pipeline):
    run(toy_pipeline)
    work = toy_pipeline.parent / "work"
    edit(toy_pipeline, "outputs: {report: reports/report.txt}",
         "outputs: {report: reports/report.txt}\n    params: {mode: interrupt}")
    with pytest.raises(KeyboardInterrupt):
        run(toy_pipeline)
    assert (work / "reports" / "report.txt").read_text() == "count=6\n"
    assert not (work / ".staging").exists() and not (work / ".running").exists()
