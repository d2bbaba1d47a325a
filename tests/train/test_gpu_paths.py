"""The CUDA and DDP paths of the trainer, checked on a CPU: device queries are mocked (never the trainer), DDP runs
on gloo with 2 processes. Each test names the issue-17 item it covers."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from datetime import timedelta
from pathlib import Path

import pytest
import torch

from dsops.core import device as DV
from dsops.core.errors import DataError, UsageError
from dsops.data.loader import EpochSampler
from dsops.train import distributed as D
from dsops.train import trainer as T
from dsops.models.checkpoint import read_checkpoint, save_checkpoint
from dsops.train.config import TrainConfig
from dsops.train.trainer import Trainer, train
from tests.train.test_trainer import TINY, _free_port

ROOT = Path(__file__).resolve().parents[2]
CPU = {**TINY, "device": "cpu", "plots": False}


# 1. torch floor ---------------------------------------------------------------------------------------------------
def _floor(spec: str) -> tuple[int, ...]:
    return tuple(int(x) for x in spec.split(">=")[1].split(",")[0].split("."))


def test_the_torch_floor_covers_the_newest_api_dsops_calls():
    """torch.amp.GradScaler("cuda") appeared in 2.3, torch.onnx.export(dynamo=...) in 2.5: a lower floor installs a
    torch on which `dsops train` or `dsops export` crashes."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    floor = _floor(next(d for d in deps if d.replace(" ", "").startswith("torch>=")).replace(" ", ""))
    assert floor >= (2, 5)
    assert tuple(int(x) for x in torch.__version__.split("+")[0].split(".")[:2]) >= floor[:2]


# 3. precision auto -------------------------------------------------------------------------------------------------
def test_precision_auto_picks_fp16_before_ampere_and_asks_the_training_gpu(monkeypatch):
    capability = {0: (8, 0), 1: (7, 5)}  # GPU 0 an A100, GPU 1 a T4
    asked = []

    def get_device_capability(device=None):
        asked.append(torch.device(device).index)
        return capability[torch.device(device).index]

    monkeypatch.setattr(torch.cuda, "get_device_capability", get_device_capability)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: True)  # what a T4 answers (emulated)
    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    assert DV.resolve_precision("auto", torch.device("cuda", 1)) == "fp16"
    assert DV.resolve_precision("auto", torch.device("cuda", 0)) == "bf16"
    assert asked == [1, 0]
    # a resumed run keeps what it trained in where the device can run it; fp16 recorded on a CPU cannot be
    assert DV.resolve_precision("auto", torch.device("cuda", 1), recorded="bf16") == "bf16"
    monkeypatch.setattr(DV, "cpu_has_native_bf16", lambda: False)
    assert DV.resolve_precision("auto", torch.device("cpu"), recorded="fp16") == "fp32"
    assert DV.resolve_precision("fp16", torch.device("cuda", 1), recorded="bf16") == "fp16"  # explicit wins


# 5 + 7. process group: GPU bound first, timeout --------------------------------------------------------------------
@pytest.fixture
def fake_cuda_group(monkeypatch):
    """Records set_device and init_process_group in call order; ``visible`` GPUs."""
    calls = []

    def setup(visible: int, local_rank: int, world: int = 4):
        monkeypatch.setenv("WORLD_SIZE", str(world))
        monkeypatch.setenv("RANK", str(local_rank))
        monkeypatch.setenv("LOCAL_RANK", str(local_rank))
        monkeypatch.setenv("LOCAL_WORLD_SIZE", str(world))
        monkeypatch.setattr(torch.cuda, "device_count", lambda: visible)
        monkeypatch.setattr(torch.cuda, "set_device", lambda d: calls.append(("set_device", torch.device(d))))
        monkeypatch.setattr(torch.distributed, "is_initialized", lambda: False)
        monkeypatch.setattr(torch.distributed, "init_process_group",
                            lambda backend, **kw: calls.append(("init_process_group", backend, kw)))
        return calls

    return setup


def test_each_process_binds_its_gpu_before_the_group_and_sets_the_timeout(fake_cuda_group):
    calls = fake_cuda_group(visible=4, local_rank=3)
    info, device = D.init_distributed(torch.device("cuda"), timeout_s=5400)
    assert device == torch.device("cuda", 3) and (info.rank, info.world, info.local_rank, info.local_world) == (3, 4, 3, 4)
    assert calls == [("set_device", torch.device("cuda", 3)),
                     ("init_process_group", "nccl", {"timeout": timedelta(seconds=5400)})]


def test_a_process_that_sees_one_gpu_uses_cuda_0_whatever_its_rank(fake_cuda_group):
    calls = fake_cuda_group(visible=1, local_rank=3)  # SLURM --gpus-per-task=1
    _, device = D.init_distributed(torch.device("cuda"))
    assert device == torch.device("cuda", 0) and calls[0] == ("set_device", torch.device("cuda", 0))
    assert calls[1][2]["timeout"] == timedelta(seconds=TrainConfig().dist_timeout)


def test_more_processes_than_gpus_fail_with_a_clear_error(fake_cuda_group):
    fake_cuda_group(visible=2, local_rank=3)
    with pytest.raises(UsageError, match="LOCAL_RANK 3 but this process sees 2 GPUs"):
        D.init_distributed(torch.device("cuda"))


def test_gloo_group_gets_the_timeout_too(fake_cuda_group):
    calls = fake_cuda_group(visible=0, local_rank=1, world=2)
    _, device = D.init_distributed(torch.device("cpu"), timeout_s=60)
    assert device == torch.device("cpu") and calls == [("init_process_group", "gloo", {"timeout": timedelta(seconds=60)})]


# 8. sync_bn default and warning --------------------------------------------------------------------------------------
def test_sync_bn_is_on_by_default_below_8_images_per_rank_and_warns_when_turned_off():
    assert T.resolve_sync_bn(None, 2, 8) == (True, None)       # batch 16 on 8 GPUs
    assert T.resolve_sync_bn(None, 8, 2) == (False, None)      # batch 16 on 2 GPUs
    assert T.resolve_sync_bn(True, 16, 2) == (True, None)
    on, warning = T.resolve_sync_bn(False, 4, 4)
    assert not on and "normalises BatchNorm over 4 images" in warning
    assert T.resolve_sync_bn(None, 2, 1) == (False, None)      # one process: nothing to sync


# 11. cudnn.benchmark -----------------------------------------------------------------------------------------------
def test_cudnn_benchmark_is_on_when_not_deterministic_and_auto_is_not_deterministic_on_cuda():
    saved = (torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic,
             torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled())
    try:
        torch.use_deterministic_algorithms(True)  # left on by an earlier deterministic run in this process
        T.seed_everything(0, False, torch.device("cuda"))
        assert torch.backends.cudnn.benchmark and not torch.backends.cudnn.deterministic
        assert not torch.are_deterministic_algorithms_enabled()
        T.seed_everything(0, True, torch.device("cuda"))
        assert not torch.backends.cudnn.benchmark and torch.backends.cudnn.deterministic
    finally:
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = saved[:2]
        torch.use_deterministic_algorithms(saved[2], warn_only=saved[3])
    assert T.resolve_deterministic(None, torch.device("cuda", 0)) is False
    assert T.resolve_deterministic(None, torch.device("cpu")) is True
    assert T.resolve_deterministic(True, torch.device("cuda", 0)) is True


# 12. pin_memory only for CUDA; 13. threads per node ---------------------------------------------------------------
def test_a_cpu_run_on_a_gpu_machine_does_not_pin_memory(synth_manifest, tmp_path, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # a GPU machine
    trainer = Trainer(TrainConfig(**CPU), synth_manifest, tmp_path / "run", progress=False)
    assert trainer.device.type == "cpu" and not trainer.loader.pin_memory


def test_threads_divide_the_cores_by_the_processes_of_this_node(monkeypatch):
    monkeypatch.setattr(T, "usable_cores", lambda: 64)
    assert T.process_threads(None, 8) == 8   # 2 nodes x 8 processes: 8 threads each, not 64 // 16
    assert T.process_threads(None, 128) == 1
    assert T.process_threads(3, 8) == 3


# 6. resume: fewer GPUs, a disabled scaler's empty state, the recorded precision -------------------------------------
def test_resume_restores_cuda_rng_states_onto_fewer_gpus_and_keeps_the_precision(synth_manifest, tmp_path,
                                                                                  monkeypatch):
    monkeypatch.setattr(DV, "cpu_has_native_bf16", lambda: True)
    run = tmp_path / "run"
    train(TrainConfig(**{**CPU, "precision": "auto", "epochs": 2}), synth_manifest, run, progress=False)
    ckpt = read_checkpoint(run / "last.pt")
    assert ckpt["run"]["precision"] == "bf16" and ckpt["scaler"] == {}  # a disabled scaler saves nothing
    two_gpus = [torch.get_rng_state(), torch.get_rng_state().flip(0)]
    ckpt["rng"]["cuda"] = two_gpus  # saved where 2 GPUs were visible
    ckpt["epoch"] = 0               # so the resume has an epoch left
    save_checkpoint(run / "last.pt", {k: v for k, v in ckpt.items() if k not in ("format", "format_version")})

    Trainer(TrainConfig(), synth_manifest, run, resume=True, progress=False)  # none visible: the states are kept

    monkeypatch.setattr(DV, "cpu_has_native_bf16", lambda: False)  # auto alone would now pick fp32
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    restored = []
    monkeypatch.setattr(torch.cuda, "set_rng_state", lambda state, device: restored.append((state, device)))
    resumed = Trainer(TrainConfig(), synth_manifest, run, resume=True, progress=False)
    assert len(restored) == 1 and restored[0][1] == 0 and torch.equal(restored[0][0], two_gpus[0])
    assert resumed.precision == "bf16" and resumed.start_epoch == 1


def test_an_empty_scaler_state_resumes_into_fp16_scaling_afresh():
    scaler = torch.amp.GradScaler("cpu", enabled=True, init_scale=1024.0)  # as an fp16 run's scaler would be
    T.load_scaler_state(scaler, {})  # from a bf16 / fp32 run: GradScaler.load_state_dict would raise on it
    assert scaler.get_scale() == 1024.0
    T.load_scaler_state(scaler, {**scaler.state_dict(), "scale": 8.0})
    assert scaler.get_scale() == 8.0


# 13. small datasets under DDP: a clear error, and no rank without a batch ------------------------------------------
def test_a_split_smaller_than_the_global_batch_fails_clearly_under_ddp(synth_manifest, tmp_path, monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2"), monkeypatch.setenv("RANK", "0"), monkeypatch.setenv("LOCAL_RANK", "0")
    monkeypatch.setattr(torch.distributed, "is_initialized", lambda: False)
    monkeypatch.setattr(torch.distributed, "init_process_group", lambda *a, **k: None)
    with pytest.raises(DataError, match="has 16 images, fewer than the global batch 32 over 2 processes"):
        Trainer(TrainConfig(**{**CPU, "batch": 32}), synth_manifest, tmp_path / "run", progress=False)


def test_every_rank_gets_full_batches_even_from_a_split_smaller_than_the_pad():
    for n in (3, 5, 17):
        lengths = [len(list(EpochSampler(n, shuffle=True, seed=0, batch=8, rank=r, world=2))) for r in range(2)]
        assert lengths[0] == lengths[1] > 0 and lengths[0] % 8 == 0, (n, lengths)


# 9. no host reads in the training step --------------------------------------------------------------------------
def test_the_training_step_reads_nothing_back_per_step(synth_manifest, tmp_path, monkeypatch):
    """Counts every Python-level read of a tensor value during an epoch (.item(), bool(), int(), float(), .tolist(),
    format), except the CPU-side ones of the data path: the sampler's permutation and pad_targets' count on the
    loader's CPU targets (see dsops.train.loss).
    On a GPU each other read would stall the host until the GPU caught up."""
    trainer = Trainer(TrainConfig(**{**CPU, "batch": 2, "nbs": 4}), synth_manifest, tmp_path / "run",
                      progress=False)
    monkeypatch.setattr(T, "CHECK_EVERY", 10 ** 9)
    reads = []

    def counting(name):
        real = getattr(torch.Tensor, name)

        def read(self, *args, **kwargs):
            caller = sys._getframe(1).f_code
            where = caller.co_filename.rsplit("/", 1)[-1]
            cpu_side = where in ("loader.py", "dataloader.py", "sampler.py") or caller.co_name == "pad_targets"
            if not (cpu_side and self.device.type == "cpu"):  # the sampler's permutation, the loss's target count
                reads.append((name, caller.co_filename.rsplit("/", 1)[-1], caller.co_name))
            return real(self, *args, **kwargs)
        return read

    for name in ("item", "__bool__", "__int__", "__float__", "__index__", "tolist", "__format__"):
        monkeypatch.setattr(torch.Tensor, name, counting(name))
    steps = len(trainer.loader)
    trainer.train_one_epoch(0)
    assert steps == 8
    # the epoch's end: the finite check, the mean loss for the log
    assert len(reads) <= 3, reads
    reads.clear()
    monkeypatch.setattr(T, "CHECK_EVERY", 4)
    trainer.train_one_epoch(1)
    assert len(reads) <= 4, reads  # + one finite check half-way (8 steps, every 4th)


# 10. one gradient all-reduce per optimizer step ----------------------------------------------------------------
def _no_sync_worker(rank: int, world: int, port: int, cfg: dict, manifest: str, out: str) -> None:
    from torch.distributed.algorithms.ddp_comm_hooks.default_hooks import allreduce_hook

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank), LOCAL_WORLD_SIZE=str(world))
    torch.set_num_threads(1)
    trainer = Trainer(TrainConfig(**cfg), manifest, Path(out) / "run", progress=False)
    micro = {"n": 0, "steps": []}
    loss_fn = trainer.loss_fn

    def counting_loss(*args, **kwargs):
        micro["n"] += 1
        return loss_fn(*args, **kwargs)

    trainer.loss_fn = counting_loss
    step = trainer.optimizer_step

    def counting_step():
        micro["steps"].append(micro["n"])
        step()

    trainer.optimizer_step = counting_step
    synced = []  # the micro-batch during whose backward each gradient bucket was all-reduced

    def hook(state, bucket):
        synced.append(micro["n"])
        return allreduce_hook(state, bucket)

    trainer.ddp.register_comm_hook(None, hook)
    trainer.train_one_epoch(0)
    Path(out, f"rank{rank}.json").write_text(json.dumps({"synced": synced, "micro": micro["n"],
                                                         "steps": micro["steps"]}))
    D.cleanup(trainer.dist)


def test_gradient_accumulation_all_reduces_once_per_optimizer_step(synth_manifest, tmp_path):
    import torch.multiprocessing as mp

    # global batch 4 (2 per rank), nominal 16: 4 micro-batches per optimizer step, 16 images = 4 micro-batches
    cfg = {**CPU, "batch": 4, "nbs": 16, "sync_bn": False}
    mp.spawn(_no_sync_worker, args=(2, _free_port(), cfg, str(synth_manifest), str(tmp_path)), nprocs=2, join=True)
    for rank in range(2):
        r = json.loads((tmp_path / f"rank{rank}.json").read_text())
        assert r["micro"] == 4 and r["steps"] == [4]
        assert r["synced"] and set(r["synced"]) == set(r["steps"]), r  # buckets all-reduced on the step's backward only


# 2. an empty augment pipeline needs no albumentations --------------------------------------------------------------
def test_an_empty_pipeline_trains_without_albumentations(synth_manifest, tmp_path):
    (tmp_path / "none.yaml").write_text("version: 1\ntransforms: []\n")
    cfg = {**CPU, "epochs": 1, "augment": str(tmp_path / "none.yaml")}
    code = ("import sys; sys.modules['albumentations'] = None\n"  # `import albumentations` now raises ImportError
            "from dsops.train.config import TrainConfig\nfrom dsops.train.trainer import train\n"
            f"train(TrainConfig(**{cfg!r}), {str(synth_manifest)!r}, {str(tmp_path / 'run')!r}, progress=False)\n"
            "assert 'albumentations' not in [m for m in sys.modules if sys.modules[m] is not None]\n")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    assert record["augment"]["albumentations"]["transform"] is None


# the GPU check's time budget (what Ultralytics' `time` does) -------------------------------------------------------
def test_a_time_budget_sets_the_epochs_to_what_fits(synth_manifest, tmp_path, monkeypatch):
    clock = {"t": 1000.0}
    monkeypatch.setattr(T.time, "time", lambda: clock["t"])
    real = Trainer.train_one_epoch

    def ten_second_epoch(self, epoch):
        clock["t"] += 10.0  # each epoch takes 10 s of the (fake) clock
        return real(self, epoch)

    monkeypatch.setattr(Trainer, "train_one_epoch", ten_second_epoch)
    summary = train(TrainConfig(**{**CPU, "epochs": 500, "time_budget": 35, "close_mosaic": 1}), synth_manifest,
                    tmp_path / "run", progress=False)
    assert summary["epochs"] == 3  # 35 s at 10 s an epoch, not 500
    ckpt = read_checkpoint(tmp_path / "run" / "last.pt")
    assert ckpt["epoch"] == 2 and ckpt["train_config"]["epochs"] == 3 and ckpt["elapsed"] == pytest.approx(30)
    assert ckpt["metrics"]["mAP50"] is not None  # the last epoch validated as the last
    log = (tmp_path / "run" / "train.log").read_text()
    assert "time budget 35 s at 10.0 s an epoch: 3 epochs" in log


def test_a_non_finite_loss_raises_by_the_next_check(synth_manifest, tmp_path, monkeypatch):
    trainer = Trainer(TrainConfig(**{**CPU, "batch": 2, "nbs": 2}), synth_manifest, tmp_path / "run", progress=False)
    monkeypatch.setattr(T, "CHECK_EVERY", 3)
    real, calls = trainer.loss_fn, {"n": 0}

    def nan_from_the_second(*args, **kwargs):
        calls["n"] += 1
        loss, parts = real(*args, **kwargs)
        return (loss, parts) if calls["n"] < 2 else (loss * float("nan"), parts * float("nan"))

    trainer.loss_fn = nan_from_the_second
    with pytest.raises(FloatingPointError, match="non-finite by batch 2 of epoch 0"):
        trainer.train_one_epoch(0)
    assert calls["n"] == 3
