"""The commands' shared arguments: choices read from the core types, the format registry, the training config and
the exported heads (equal to what the schemas accept), refused with argparse's exit 2; config files under flags."""
from __future__ import annotations

import argparse

import pytest

from dsops import formats
from dsops.cli import build_parser, main
from dsops.commands._common import flags_given, merge_flags
from dsops.commands.train import OVERRIDES
from dsops.core.schema import load_schema
from dsops.core.types import SPLITS, SUBSETS
from dsops.core.types import HEADS
from dsops.train.config import PRECISIONS, TrainConfig

# which constant each option's choices must be, in every command that has the option
SOURCES = {"--split": SPLITS, "--calib-split": SPLITS, "--eval-split": SPLITS, "--subset": SUBSETS,
           "--precision": PRECISIONS, "--head": HEADS}


def _options(parser: argparse.ArgumentParser, path: str = "dsops"):
    """(command path, option string, action) of every option of every (sub-)command."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, f"{path} {name}")
        for opt in action.option_strings:
            yield path, opt, action


def test_every_command_takes_its_choices_from_the_one_source():
    seen = {}
    formats_of = {("dsops ingest", "--format"): ("auto", *formats.NAMES),
                  ("dsops validate", "--format"): ("auto", *formats.NAMES), ("dsops convert", "--to"): formats.WRITERS}
    for path, opt, action in _options(build_parser()):
        if (path, opt) in formats_of:
            assert tuple(action.choices) == formats_of.pop((path, opt))
        if opt in SOURCES:
            assert tuple(action.choices) == SOURCES[opt], f"{path} {opt}"
            seen.setdefault(opt, []).append(path)
    assert set(seen) == set(SOURCES) and not formats_of
    assert {"dsops ingest", "dsops convert", "dsops eval", "dsops validate"} <= set(seen["--split"])
    assert {"dsops train", "dsops eval"} <= set(seen["--precision"])
    assert {"dsops export onnx", "dsops model onnx"} <= set(seen["--head"])


def test_the_constants_are_what_the_schemas_accept():
    sample = load_schema("manifest")["$defs"]["sample"]["properties"]
    assert tuple(v for v in sample["split"]["enum"] if v is not None) == SPLITS
    assert tuple(v for v in sample["subset"]["enum"] if v is not None) == SUBSETS
    assert tuple(load_schema("train-config")["properties"]["precision"]["enum"]) == PRECISIONS
    evaluate = load_schema("stage-evaluate")["properties"]
    assert (tuple(evaluate["precision"]["enum"]), tuple(evaluate["split"]["enum"]),
            tuple(evaluate["subset"]["enum"])) == (PRECISIONS, SPLITS, SUBSETS)
    source = load_schema("stage-ingest")["properties"]["sources"]["additionalProperties"]["properties"]
    assert set(source["format"]["enum"]) == {"auto", *formats.NAMES}


@pytest.mark.parametrize("name", formats.NAMES)
def test_ingest_and_validate_accept_every_registered_format(name):
    for cmd in ("ingest", "validate"):
        args = build_parser().parse_args([cmd, "labels/", "--format", name] + (["-o", "m.jsonl"] if cmd == "ingest"
                                                                                 else []))
        assert args.format == name
        formats.get(name)  # and the registry has a module for it


@pytest.mark.parametrize("name", formats.WRITERS)
def test_convert_accepts_every_format_the_registry_writes(name):
    assert build_parser().parse_args(["convert", "m.jsonl", "--to", name, "out/"]).to == name
    assert callable(formats.get(name).write)


@pytest.mark.parametrize("argv, message", [
    (["convert", "m.jsonl", "--to", "darknet", "out/"], "argument --to: invalid choice: 'darknet'"),
    (["ingest", "labels/", "-o", "m.jsonl", "--format", "pascal"], "argument --format: invalid choice: 'pascal'"),
    (["ingest", "labels/", "-o", "m.jsonl", "--split", "valid"], "argument --split: invalid choice: 'valid'"),
    (["eval", "runs/a", "--subset", "general"], "argument --subset: invalid choice: 'general'"),
    (["train", "m.jsonl", "--out", "r", "--precision", "fp64"], "argument --precision: invalid choice: 'fp64'"),
    (["export", "onnx", "a.pt", "-o", "a.onnx", "--head", "raw"], "argument --head: invalid choice: 'raw'"),
])
def test_a_bad_choice_is_argparse_usage_error(argv, message, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("usage: dsops ")


@pytest.mark.parametrize("flag", ["--ram-cache", "--cache"])
def test_train_ram_cache_and_its_old_spelling_set_cache(flag):
    args = build_parser().parse_args(["train", "m.jsonl", "--out", "r", flag])
    assert args.cache is True
    assert TrainConfig().replace(**flags_given(args, OVERRIDES)).cache is True
    assert build_parser().parse_args(["train", "m.jsonl", "--out", "r"]).cache is None  # not given: the config's
    action = next(a for path, opt, a in _options(build_parser()) if path == "dsops train" and opt == "--ram-cache")
    assert action.option_strings == ["--ram-cache", "--no-ram-cache", "--cache", "--no-cache"]
    assert "--cache is the old spelling" in action.help


@pytest.mark.parametrize("flag", ["--no-ram-cache", "--no-cache"])
def test_train_no_ram_cache_pins_the_cache_off(flag):
    args = build_parser().parse_args(["train", "m.jsonl", "--out", "r", flag])
    assert args.cache is False and TrainConfig().replace(**flags_given(args, OVERRIDES)).cache is False


def test_merge_flags_lays_given_flags_over_a_copy_of_the_config():
    config = {"imgsz": 320, "calib": {"count": 10, "seed": 3}}
    args = argparse.Namespace(imgsz=None, calib_seed=5, ort_silu="int8", bootstrap=None)
    out = merge_flags(config, args, ["imgsz", ("calib.seed", "calib_seed"), ("ort.silu", "ort_silu"),
                                     ("bootstrap_resamples", "bootstrap")])
    assert out == {"imgsz": 320, "calib": {"count": 10, "seed": 5}, "ort": {"silu": "int8"}}
    assert config == {"imgsz": 320, "calib": {"count": 10, "seed": 3}}  # the file's dict is left as read
    assert merge_flags(None, args, ["imgsz"]) == {}
    assert flags_given(args, ["imgsz", "calib_seed", "bootstrap"]) == {"calib_seed": 5}
