"""The modules a stage really uses: the transitive closure of its imports within dsops, read from the source.

A stage's code version is the source of every dsops module it can execute and the installed version of every
other distribution those modules import, so editing any of them reruns the stage (``dvc repro`` hashes what a
stage uses; a hand-kept list goes stale). Imports are read with ``ast``, nothing is imported:

- ``import dsops.a.b`` and ``from dsops.a import b`` (module or name), relative imports, and imports inside
  functions (dsops imports lazily for start-up speed) all count; so do the ``__init__`` of every package on the
  way, which Python runs before the module.
- ``importlib.import_module("dsops.x.y")`` counts; ``import_module(f"dsops.formats.{name}")`` counts every module
  of ``dsops.formats`` (a registry that imports by name).
- Imports under ``if TYPE_CHECKING:`` do not count (they never run).
- A name outside dsops counts by its top-level name (``numpy``, ``cv2``), the standard library excepted.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = "dsops"

# (path, mtime_ns, size) -> the names one file imports; the stat key keeps it right when a file is edited.
_PARSED: dict[tuple[str, int, int], tuple[frozenset[str], frozenset[str], frozenset[str]]] = {}


def module_file(name: str) -> Path | None:
    """The source file of dsops module or package ``name`` (a package: its ``__init__.py``), without importing it.

    Search paths come from an already imported parent package where there is one (so a ``__path__`` extended at
    run time, as the tests do with ``dsops.stages``, is honoured), else from the folder layout."""
    parts = name.split(".")
    if parts[0] != ROOT:
        return None
    top = sys.modules.get(ROOT)
    paths = [Path(p) for p in getattr(top, "__path__", [])] or [Path(__file__).resolve().parents[1]]
    found = None
    for i, part in enumerate(parts[1:], start=1):
        loaded = sys.modules.get(".".join(parts[:i]))
        if i > 1 and loaded is not None and getattr(loaded, "__path__", None) is not None:
            paths = [Path(p) for p in loaded.__path__]
        found = None
        for base in paths:
            if (base / part / "__init__.py").is_file():
                found, paths = base / part / "__init__.py", [base / part]
                break
            if (base / f"{part}.py").is_file():
                found, paths = base / f"{part}.py", []
                break
        if found is None:
            return None
    if found is None:   # "dsops" itself
        found = paths[0] / "__init__.py"
    return found


def _package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def _parse(name: str, path: Path) -> tuple[frozenset[str], frozenset[str], frozenset[str]]:
    """(dotted names imported, packages imported by name wholesale, top-level names outside dsops) of one file."""
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key in _PARSED:
        return _PARSED[key]
    tree = ast.parse(path.read_bytes(), filename=str(path))
    package = _package_of(name, path)
    names: set[str] = set()
    wholesale: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.orelse:
                    visit_one(stmt)
                continue
            visit_one(child)

    def visit_one(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            if base:
                names.add(base)
                names.update(f"{base}.{a.name}" for a in node.names if a.name != "*")
        elif isinstance(node, ast.Call) and _is_import_module(node.func) and node.args:
            arg = node.args[0]
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                names.add(arg.value)
            elif isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
                prefix = str(arg.values[0].value)
                if prefix.endswith("."):
                    wholesale.add(prefix[:-1])
        visit(node)

    visit(tree)
    outside = frozenset(n.split(".")[0] for n in names
                        if n.split(".")[0] != ROOT and n.split(".")[0] not in sys.stdlib_module_names)
    result = (frozenset(n for n in names if n.split(".")[0] == ROOT), frozenset(wholesale), outside)
    _PARSED[key] = result
    return result


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _is_import_module(func: ast.expr) -> bool:
    return (isinstance(func, ast.Attribute) and func.attr == "import_module") or \
        (isinstance(func, ast.Name) and func.id == "import_module")


def _submodules(package: str) -> list[str]:
    path = module_file(package)
    if path is None or path.name != "__init__.py":
        return []
    return sorted(f"{package}.{p.stem}" for p in path.parent.glob("*.py") if p.stem != "__init__") + \
        sorted(f"{package}.{p.parent.name}" for p in path.parent.glob("*/__init__.py"))


def import_closure(module: str) -> tuple[str, ...]:
    """Every dsops module ``module`` can execute (itself, its parents, what they import, transitively), sorted,
    then the sorted top-level names of the other distributions they import."""
    seen: dict[str, Path] = {}
    outside: set[str] = set()
    todo = [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = module_file(name)
        if path is None:        # ``from dsops.x import SomeClass``: a name, not a module
            continue
        seen[name] = path
        parts = name.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))
        inside, wholesale, other = _parse(name, path)
        todo.extend(inside)
        for package in wholesale:
            todo.append(package)
            todo.extend(_submodules(package))
        outside |= other
    return tuple(sorted(seen)) + tuple(sorted(outside))
