"""pipelines/ranging.yaml is the recipe of the ranging benchmark (benchmarks/results/ranging-synth.json): the
commands in the header of pipelines/train/ranging-synth640.yaml (which trained the measured detector) and that
file's settings.

The whole pipeline trains for 88 min or more; these tests check what it will do without running it: its plan, the
train and range_eval params against the recipe, and - shrunk to a few small images - that its data stages write
the same manifest versions as the header's commands."""
from __future__ import annotations

import json
import re
import shlex

import yaml

from .pipeline_toys import HERE
from dsops.cli import main
from dsops.core.manifest import Manifest

ROOT = HERE.parents[1]
PIPELINE = ROOT / "pipelines" / "ranging.yaml"
RECIPE = ROOT / "pipelines" / "train" / "ranging-synth640.yaml"


def stages() -> dict:
    return yaml.safe_load(PIPELINE.read_text())["stages"]


def header() -> tuple[list[list[str]], dict]:
    """The recipe header's commands (argv lists, continuation lines joined) and its inline configs (name -> dict)."""
    text = "\n".join(line[1:] for line in RECIPE.read_text().splitlines() if line.startswith("#"))
    found = re.findall(r"(?m)^\s+((?:dsops |benchmarks/)(?:.*\\\n)*.*)$", text)
    commands = [shlex.split(m.replace("\\\n", " ")) for m in found]
    configs = {}
    for name, body in re.findall(r"(?ms)^\s+# (\w+\.yaml): (.*?)(?=\n\s+(?:dsops |benchmarks/|# \w+\.yaml:)|\n\S|\Z)",
                                 text):
        configs[name] = yaml.safe_load(re.sub(r"(?m)^\s+#", "", body).split("->")[0])
    return commands, configs


def test_the_header_is_parsed():
    commands, configs = header()
    assert [c[:2] for c in commands] == [["dsops", "synth"], ["dsops", "synth"], ["dsops", "ingest"],
                                         ["dsops", "split"], ["dsops", "train"], ["benchmarks/ranging.py", "--model"]]
    assert set(configs) == {"ingest.yaml", "split.yaml"} and len(configs["ingest.yaml"]["sources"]) == 2


def test_train_and_range_eval_are_the_recipe():
    from dsops.deploy.ranging_eval import RangingConfig
    from dsops.train.config import TrainConfig

    st = stages()
    assert list(st) == ["synth_random", "synth_fixed", "ingest", "split", "train", "range_eval"]
    recipe = yaml.safe_load(RECIPE.read_text())
    # the one departure, on purpose: precision auto (bf16 with AMX or AVX512_BF16, as measured; fp32 without)
    assert recipe["precision"] == "bf16" and st["train"]["params"]["precision"] == "auto"
    assert TrainConfig.from_dict({**recipe, "precision": "auto"}) == TrainConfig.from_dict(st["train"]["params"])
    commands, _ = header()
    bench = commands[-1]
    assert bench[bench.index("--calibrate") + 1] == "8" and "--refine" in bench
    assert RangingConfig.from_dict(st["range_eval"]["params"]) == RangingConfig(refine=True, calibrate=8)
    assert st["range_eval"]["inputs"] == {"model": "train.run"}


def test_synth_stages_are_the_header_commands():
    from dsops.cli import build_parser
    from dsops.commands.synth import config_from_args
    from dsops.synth import SynthConfig

    commands, _ = header()
    st = stages()
    for argv, name in zip(commands[:2], ("synth_random", "synth_fixed")):
        cli = config_from_args(build_parser().parse_args(argv[1:]))    # what `dsops synth ...` renders with
        assert cli == SynthConfig.from_dict(st[name]["params"]), name


def shrink(text: str) -> str:
    """The pipeline with 12 images per data set at 320x180 (same focal length and pitch), up to the split."""
    text = text.replace("num_images: 1400", "num_images: 12\n      image_size: [320, 180]")
    text = text.replace("num_images: 1000", "num_images: 12\n      image_size: [320, 180]")
    return text.replace("width_px: [40, 1750]", "width_px: [10, 120]")


def test_data_stages_write_the_manifests_the_header_commands_write(tmp_path, monkeypatch, capsys):
    """Shrunk the same way on both sides: the header's synth / ingest / split commands (ingest.yaml and split.yaml
    as the header writes them) and the pipeline's stages give the same manifest versions."""
    commands, configs = header()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "rng").mkdir(parents=True)
    for name, cfg in configs.items():
        (tmp_path / "runs" / "rng" / name).write_text(yaml.safe_dump(cfg))
    for argv in commands[:4]:
        argv = argv[1:]
        if argv[0] == "synth":
            i = argv.index("-n")
            argv = argv[:i] + ["-n", "12", "--imgsz", "320x180", "--preview", "0"] + argv[i + 2:]
            argv[argv.index("--width-px") + 1] = "10:120"
        assert main(argv + ["--json"]) == 0, argv
    capsys.readouterr()
    by_commands = [Manifest.read(tmp_path / "runs" / "rng" / f) for f in ("rng.jsonl", "rng.split.jsonl")]
    assert len(by_commands[0]) == 24 and {s.source for s in by_commands[0].samples} == {"data-random", "data-fixed"}

    pipe = tmp_path / "pipelines" / "ranging.yaml"
    pipe.parent.mkdir()
    pipe.write_text(shrink(PIPELINE.read_text()))
    code = main(["run", str(pipe), "--workdir", str(tmp_path / "work"), "--until", "split", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0, doc
    assert {s["name"]: s["status"] for s in doc["stages"]} == {
        **dict.fromkeys(["synth_random", "synth_fixed", "ingest", "split"], "ran"),
        **dict.fromkeys(["train", "range_eval"], "excluded")}
    by_pipeline = [Manifest.read(tmp_path / "work" / p) for p in ("ingest/manifest.jsonl", "split/manifest.jsonl")]
    assert [m.version for m in by_pipeline] == [m.version for m in by_commands]
    splits = {s.key: s.split for s in by_pipeline[1].samples}
    assert splits == {s.key: s.split for s in by_commands[1].samples}
    assert set(splits.values()) == {"train", "val", "test"}


def test_the_whole_pipeline_plans(tmp_path, capsys):
    code = main(["run", str(PIPELINE), "--workdir", str(tmp_path / "work"), "--dry-run", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and [s["status"] for s in doc["stages"]] == ["would-run"] * 6
    assert not (tmp_path / "work").exists()
