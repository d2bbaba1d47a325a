"""Every stage kind in dsops/stages/ keeps the stage contract (parametrized over the registry, so new stages
are checked for free)."""
from __future__ import annotations

from pathlib import Path

import jsonschema
import pytest
import yaml

from dsops.core.schema import load_schema
from dsops.pipeline.hashing import code_versions
from dsops.pipeline.registry import known_kinds, load_kind


@pytest.mark.parametrize("kind", known_kinds())
def test_stage_module_keeps_the_contract(kind):
    k = load_kind(kind)                  # raises on a broken contract
    assert k.description, f"{kind}: give it a DESCRIPTION or a docstring for `dsops stages`"
    if k.params_schema:
        jsonschema.Draft202012Validator.check_schema(load_schema(k.params_schema))
    versions = code_versions(k.code)
    # rknnlite exists only on the RK3588S board (dsops.inference.rknn_lite imports it there); every other import
    # a stage reaches must be installed here
    missing = {name for name, v in versions.items() if not v or "not installed" in v}
    assert missing <= {"rknnlite"}, versions


def test_core_stage_kinds_exist():
    assert {"synth", "ingest", "validate"} <= set(known_kinds())


PIPELINES = sorted((Path(__file__).parents[2] / "pipelines").glob("*.yaml"))


@pytest.mark.parametrize("path", PIPELINES, ids=[p.stem for p in PIPELINES])
def test_every_shipped_pipeline_loads(path, tmp_path):
    """Schema, kinds, params, references and order of each pipelines/*.yaml, without running anything."""
    from dsops.pipeline import load_pipeline

    if "drone-net" in path.read_text() and not (path.parent / "../../shared/datasets/drone-net").is_dir():
        pytest.skip("DroneNet is not at ../shared/datasets/drone-net")
    # a param without a default (own-data's folder) is what a user passes with --set: give it one
    declared = yaml.safe_load(path.read_text()).get("params") or {}
    given = {name: str(tmp_path / name) for name, d in declared.items() if "default" not in (d or {})}
    for value in given.values():
        Path(value).mkdir()
    pipeline = load_pipeline(path, workdir=tmp_path / "work", params=given)
    assert pipeline.stages and not (tmp_path / "work").exists()
