"""Training runs end to end on synthetic data: every artefact, exact resume after an interruption, DDP on gloo."""
from __future__ import annotations

import csv
import json
import os
import socket
from pathlib import Path

import pytest
import torch

from dsops.cli import main
from dsops.core import progress
from dsops.core.schema import validate
from dsops.models.checkpoint import load_model, read_checkpoint
from dsops.train.config import TrainConfig
from dsops.train.trainer import Trainer, train

TINY = dict(model="yolo11n", imgsz=64, epochs=2, batch=8, nbs=8, workers=0, threads=1, val_interval=1,
            warmup_epochs=0.5, close_mosaic=1, precision="fp32", deterministic=True, seed=3)


def _losses(run: Path) -> list[list[float]]:
    with open(run / "results.csv", newline="") as f:
        return [[float(r[k]) for k in ("train/box", "train/cls", "train/dfl")] for r in csv.DictReader(f)]


def test_two_epoch_run_writes_every_artefact(synth_manifest, tmp_path):
    run = tmp_path / "run"
    summary = train(TrainConfig(**{**TINY, "workers": 1}), synth_manifest, run, progress=False)
    for name in ("run.json", "results.csv", "last.pt", "best.pt", "train.log", "augment.yaml", "train-config.yaml",
                 "results.png", "pr_curve.png", "confusion_matrix.png", "labels.png"):
        assert (run / name).is_file(), name
    record = json.loads((run / "run.json").read_text())
    assert record["manifest"]["sha256"] and record["splits"]["train"]["count"] == 16
    assert record["augment"]["albumentations"]["__version__"] == "2.0.8"
    assert record["execution"]["precision"] == "fp32" and record["seed"] == 3
    assert str(record["versions"]["torch"]).split("+")[0] == torch.__version__.split("+")[0]   # local tag aside
    rows = list(csv.DictReader(open(run / "results.csv")))
    assert [int(r["epoch"]) for r in rows] == [0, 1] and rows[-1]["metrics/mAP50"] != ""
    ckpt = torch.load(run / "last.pt", weights_only=True)  # the safe unpickler reads everything in it
    assert ckpt["epoch"] == 1 and set(ckpt["rng"]) >= {"python", "numpy", "torch", "loader"}
    assert {"optimizer", "scheduler", "ema", "train_model", "model_config"} <= set(ckpt)
    model, meta = load_model(run / "best.pt")
    assert not model.training and meta["names"] == json.loads((run / "run.json").read_text())["classes"]
    assert model(torch.zeros(1, 3, 64, 64)).shape[1] == 4 + len(meta["names"])
    assert summary["final"]["mAP50"] is not None
    validate(record, "train-run")
    for r in rows:
        validate({k: None if v == "" else (int(v) if k == "epoch" else float(v)) for k, v in r.items()},
                 "train-results")

    # `dsops eval RUN`: report JSON + Markdown + predictions.jsonl in the run folder, all schema-valid
    assert main(["eval", str(run), "--split", "test", "--json"]) == 0
    report = json.loads((run / "eval-test.json").read_text())
    validate(report, "eval-report")
    assert report["images"] == 4 and report["split"] == "test" and report["params"] > 0
    assert set(report["per_subset"]) == {"custom"} and "| all |" in (run / "eval-test.md").read_text()
    lines = (run / "predictions.jsonl").read_text().splitlines()
    validate(json.loads(lines[0]), "predictions")
    for line in lines[1:]:
        validate(json.loads(line), "predictions")
    assert len(lines) == 1 + 4


def test_a_run_whose_stderr_is_no_terminal_writes_lines_not_bars(synth_manifest, tmp_path, capfd, monkeypatch):
    # stderr here is a file, as under nohup or in CI: the bar must not redraw itself with carriage returns; the
    # progress comes as whole lines (one a batch with LINE_EVERY_S 0) and the epoch line still reaches the log
    monkeypatch.setattr(progress, "LINE_EVERY_S", 0.0)
    run = tmp_path / "run"
    train(TrainConfig(**{**TINY, "epochs": 1, "plots": False}), synth_manifest, run, progress=True)
    out, err = capfd.readouterr()
    assert "\r" not in out and "\r" not in err
    assert "epoch 1/1: 1/2 batch (50%)" in err and "epoch 1/1: 2/2 batch (100%)" in err
    assert "epoch 1/1  box " in out and "epoch 1/1  box " in (run / "train.log").read_text()


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_to_identical_weights(synth_manifest, tmp_path, monkeypatch):
    cfg = TrainConfig(**{**TINY, "epochs": 3, "batch": 4, "nbs": 8, "plots": False})
    train(cfg, synth_manifest, tmp_path / "full", progress=False)

    # Kill the second run in the middle of its second epoch (batch 2 of 4, between two accumulation steps).
    calls = {"n": 0}
    real = Trainer.optimizer_step

    def dying_step(self):
        calls["n"] += 1
        if calls["n"] == 3:
            raise Interrupt
        real(self)

    monkeypatch.setattr(Trainer, "optimizer_step", dying_step)
    with pytest.raises(Interrupt):
        train(cfg, synth_manifest, tmp_path / "resumed", progress=False)
    monkeypatch.setattr(Trainer, "optimizer_step", real)
    assert read_checkpoint(tmp_path / "resumed" / "last.pt")["epoch"] == 0
    assert not list((tmp_path / "resumed").glob(".*.tmp"))  # atomic writes left no temp files
    torch.manual_seed(12345)  # disturb the global RNGs: resume must restore them itself
    train(cfg, synth_manifest, tmp_path / "resumed", resume=True, progress=False)

    a = read_checkpoint(tmp_path / "full" / "last.pt")
    b = read_checkpoint(tmp_path / "resumed" / "last.pt")
    assert a["epoch"] == b["epoch"] == 2
    for key in ("train_model", "model"):
        for name, t in a[key].items():
            assert torch.equal(t, b[key][name]), f"{key}.{name} differs after resume"
    assert _losses(tmp_path / "full") == _losses(tmp_path / "resumed")

    # resuming a finished run trains nothing and reports the metrics its last epoch validated
    again = train(cfg, synth_manifest, tmp_path / "resumed", resume=True, progress=False)
    assert again["final"]["mAP50"] is not None and again["final"] == {
        k: b["metrics"].get(k) for k in ("mAP50", "mAP50_95", "precision", "recall")}


def test_resume_refuses_a_fresh_folder_and_a_used_one(synth_manifest, tmp_path):
    from dsops.core.errors import UsageError

    with pytest.raises(UsageError, match="nothing to resume"):
        Trainer(TrainConfig(**TINY), synth_manifest, tmp_path / "none", resume=True)
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "last.pt").write_bytes(b"x")
    with pytest.raises(UsageError, match="already holds a run"):
        Trainer(TrainConfig(**TINY), synth_manifest, tmp_path / "used")


def _ddp_worker(rank: int, world: int, port: int, cfg: dict, manifest: str, run: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    train(TrainConfig(**cfg), manifest, run, progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# Same global batch: 2 ranks see exactly the images and augmentations 1 process sees (EpochSampler, per-item
# seeds), every rank normalises the loss by the global target sum, DDP averages gradients, and sync_bn makes
# BatchNorm normalise over the global batch (dsops.train.sync_bn on gloo). Measured: the fp32 per-epoch losses
# differ by at most one unit in the last of the 6 significant digits results.csv keeps (<= 2.8e-6 relative; the
# 1-process losses themselves moved that much between two pytest sessions), so the tolerance is two such units.
# Without sync_bn each rank normalises over 4 images instead of 8: measured 32 % on the few-positive box / DFL
# terms and 5.5 % on the class loss of this 64-pixel toy run, so the check catches a sync that does nothing.
# (bf16 with sync_bn: 6 % / 0.6 %, bf16 rounding amplified over the steps; hence fp32 here.)
DDP_RTOL = 2e-5


def test_ddp_on_gloo_matches_one_process(synth_manifest, tmp_path):
    import torch.multiprocessing as mp

    # NCHW pinned: one process convolves batches of 8, each rank batches of 4, and oneDNN's channels_last kernels
    # (which auto may pick) sum in a batch-dependent order that moves the near-zero first-epoch box loss by ~1e-4
    cfg = {**TINY, "plots": False, "channels_last": False}
    train(TrainConfig(**cfg), synth_manifest, tmp_path / "one", progress=False)
    mp.spawn(_ddp_worker, args=(2, _free_port(), {**cfg, "sync_bn": True}, str(synth_manifest),
                                str(tmp_path / "two")), nprocs=2, join=True)
    one, two = _losses(tmp_path / "one"), _losses(tmp_path / "two")
    assert len(one) == len(two) == 2
    for a, b in zip(one, two):
        for x, y in zip(a, b):
            assert abs(x - y) <= DDP_RTOL * abs(x), (one, two)
    record = json.loads((tmp_path / "two" / "run.json").read_text())
    assert record["execution"]["world_size"] == 2
    # load_model's load_state_dict is strict: raw weights trained as SyncBatchNorm2d keep BatchNorm2d's keys
    for ema in (True, False):
        model, _ = load_model(tmp_path / "two" / "last.pt", ema=ema)
        assert model(torch.zeros(1, 3, 64, 64)).shape[1] == 4 + 4


def test_fine_tuning_starts_from_the_checkpoint_weights(synth_manifest, tmp_path):
    from dsops.core.errors import UsageError

    cfg = {**TINY, "epochs": 1, "plots": False}
    train(TrainConfig(**{**cfg, "epochs": 3}), synth_manifest, tmp_path / "base", progress=False)
    tuned = Trainer(TrainConfig(**{**cfg, "weights": str(tmp_path / "base" / "last.pt")}), synth_manifest,
                    tmp_path / "tuned", progress=False)
    base = read_checkpoint(tmp_path / "base" / "last.pt")["model"]
    for name, t in tuned.model.state_dict().items():  # the EMA weights, not a fresh initialisation
        assert torch.equal(t, base[name]), name
    tuned.fit()
    record = json.loads((tmp_path / "tuned" / "run.json").read_text())
    assert record["weights_from"]["epoch"] == 2
    validate(record, "train-run")
    resumed = Trainer(TrainConfig(**cfg), synth_manifest, tmp_path / "tuned", resume=True, progress=False)
    assert resumed.weights_from == record["weights_from"]  # a resume rewrites run.json and must keep the origin
    with pytest.raises(UsageError, match="same model and class list"):
        Trainer(TrainConfig(**{**cfg, "model": "adg-yolo", "weights": str(tmp_path / "base" / "last.pt")}),
                synth_manifest, tmp_path / "wrong", progress=False)
