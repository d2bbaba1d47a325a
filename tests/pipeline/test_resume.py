"""Resumable stage kinds (RESUMABLE = True) under `dsops run`, on a toy stage that writes one file a step: an
interrupted attempt keeps its staged outputs and its record in the lock, the rerun resumes them when nothing it
depends on changed, and starts afresh, saying why, when something did. tests/stages/test_train_resume.py does the
same with the real train stage, kill -9 included."""
from __future__ import annotations

import json
import os

import pytest

from dsops.core.schema import validate
from dsops.pipeline import load_pipeline, run_pipeline

PIPELINE = "workdir: work\nstages:\n  steps: {kind: toy_steps, params: {n: 4}, inputs: {seed_file: seed.txt}}\n"


@pytest.fixture
def steps_pipeline(tmp_path, toy_stages):
    path = tmp_path / "steps.yaml"
    path.write_text(PIPELINE)
    (tmp_path / "seed.txt").write_text("1")
    return path


def run(path, **kw):
    return run_pipeline(load_pipeline(path), **kw)


def lock(path) -> dict:
    doc = json.loads((path.parent / "work" / "steps.lock").read_text())
    validate(doc, "lock")
    return doc


def interrupt_at(path, monkeypatch, step: int, how: str = "interrupt"):
    monkeypatch.setenv("TOY_STEPS_STOP", f"{step}:{how}")
    if how == "interrupt":
        with pytest.raises(KeyboardInterrupt):
            run(path)
    else:
        assert not run(path).ok
    monkeypatch.delenv("TOY_STEPS_STOP")


def test_ctrl_c_keeps_the_checkpoints_and_the_rerun_resumes_from_them(steps_pipeline, monkeypatch):
    work = steps_pipeline.parent / "work"
    interrupt_at(steps_pipeline, monkeypatch, 2)
    attempt = lock(steps_pipeline)["interrupted"]["steps"]
    assert attempt["status"] == "interrupted" and attempt["progress"] == {"done": 2, "total": 4, "unit": "step"}
    assert "steps" not in lock(steps_pipeline)["stages"]
    kept = work / ".staging" / "steps" / "new" / "steps" / "steps"
    assert sorted(p.name for p in kept.iterdir()) == ["step0.txt", "step1.txt"]
    assert not (work / ".running").exists()

    dry = run(steps_pipeline, dry_run=True)
    assert dry.stages[0].reasons == ["never run (no entry in the lock file)",
                                     "interrupted (Ctrl+C) after 2/4 steps: resumes at step 3"]
    res = run(steps_pipeline)
    assert res.ok and res.stages[0].summary == {"started_at": 2}
    assert res.stages[0].reasons[-1] == "interrupted (Ctrl+C) after 2/4 steps: resumes at step 3"
    doc = lock(steps_pipeline)
    assert "interrupted" not in doc and doc["stages"]["steps"]["resumed_from"] == {"done": 2, "total": 4,
                                                                                    "unit": "step"}
    assert sorted(p.name for p in (work / "steps" / "steps").iterdir()) == [f"step{i}.txt" for i in range(4)]
    assert not (work / ".staging").exists()
    assert run(steps_pipeline).stages[0].status == "skipped"


def test_a_killed_attempt_reads_as_killed_and_resumes(steps_pipeline, monkeypatch):
    # what kill -9 leaves: the record still says running, for a process that no longer exists
    interrupt_at(steps_pipeline, monkeypatch, 3)
    path = steps_pipeline.parent / "work" / "steps.lock"
    doc = json.loads(path.read_text())
    doc["interrupted"]["steps"].update(status="running", pid=999999999)
    path.write_text(json.dumps(doc))
    assert run(steps_pipeline, dry_run=True).stages[0].reasons[-1] == \
        "interrupted (pid 999999999 killed) after 3/4 steps: resumes at step 4"
    live = os.getppid()                  # a dry run beside a run that is still going says so
    path.write_text(json.dumps(doc).replace("999999999", str(live)))
    assert run(steps_pipeline, dry_run=True).stages[0].reasons[-1] == \
        f"running now (pid {live}) after 3/4 steps: resumes at step 4"
    path.write_text(json.dumps(doc))
    res = run(steps_pipeline)
    assert res.stages[0].reasons[-1] == "interrupted (pid 999999999 killed) after 3/4 steps: resumes at step 4"
    assert res.stages[0].summary == {"started_at": 3}


@pytest.mark.parametrize("edit, why", [
    (lambda pipe: pipe.write_text(PIPELINE.replace("n: 4", "n: 5")), "params changed (n: 4 -> 5)"),
    (lambda pipe: (pipe.parent / "seed.txt").write_text("2"), "input seed_file changed"),
])
def test_a_change_while_interrupted_starts_afresh_and_says_why(steps_pipeline, monkeypatch, edit, why):
    interrupt_at(steps_pipeline, monkeypatch, 2)
    edit(steps_pipeline)
    res = run(steps_pipeline)
    assert res.ok and res.stages[0].summary == {"started_at": 0}
    assert res.stages[0].reasons[-1] == f"interrupted (Ctrl+C) after 2/4 steps; starts afresh: {why}"
    assert f"starts afresh: {why}" in res.log.read_text()


def test_force_starts_afresh(steps_pipeline, monkeypatch):
    interrupt_at(steps_pipeline, monkeypatch, 1)
    res = run(steps_pipeline, force=("steps",))
    assert res.stages[0].summary == {"started_at": 0}
    assert res.stages[0].reasons[-1] == "interrupted (Ctrl+C) after 1/4 steps; starts afresh: --force starts afresh"


def test_a_failure_after_a_checkpoint_is_kept_one_before_it_is_not(steps_pipeline, monkeypatch):
    work = steps_pipeline.parent / "work"
    interrupt_at(steps_pipeline, monkeypatch, 0, "fail")
    assert "interrupted" not in lock(steps_pipeline) and not (work / ".staging").exists()
    interrupt_at(steps_pipeline, monkeypatch, 3, "fail")
    assert lock(steps_pipeline)["interrupted"]["steps"]["status"] == "failed"
    res = run(steps_pipeline)
    assert res.stages[0].reasons[-1] == "failed after 3/4 steps: resumes at step 4"


def test_deleted_kept_outputs_start_afresh(steps_pipeline, monkeypatch):
    import shutil

    interrupt_at(steps_pipeline, monkeypatch, 2)
    shutil.rmtree(steps_pipeline.parent / "work" / ".staging")
    res = run(steps_pipeline)
    assert res.stages[0].summary == {"started_at": 0}
    assert "; starts afresh: its kept outputs in " in res.stages[0].reasons[-1]


def test_stopped_after_the_last_checkpoint_finishes(steps_pipeline, monkeypatch):
    interrupt_at(steps_pipeline, monkeypatch, 4)
    res = run(steps_pipeline)
    assert res.stages[0].reasons[-1] == "interrupted (Ctrl+C) after 4/4 steps: finishes after its last step"
    assert res.ok and res.stages[0].summary == {"started_at": 4}


def test_an_unchanged_stage_keeps_an_interrupted_attempt_of_other_params_and_says_so(steps_pipeline, monkeypatch):
    assert run(steps_pipeline).ok
    steps_pipeline.write_text(PIPELINE.replace("n: 4", "n: 5"))
    interrupt_at(steps_pipeline, monkeypatch, 2)
    steps_pipeline.write_text(PIPELINE)                     # changed back: the finished run is current
    res = run(steps_pipeline)
    staging = steps_pipeline.parent / "work" / ".staging" / "steps"
    assert res.stages[0].status == "skipped" and res.stages[0].reasons == [
        "unchanged", f"an interrupted attempt after 2/5 steps with other params, code or inputs stays kept in "
                     f"{staging} (resumed if they come back; --force steps drops it)"]
    assert (staging / "new" / "steps" / "steps" / "step1.txt").is_file()
    steps_pipeline.write_text(PIPELINE.replace("n: 4", "n: 5"))
    assert run(steps_pipeline).stages[0].summary == {"started_at": 2}
