"""Toy stage kinds (tests/pipeline/toy_stages) and their params schemas, visible to the runner in these tests."""
from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

HERE = Path(__file__).parent
TOY_PIPELINE = """\
name: toy
workdir: work
stages:
  make:
    kind: toy_make
    params: {n: 3}
  count:
    kind: toy_count
    inputs: {items: make.items}
    params: {scale: 2}
  report:
    kind: toy_report
    inputs: {count: count.count}
    outputs: {report: reports/report.txt}
"""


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


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path
