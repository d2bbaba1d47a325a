"""A stage's code version comes from the modules it imports (dsops.pipeline.imports), so `dsops run` reruns a
stage when any dsops module it uses changes, even one it reaches only through another module."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import dsops
from dsops.pipeline.imports import import_closure, module_file
from dsops.pipeline.registry import known_kinds, load_kind

PACKAGE = Path(dsops.__file__).parent


def test_the_closure_follows_indirect_lazy_and_by_name_imports():
    synth = import_closure("dsops.stages.synth")
    # the stage imports dsops.synth inside run(); dsops.synth.dataset imports dsops.formats inside functions; the
    # registry imports each format by name (importlib.import_module(f"dsops.formats.{name}"))
    assert {"dsops", "dsops.stages", "dsops.stages.synth", "dsops.synth", "dsops.synth.dataset",
            "dsops.formats", "dsops.formats.voc", "dsops.formats.yolo"} <= set(synth)
    assert "numpy" in synth and "os" not in synth and "__future__" not in synth   # the standard library is not
    assert not any(m.startswith(("dsops.train", "dsops.models", "dsops.commands")) for m in synth)
    assert "dsops.formats.voc" not in import_closure("dsops.stages.augment")


def test_every_stage_code_is_its_import_closure_and_hashes():
    for kind in known_kinds():
        k = load_kind(kind)
        assert k.code == import_closure(k.module.__name__) and k.code[0] == "dsops"
        assert all(module_file(m) is not None for m in k.code if m.startswith("dsops"))


def test_a_module_named_in_code_is_refused(tmp_path, monkeypatch):
    import importlib

    import pytest

    import dsops.stages
    from dsops.core.errors import DsopsError

    (tmp_path / "toy_listed.py").write_text('KIND = "toy_listed"\nINPUTS = ()\nOUTPUTS = ("out",)\n'
                                            'CODE = ("dsops.core",)\ndef run(params, inputs, outputs):\n    pass\n')
    monkeypatch.setattr(dsops.stages, "__path__", [*dsops.stages.__path__, str(tmp_path)])
    monkeypatch.delitem(sys.modules, "dsops.stages.toy_listed", raising=False)
    importlib.invalidate_caches()
    with pytest.raises(DsopsError, match="CODE is no longer read"):
        load_kind("toy_listed")


PIPELINE = """\
workdir: work
stages:
  synth:
    kind: synth
    params: {num_images: 3, image_size: [96, 64], classes: [drone1], width_px: [8, 20], seed: 0}
  ingest:
    kind: ingest
    inputs: {synth: synth.dataset}
    params:
      name: t
      decode: false
      sources: {synth: {format: voc, annotations: annotations, images: images}}
      class_map: {classes: [drone1]}
  augment:
    kind: augment
    params: {transforms: [{name: HorizontalFlip, p: 0.5}]}
"""


def test_editing_a_module_a_stage_uses_indirectly_reruns_that_stage_only(tmp_path):
    """On a copy of the package: the VOC writer (dsops/formats/voc.py) is reached by synth through dsops.synth ->
    dsops.formats, and by ingest through dsops.ingest; augment never imports it."""
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "dsops", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "p.yaml").write_text(PIPELINE)
    env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}

    def python(*args) -> str:
        done = subprocess.run([sys.executable, *args], cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stdout + done.stderr
        return done.stdout

    def dsops_run() -> dict:
        doc = json.loads(python("-m", "dsops", "run", "p.yaml", "--json"))
        return {s["name"]: (s["status"], s.get("reasons", [])) for s in doc["stages"]}

    assert python("-c", "import dsops; print(dsops.__file__)").strip() == str(root / "dsops" / "__init__.py")
    assert {n: s for n, (s, _) in dsops_run().items()} == {"synth": "ran", "ingest": "ran", "augment": "ran"}
    assert {n: s for n, (s, _) in dsops_run().items()} == {"synth": "skipped", "ingest": "skipped",
                                                            "augment": "skipped"}
    voc = root / "dsops" / "formats" / "voc.py"
    voc.write_text(voc.read_text() + textwrap.dedent("""
        def _an_edit():   # any change to the source is a new code version
            return None
        """))
    after = dsops_run()
    assert after["augment"] == ("skipped", ["unchanged"])
    assert after["synth"] == ("ran", ["code changed (dsops.formats.voc)"])
    assert after["ingest"][0] == "ran" and "code changed (dsops.formats.voc)" in after["ingest"][1]
    # the same rule the runner used, asked directly: the stages that import it are the ones that reran
    assert {n for n, (s, _) in after.items() if s == "ran"} == \
        {n for n in after if "dsops.formats.voc" in import_closure(f"dsops.stages.{n}")}
