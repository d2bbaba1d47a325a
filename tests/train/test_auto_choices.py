"""What `optimizer: auto`, `channels_last: auto` and `cache: auto` choose, that a run records it with the CPU it ran
on, and that the layout probe and the image cache leave the run they serve untouched."""
from __future__ import annotations

import json

import pytest
import torch

from dsops.core import malloc
from dsops.core.cpus import describe_cpu, parse_cpuinfo
from dsops.core.schema import validate
from dsops.models import build_model
from dsops.models.checkpoint import read_checkpoint
from dsops.train import layout
from dsops.train.config import TrainConfig
from dsops.train.optim import AUTO_SGD_ABOVE_STEPS, resolve_optimizer
from dsops.train.trainer import CUDA_WORKERS, Trainer, resolve_cache, resolve_workers, train

TINY = dict(model="yolo11n", imgsz=64, epochs=2, batch=8, nbs=8, workers=0, threads=1, warmup_epochs=0.5,
            close_mosaic=1, precision="fp32", deterministic=True, seed=3)


def test_auto_takes_adamw_for_short_runs_and_the_papers_sgd_for_its_schedule():
    # the paper: 2363 training images, batch 16, nominal batch 64, 500 epochs -> 37 x 500 = 18500 steps
    paper = resolve_optimizer(TrainConfig(), train_images=2363, nc=3)
    assert (paper.name, paper.lr0, paper.momentum, paper.warmup_bias_lr) == ("SGD", 0.01, 0.937, 0.1)
    assert paper.steps == 18500 and paper.steps > AUTO_SGD_ABOVE_STEPS
    # 400 DroneNet images, 10 epochs: 7 steps an epoch
    short = resolve_optimizer(TrainConfig(epochs=10), train_images=400, nc=1)
    assert (short.name, short.lr0, short.momentum, short.warmup_bias_lr, short.steps) == ("AdamW", 0.002, 0.9, 0.0, 70)
    assert resolve_optimizer(TrainConfig(epochs=10), 400, nc=3).lr0 == pytest.approx(0.001429)
    # the threshold itself: 10000 steps is still short
    edge = TrainConfig(epochs=AUTO_SGD_ABOVE_STEPS, batch=16, nbs=16)
    assert resolve_optimizer(edge, 16, 1).name == "AdamW" and resolve_optimizer(edge, 17, 1).name == "SGD"
    # asked for: taken as given, whatever the schedule
    sgd = resolve_optimizer(TrainConfig(optimizer="SGD", epochs=10, lr0=0.02), 400, 1)
    assert (sgd.name, sgd.lr0, sgd.rule) == ("SGD", 0.02, "asked for")


def test_cpuinfo_names_the_model_and_the_isa_that_decides_speed():
    zen3 = ("processor\t: 0\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: AMD EPYC 7B13 64-Core Processor\n"
            "flags\t\t: fpu sse avx avx2 fma\n\n"
            "processor\t: 1\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: AMD EPYC 7B13 64-Core Processor\n"
            "flags\t\t: fpu sse avx avx2 fma\n")
    info = parse_cpuinfo(zen3)
    assert (info["model"], info["family"], info["model_number"], info["isa"]) == (
        "AMD EPYC 7B13 64-Core Processor", 25, 1, ["avx2"])
    assert describe_cpu(info) == (f"AMD EPYC 7B13 64-Core Processor (family 25 model 1, {info['cores']} cores; "
                                  "avx2, no avx512f, no avx512_bf16, no amx_bf16)")
    # a VM may name two generations alike: the numbers and the flags tell them apart
    zen5 = parse_cpuinfo("cpu family : 26\nmodel : 2\nmodel name : AMD EPYC\nflags : avx2 avx512f avx512_bf16\n")
    assert (zen5["family"], zen5["model_number"], zen5["isa"]) == (26, 2, ["avx512_bf16", "avx512f", "avx2"])
    assert describe_cpu(zen5).endswith("avx2, avx512f, avx512_bf16, no amx_bf16)")
    spr = parse_cpuinfo("model name : Intel(R) Xeon(R) Platinum 8481C\nflags : avx2 avx512f avx512_bf16 amx_bf16\n")
    assert spr["isa"] == ["amx_bf16", "avx512_bf16", "avx512f", "avx2"] and spr["family"] is None
    assert "no " not in describe_cpu(spr) and "family" not in describe_cpu(spr)


@pytest.mark.parametrize("isa, expected", [(["avx2"], "fp32"), (["avx512f", "avx2"], "fp32"),
                                           (["avx512_bf16", "avx512f", "avx2"], "bf16"),
                                           (["amx_bf16", "avx512_bf16", "avx512f", "avx2"], "bf16")])
def test_auto_precision_on_the_cpu_is_bf16_where_the_hardware_has_it(monkeypatch, isa, expected):
    from dsops.core import cpus, device

    monkeypatch.setattr(cpus, "cpu_info", lambda: {"model": "test CPU", "isa": isa, "cores": 2})
    assert device.resolve_precision("auto", torch.device("cpu")) == expected
    assert device.resolve_precision("fp32", torch.device("cpu")) == "fp32"          # asked for: taken as given
    assert device.resolve_precision("auto", torch.device("cpu"), recorded="fp32") == "fp32"  # a resume keeps its own


def test_layout_setting_precedence():
    cpu, cuda = torch.device("cpu"), torch.device("cuda")

    def probe():
        return True, {"nchw_s": 2.0, "channels_last_s": 1.0}

    assert layout.resolve_channels_last(False, "fp32", cpu, None, probe) == (False, None)  # pinned
    assert layout.resolve_channels_last(None, "fp32", cpu, False, probe) == (False, None)  # a resume keeps its own
    assert layout.resolve_channels_last(None, "bf16", cpu, None, probe) == (True, None)
    assert layout.resolve_channels_last(None, "fp32", cuda, None, probe) == (False, None)
    assert layout.resolve_channels_last(None, "fp32", cpu, None, probe)[0] is True       # measured


def test_probe_leaves_the_model_and_the_random_streams_alone(tmp_path, monkeypatch):
    monkeypatch.setenv("DSOPS_CACHE_DIR", str(tmp_path))
    torch.manual_seed(0)
    model = build_model("yolo11n", nc=2)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    rng = torch.get_rng_state()
    choice, timings = layout.cached_choice(model, model.config.to_dict(), imgsz=64, batch=4)
    assert torch.equal(rng, torch.get_rng_state())
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # BatchNorm statistics included
    assert all(p.grad is None for p in model.parameters())
    assert timings["nchw_s"] > 0 and timings["channels_last_s"] > 0 and "cached" not in timings
    assert choice == (timings["channels_last_s"] < timings["nchw_s"] * (1 - layout.PROBE_MARGIN))
    # the second ask on this machine reads the answer instead of measuring (a rerun takes the same layout)
    again, cached = layout.cached_choice(model, model.config.to_dict(), imgsz=64, batch=4)
    assert again == choice and cached["cached"] == str(tmp_path / "layout.json")
    table = json.loads((tmp_path / "layout.json").read_text())
    assert len(table) == 1 and "imgsz 64|batch 4" in next(iter(table))
    # another image size is another question
    layout.cached_choice(model, model.config.to_dict(), imgsz=96, batch=4)
    assert len(json.loads((tmp_path / "layout.json").read_text())) == 2


def test_run_records_cpu_layout_and_optimizer_choice(synth_manifest, tmp_path):
    run = tmp_path / "run"
    train(TrainConfig(**TINY), synth_manifest, run, progress=False)
    record = json.loads((run / "run.json").read_text())
    validate(record, "train-run")
    ex = record["execution"]
    assert ex["cpu"]["model"] and ex["cpu"]["cores"] >= 1 and ex["torch_cpu_capability"]
    probe = ex["channels_last_probe"]
    assert probe["imgsz"] == 64 and ex["channels_last"] == (probe["channels_last_s"] < 0.95 * probe["nchw_s"])
    # 16 images / batch 8 x 2 epochs = 4 steps: auto picks AdamW at the 4-class fitted lr
    assert record["optimizer"] == {"name": "AdamW", "lr0": 0.00125, "momentum": 0.9, "warmup_bias_lr": 0.0,
                                   "steps": 4, "rule": f"auto: 4 steps <= {AUTO_SGD_ABOVE_STEPS}"}
    first = (run / "train.log").read_text().splitlines()[0]
    assert f" on {ex['cpu']['model']} (" in first and "AdamW lr0 0.00125 (auto: 4 steps" in first
    assert "layout: channels_last" in (run / "train.log").read_text()
    # on glibc, malloc kept freed memory during the run (what it was left as otherwise, and why)
    kept = malloc.why_not("auto") is None
    assert ex["allocator"]["retain_freed"] is kept
    assert ("malloc keeps freed memory for the next step" if kept else "allocator: malloc left as it is: "
            ) in (run / "train.log").read_text()

    # a resume keeps what auto chose and the layout, even where the config would now choose otherwise
    resumed = Trainer(TrainConfig(**TINY), synth_manifest, run, resume=True, progress=False)
    assert resumed.optim.to_dict() == record["optimizer"] and resumed.channels_last == ex["channels_last"]
    assert isinstance(resumed.optimizer, torch.optim.AdamW)
    assert resumed.optimizer.param_groups[0]["initial_lr"] == 0.00125 and resumed.layout_probe is None


def test_workers_auto_leaves_the_cpu_cores_to_the_network():
    assert resolve_workers(None, torch.device("cpu")) == (
        0, "workers: auto, 0 on the CPU (images are prepared between steps; workers: N overrides)")
    assert resolve_workers(None, torch.device("cuda")) == (CUDA_WORKERS, None)
    assert resolve_workers(3, torch.device("cpu")) == (3, None)


MB, GB = 2 ** 20, 2 ** 30


def test_cache_auto_caches_what_fits_a_quarter_of_the_free_memory():
    on, note = resolve_cache(None, 200 * MB, 1, 1 * GB)
    assert on and note == "cache: auto, on: 200 MB of resized images fit in 25% of the 1.0 GB available"
    off, note = resolve_cache(None, 300 * MB, 1, 1 * GB)
    assert not off and "300 MB of resized images do not fit in 25% of the 1.0 GB" in note and "cache: true" in note
    # two DDP ranks on one node (or unforked workers) each hold a copy
    assert resolve_cache(None, 200 * MB, 2, 1 * GB)[0] is False
    assert "x 2 copies" in resolve_cache(None, 200 * MB, 2, 1 * GB)[1]
    # unknown free memory: auto does not guess
    off, note = resolve_cache(None, 1 * MB, 1, None)
    assert not off and "does not say how much memory is free" in note
    # a pinned choice is kept; caching more than the whole free memory says what it will cost
    assert resolve_cache(False, 1 * MB, 1, 1 * GB) == (False, None)
    assert resolve_cache(True, 300 * MB, 1, 1 * GB) == (True, None)
    on, warning = resolve_cache(True, 2 * GB, 1, 1 * GB)
    assert on and warning.startswith("warning:") and "swapping" in warning


def test_cache_auto_caches_and_trains_exactly_as_without(synth_manifest, tmp_path):
    train(TrainConfig(**{**TINY, "plots": False}), synth_manifest, tmp_path / "auto", progress=False)
    train(TrainConfig(**{**TINY, "plots": False, "cache": False}), synth_manifest, tmp_path / "off", progress=False)
    auto = json.loads((tmp_path / "auto" / "run.json").read_text())["execution"]
    off = json.loads((tmp_path / "off" / "run.json").read_text())["execution"]
    # 16 images at 64 px long side (320x240 -> 64x48): 16 * 64 * 48 * 3 bytes
    assert auto["cache"] is True and auto["cache_mb"] == round(16 * 64 * 48 * 3 / MB, 1)
    assert off["cache"] is False and off["cache_mb"] == 0
    assert "cache: auto, on: 0 MB of resized images fit in 25% of the" in (tmp_path / "auto" / "train.log").read_text()
    assert_same_weights(tmp_path / "auto", tmp_path / "off")


def test_the_allocator_setting_changes_nothing_that_is_learnt(synth_manifest, tmp_path):
    train(TrainConfig(**{**TINY, "plots": False, "allocator": "system"}), synth_manifest, tmp_path / "system",
          progress=False)
    train(TrainConfig(**{**TINY, "plots": False}), synth_manifest, tmp_path / "auto", progress=False)
    system = json.loads((tmp_path / "system" / "run.json").read_text())["execution"]["allocator"]
    assert system == {"retain_freed": False, "reason": "allocator: system (config)"}
    assert_same_weights(tmp_path / "auto", tmp_path / "system")


def assert_same_weights(run_a, run_b):
    a, b = (read_checkpoint(r / "last.pt") for r in (run_a, run_b))
    for key in ("train_model", "model"):
        for name, t in a[key].items():
            assert torch.equal(t, b[key][name]), f"{key}.{name} differs between {run_a.name} and {run_b.name}"
