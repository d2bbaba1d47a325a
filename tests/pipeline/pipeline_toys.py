"""What the pipeline tests share: the toy stage kinds' folder and a toy pipeline (make -> count -> report).
A module of its own, not conftest.py: `from conftest import` would find whichever conftest loaded last."""
from __future__ import annotations

from pathlib import Path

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
