"""Recipes: what fills the schedule keys a config leaves unset, and the estimate a run prints before epoch 1."""
from __future__ import annotations

import csv
import json
import re

import pytest

from dsops.core.schema import validate
from dsops.core.types import Box, Sample
from dsops.train import schedule
from dsops.train.config import TrainConfig
from dsops.train.trainer import train

TINY = dict(model="yolo11n", batch=8, workers=0, threads=1, val_interval=1, precision="fp32", deterministic=True,
            seed=3, plots=False)


def _samples(n: int, size: tuple[int, int], box_side: float) -> list[Sample]:
    w, h = size
    return [Sample(image=f"{i}.jpg", sha256=str(i), width=w, height=h,
                   boxes=(Box(0, 10, 10, 10 + box_side, 10 + box_side * 1.5),)) for i in range(n)]


@pytest.mark.parametrize("box_side, expected", [
    (30.0, 320),    # 30 px on a 640 px side: 15 px at 320, already >= 12
    (22.0, 384),    # 11 px at 320, 13.2 px at 384
    (14.0, 576),    # 11.2 px at 512, 12.6 px at 576
])
def test_budget_imgsz_is_the_smallest_size_keeping_small_boxes_detectable(box_side, expected):
    imgsz, rule = schedule.auto_imgsz(_samples(50, (640, 480), box_side) + _samples(1, (640, 480), 1.0))
    assert imgsz == expected and f"{imgsz} px" in rule


def test_budget_imgsz_never_upscales_past_the_images_own_size_or_the_papers():
    # DroneNet-like photos (390 px long side) with tiny boxes: 416 (390 rounded up to the stride), not 640
    assert schedule.auto_imgsz(_samples(20, (390, 280), 3.0))[0] == 416
    assert schedule.auto_imgsz(_samples(20, (1920, 1080), 3.0))[0] == 640
    assert schedule.auto_imgsz([Sample(image="bg.jpg", sha256="0", width=640, height=480)])[0] == 320


def test_budget_spans_scale_with_the_epochs_that_fit_and_the_paper_keeps_its_own():
    assert schedule.budget_schedule(5, 16) == {"nbs": 16, "close_mosaic": 1, "warmup_epochs": 0.5}
    assert schedule.budget_schedule(20, 16) == {"nbs": 16, "close_mosaic": 4, "warmup_epochs": 2.0}
    assert schedule.budget_schedule(500, 8) == {"nbs": 8, "close_mosaic": 10, "warmup_epochs": 3.0}
    assert schedule.resolve_recipe("auto", 600) == "budget" and schedule.resolve_recipe("auto", None) == "paper"
    assert schedule.resolve_recipe("paper", 600) == "paper"
    with pytest.raises(ValueError):
        schedule.resolve_recipe("fast", None)


def test_a_time_budget_run_fills_the_budget_recipe_and_says_what_it_will_take(synth_manifest, tmp_path):
    run = tmp_path / "run"
    cfg = TrainConfig(**TINY, time_budget=6, close_mosaic=1)   # a key given in the config wins over the recipe
    train(cfg, synth_manifest, run, progress=False)
    record = json.loads((run / "run.json").read_text())
    validate(record, "train-run")
    sched = record["schedule"]
    assert sched["recipe"] == "budget" and set(sched["chosen"]) == {"imgsz", "nbs", "warmup_epochs"}
    assert sched["chosen"]["imgsz"]["value"] == record["config"]["imgsz"] == 320  # synth boxes are large
    assert sched["chosen"]["nbs"]["value"] == 8 and record["config"]["close_mosaic"] == 1
    est = sched["estimate"]
    assert est["step_images"] == 8 and est["steps_per_epoch"] == 2 and est["val_images"] == 4 and est["step_s"] > 0
    log = (run / "train.log").read_text()
    assert "recipe budget: imgsz 320 (" in log and "time budget of 6 s" in log  # fits, or one epoch is more
    planned = int(re.search(r"estimate: (\d+) epochs of 2 steps", log).group(1))
    assert planned == schedule.Estimate(est["step_s"], 8, 2, 4, 1).epochs_within(6)
    epochs = record["config"]["epochs"]  # re-fitted after each epoch to the time the epochs really took
    assert f"epoch {epochs}/{epochs}" in log and " eta " in log
    assert len(list(csv.DictReader(open(run / "results.csv")))) == epochs


def test_a_budget_shorter_than_one_epoch_says_so(synth_manifest, tmp_path):
    run = tmp_path / "run"
    train(TrainConfig(**TINY, imgsz=64, time_budget=0.01), synth_manifest, run, progress=False)
    log = (run / "train.log").read_text()
    assert "estimate: 1 epochs of 2 steps" in log and "one epoch is more than the time budget of 0 s" in log
    assert "fits the time budget" not in log and "epoch 1/1 " in log


def test_run_json_states_the_epochs_a_budget_refit_settled_on(synth_manifest, tmp_path, monkeypatch):
    from dsops.train.trainer import Trainer

    def slow_epochs(self, epoch, elapsed):   # as if the epochs took longer than timed: stop after the second
        self.cfg.epochs = max(epoch + 1, 2)

    monkeypatch.setattr(Trainer, "fit_epochs_to_budget", slow_epochs)
    run = tmp_path / "run"
    train(TrainConfig(**TINY, imgsz=64, time_budget=600), synth_manifest, run, progress=False)
    assert json.loads((run / "run.json").read_text())["config"]["epochs"] == 2
    assert len(list(csv.DictReader(open(run / "results.csv")))) == 2


def test_without_a_budget_the_papers_recipe_fills_the_keys(synth_manifest, tmp_path):
    run = tmp_path / "run"
    train(TrainConfig(**TINY, imgsz=64, epochs=1, val_split="none"), synth_manifest, run, progress=False)
    record = json.loads((run / "run.json").read_text())
    assert record["schedule"]["recipe"] == "paper"
    assert {k: v["value"] for k, v in record["schedule"]["chosen"].items()} == {
        "nbs": 64, "close_mosaic": 10, "warmup_epochs": 3.0}
    log = (run / "train.log").read_text()
    assert "--time-budget SECONDS fits the run to a time instead" in log
    assert "warning: no 'none' images: nothing is validated" in log
