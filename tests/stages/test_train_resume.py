"""A train stage stopped inside `dsops run` (kill -9, Ctrl+C) resumes from its kept checkpoints on the rerun and ends
with the same weights as a run never stopped; a param changed in between starts it afresh, saying why.

The pipeline is real and tiny: synth (24 frames of 160x120) -> ingest -> split -> train (yolo11n, 96 px, 5
epochs, one thread, fp32, deterministic; the layout pinned, since auto picks it by a timing probe that two fresh
runs need not agree on). `dsops run` runs in a child process, which the test stops once the lock
file says the train stage has checkpointed epoch 2."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from dsops.models.checkpoint import read_checkpoint
from dsops.pipeline import load_pipeline, run_pipeline

pytestmark = pytest.mark.slow

EPOCHS = 5
STOP_AFTER = 2      # epochs checkpointed before the test stops the run
PIPELINE = f"""\
name: tiny
workdir: work
stages:
  synth:
    params: {{num_images: 24, image_size: [160, 120], classes: [drone1], width_px: [30, 80], max_objects: 2, seed: 0}}
  ingest:
    inputs: {{synth: synth.dataset}}
    params:
      name: tiny
      sources: {{synth: {{format: voc, subset: custom, annotations: annotations, images: images}}}}
      class_map: {{classes: [drone1]}}
  split:
    inputs: {{manifest: ingest.manifest}}
    params: {{seed: 0, subsets: {{custom: {{test: 0.2, val: 0.2}}}}}}
  train:
    inputs: {{manifest: split.manifest}}
    params: {{model: yolo11n, imgsz: 96, epochs: {EPOCHS}, batch: 4, nbs: 4, workers: 0, threads: 1, val_interval: 1,
             warmup_epochs: 0.5, close_mosaic: 1, precision: fp32, channels_last: false, deterministic: true, seed: 3,
             plots: false}}
"""


def write_pipeline(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "tiny.yaml"
    path.write_text(PIPELINE)
    return path


def read_lock(pipe: Path) -> dict:
    return json.loads((pipe.parent / "work" / "tiny.lock").read_text())


def run(pipe: Path, **kw):
    return run_pipeline(load_pipeline(pipe), **kw)


def stage(result, name: str = "train"):
    return next(s for s in result.stages if s.name == name)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, float]:
    """The run folder of the pipeline run once, start to end, and its train stage's time."""
    pipe = write_pipeline(tmp_path_factory.mktemp("uninterrupted"))
    result = run(pipe)
    assert result.ok, [s.error for s in result.stages]
    return pipe.parent / "work" / "train" / "run", stage(result).duration_s


def stopped_run(tmp_path: Path, sig: int) -> tuple[Path, int, float]:
    """`dsops run` in a child process, sent ``sig`` once train has checkpointed STOP_AFTER epochs: the pipeline,
    the child's pid and how long its train stage had run."""
    pipe = write_pipeline(tmp_path)
    child = subprocess.Popen([sys.executable, "-m", "dsops", "run", str(pipe), "--no-progress"], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lock, started, deadline = pipe.parent / "work" / "tiny.lock", None, time.time() + 600
    try:
        while time.time() < deadline:
            assert child.poll() is None, "the run ended before the test could stop it"
            attempt = json.loads(lock.read_text()).get("interrupted", {}).get("train") if lock.is_file() else None
            if attempt is not None:
                started = started or time.perf_counter()
                if (attempt["progress"] or {}).get("done", 0) >= STOP_AFTER:
                    child.send_signal(sig)
                    break
            time.sleep(0.02)
        else:
            pytest.fail("train never checkpointed")
        child.wait(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    return pipe, child.pid, time.perf_counter() - started


def assert_same_weights(a_run: Path, b_run: Path) -> None:
    a, b = read_checkpoint(a_run / "last.pt"), read_checkpoint(b_run / "last.pt")
    assert a["epoch"] == b["epoch"] == EPOCHS - 1
    for key in ("train_model", "model"):     # the raw weights and the EMA the deployed model is made from
        for name, t in a[key].items():
            assert torch.equal(t, b[key][name]), f"{key}.{name} differs from the uninterrupted run"
    assert losses(a_run) == losses(b_run)


def losses(run_dir: Path) -> list[list[str]]:
    with open(run_dir / "results.csv", newline="") as f:
        return [[r[k] for k in ("epoch", "train/box", "train/cls", "train/dfl")] for r in csv.DictReader(f)]


def test_kill_9_in_train_then_the_rerun_resumes_to_the_same_weights(tmp_path, uninterrupted, capsys):
    full_run, full_s = uninterrupted
    pipe, pid, killed_s = stopped_run(tmp_path, signal.SIGKILL)
    attempt = read_lock(pipe)["interrupted"]["train"]
    done = attempt["progress"]["done"]
    assert attempt["status"] == "running" and attempt["pid"] == pid and done >= STOP_AFTER
    assert attempt["progress"] == {"done": done, "total": EPOCHS, "unit": "epoch"}
    kept = pipe.parent / "work" / ".staging" / "train" / "new" / "run" / "run"
    assert read_checkpoint(kept / "last.pt")["epoch"] == done - 1

    why = f"interrupted (pid {pid} killed) after {done}/{EPOCHS} epochs: resumes at epoch {done + 1}"
    dry = run(pipe, dry_run=True)
    assert [s.status for s in dry.stages] == ["would-skip"] * 3 + ["would-run"] and stage(dry).reasons[-1] == why

    t0 = time.perf_counter()
    res = run(pipe)
    rerun_s = time.perf_counter() - t0
    assert res.ok and stage(res).reasons == ["never run (no entry in the lock file)", why]
    final = pipe.parent / "work" / "train" / "run"
    assert json.loads((final / "run.json").read_text())["resumed_from_epoch"] == done
    lock = read_lock(pipe)
    assert "interrupted" not in lock and lock["stages"]["train"]["resumed_from"]["done"] == done
    assert not (pipe.parent / "work" / ".staging").exists()
    assert_same_weights(full_run, final)
    with capsys.disabled():
        print(f"\nkill -9 after {done}/{EPOCHS} epochs ({killed_s:.1f} s into train); the rerun resumed at epoch "
              f"{done + 1}: train {stage(res).duration_s:.1f} s (whole rerun {rerun_s:.1f} s) against "
              f"{full_s:.1f} s uninterrupted; weights bitwise equal")


def test_ctrl_c_in_train_keeps_the_checkpoints_and_the_rerun_resumes(tmp_path, uninterrupted):
    pipe, pid, _ = stopped_run(tmp_path, signal.SIGINT)
    attempt = read_lock(pipe)["interrupted"]["train"]
    done = attempt["progress"]["done"]
    assert attempt["status"] == "interrupted" and done >= STOP_AFTER
    assert (pipe.parent / "work" / ".staging" / "train" / "new" / "run" / "run" / "last.pt").is_file()
    assert not (pipe.parent / "work" / ".running").exists()   # Ctrl+C unwinds: the workdir is free again
    res = run(pipe)
    assert stage(res).reasons[-1] == f"interrupted (Ctrl+C) after {done}/{EPOCHS} epochs: resumes at epoch {done + 1}"
    assert_same_weights(uninterrupted[0], pipe.parent / "work" / "train" / "run")


def test_a_param_changed_while_interrupted_starts_train_afresh_and_says_why(tmp_path):
    pipe, _, _ = stopped_run(tmp_path, signal.SIGINT)
    done = read_lock(pipe)["interrupted"]["train"]["progress"]["done"]
    pipe.write_text(PIPELINE.replace(f"epochs: {EPOCHS}", "epochs: 3"))
    res = run(pipe)
    why = f"interrupted (Ctrl+C) after {done}/{EPOCHS} epochs; starts afresh: params changed (epochs: {EPOCHS} -> 3)"
    assert res.ok and stage(res).reasons[-1] == why
    assert why in res.log.read_text()
    final = pipe.parent / "work" / "train" / "run"
    assert json.loads((final / "run.json").read_text())["resumed_from_epoch"] is None
    assert [r[0] for r in losses(final)] == ["0", "1", "2"]
    assert "resumed_from" not in read_lock(pipe)["stages"]["train"]
