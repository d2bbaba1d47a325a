"""The package layers of dsops: a package imports only packages below it, at module level or inside a function.

A lazy import inside a function is still a dependency (it runs); hiding a cycle that way is what this test stops.
The table is the architecture in one place: a new package must be given its layer here.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "dsops"

# low -> high; a package may import packages of strictly lower layers (and itself)
LAYERS = [
    {"core"},
    {"formats", "optics", "similarity"},
    {"ingest", "synth", "models", "augment", "split", "data"},
    {"inference"},        # runs models of every kind; torch only inside TorchBackend
    {"evaluate"},
    {"train"},            # validates through evaluate
    {"export", "deploy"},
    {"prelabel"},         # a model (inference) writing LabelImg files (formats), re-read by ingest
    {"curate"},           # FiftyOne review over manifests, splits, duplicates, prelabel origins
    {"stages"},           # one adapter per stage kind
    {"pipeline"},         # the runner, which finds stage kinds by name
    {"commands"},
    {"cli"},
    {"__main__"},
]
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def _package(path: Path, root: Path) -> str:
    rel = path.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def imports_of(path: Path):
    """(imported dsops package, dotted module, line) for every import in the file, nested ones included."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "dsops" and len(parts) > 1:
                yield parts[1], name, node.lineno


def layer_violations(root: Path = ROOT) -> list[str]:
    out = []
    for path in sorted(root.rglob("*.py")):
        pkg = _package(path, root)
        if pkg == "__init__":
            continue
        for target, module, line in imports_of(path):
            if target != pkg and RANK.get(target, -1) >= RANK.get(pkg, -1):
                out.append(f"{path.relative_to(root.parent)}:{line}: {pkg} imports {module}")
    return out


def test_every_package_has_a_layer():
    packages = {_package(p, ROOT) for p in ROOT.rglob("*.py")} - {"__init__"}
    assert packages - set(RANK) == set(), "add the new package to LAYERS in tests/test_layers.py"


def test_no_package_imports_upward_or_sideways():
    assert layer_violations() == []


def test_the_check_sees_a_lazy_upward_import(tmp_path):
    (tmp_path / "core").mkdir()
    (tmp_path / "core" / "x.py").write_text("def f():\n    from dsops.train.trainer import train\n")
    (tmp_path / "train").mkdir()
    (tmp_path / "train" / "trainer.py").write_text("from dsops.core.x import f\n")
    assert layer_violations(tmp_path) == [f"{tmp_path.name}/core/x.py:2: core imports dsops.train.trainer"]


@pytest.mark.parametrize("module", ["dsops.inference", "dsops.inference.rknn_lite"])
def test_the_board_side_modules_import_without_torch_or_onnxruntime(module):
    """The RK3588S board has numpy, OpenCV and rknn-toolkit-lite2, nothing else of the host's stack."""
    import subprocess
    import sys

    code = (f"import sys; import {module}; "
            "print([k for k in ('torch', 'onnxruntime', 'rknn', 'rknnlite', 'albumentations', 'fiftyone') "
            "if k in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
