"""Toy stage kinds (tests/pipeline/toy_stages) and their params schemas, visible to the runner in these tests."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from .pipeline_toys import HERE, TOY_PIPELINE


@pytest.fixture
def toy_stages(monkeypatch):
    import dsops.core.schema as schema
    import dsops.stages

    monkeypatch.setattr(dsops.stages, "__path__", [*dsops.stages.__path__, str(HERE / "toy_stages")])
    real = schema.load_schema

    def load_schema(name):
        p = HERE / "toy_schemas" / f"{name}.schema.json"
        return json.loads(p.read_text()) if p.is_file() else real(name)

    monkeypatch.setattr(schema, "load_schema", load_schema)


@pytest.fixture
def toy_pipeline(tmp_path, toy_stages) -> Path:
    path = tmp_path / "toy.yaml"
    path.write_text(TOY_PIPELINE)
    return path
