"""The isolated environment RKNN Toolkit 2 runs in, and how to find its interpreter.

The toolkit cannot share dsops' environment: it pins numpy <= 1.26, onnx <= 1.18 and (on paper) torch <= 2.4. So
dsops keeps a separate venv (``dsops rknn setup``; default: ``dsops-rknn-env`` inside the environment dsops is
installed in, so every working folder finds it; outside a virtual environment ``$XDG_DATA_HOME/dsops/rknn-env``,
else ``~/.local/share/dsops/rknn-env``; ``$DSOPS_RKNN_ENV`` overrides both) and talks to it only through a subprocess, a job file and a result file (rknn_convert.py).
A user may instead point at any interpreter that already has rknn-toolkit2 (``--rknn-python``).

Setup is the one place dsops installs packages, and only when a user or CI asks for it.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from dsops.core.errors import DataError, UsageError
from dsops.core.io import atomic_write_json

ENV_VAR = "DSOPS_RKNN_ENV"
MARKER = "dsops-rknn-env.json"
# 2.5.0 and 2.3.2 both build the rknn-head ADG-YOLO and YOLO11n graphs here and give the same simulator outputs
# (cosine, mAP) on a trained model; Ultralytics pins < 2.5 for its decoded-head YOLO11 graph (rknn-toolkit2 issue
# 581), which dsops does not convert. So the newer one is the default; --version 2.3.2 stays a one-flag fallback.
DEFAULT_VERSION = "2.5.0"
SUPPORTED_PYTHON = ((3, 8), (3, 12))  # the toolkit's cp38 ... cp312 x86_64 wheels

# The toolkit is installed with --no-deps: its metadata pins torch <= 2.4.0 and opencv-python (the GUI build),
# neither of which it needs for ONNX conversion and simulation. These are the versions it was run with here.
DEPENDENCIES = (
    "numpy==1.26.4",
    "onnx==1.18.0",
    "protobuf==4.25.4",
    "onnxruntime==1.26.0",
    "opencv-python-headless==4.11.0.86",
    "fast-histogram",
    "scipy",
    "ruamel.yaml",
    "psutil",
    "tqdm",
    "setuptools<81",  # the toolkit imports pkg_resources, which setuptools 81 removed
)
PROBE_DISTS = ("rknn-toolkit2", "numpy", "onnx", "onnxruntime", "torch", "protobuf")
PROBE = (
    "import json, sys, importlib.metadata as md\n"
    "out = {'python': sys.version.split()[0], 'executable': sys.executable}\n"
    f"for d in {PROBE_DISTS!r}:\n"
    "    try:\n"
    "        out[d] = md.version(d)\n"
    "    except md.PackageNotFoundError:\n"
    "        out[d] = None\n"
    "print(json.dumps(out))\n"
)


def default_torch_requirement() -> str:
    """The toolkit imports torch but needs no particular version; reusing the main env's release lets pip take
    the wheel it already has (a local CPU wheel here) instead of downloading a CUDA build."""
    try:
        from importlib.metadata import version

        return f"torch=={version('torch').split('+')[0]}"
    except Exception:  # no torch in this env: let the user's pip resolve one
        return "torch"


def default_env() -> Path:
    """Per install inside a virtual environment (removing the venv removes it too), else per user."""
    if sys.prefix != sys.base_prefix:
        return Path(sys.prefix) / "dsops-rknn-env"
    data = os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share"
    return Path(data) / "dsops" / "rknn-env"


def env_path(path: str | os.PathLike | None = None) -> Path:
    return Path(path or os.environ.get(ENV_VAR) or default_env()).absolute()


def env_python(env: Path) -> Path:
    return env / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def resolve_python(env: str | None = None, python: str | None = None) -> Path:
    """The interpreter to run the worker with: a user-supplied one, else the managed environment's."""
    if python:
        p = Path(python)
        if not p.is_file():
            raise UsageError(f"RKNN interpreter {python} does not exist", fix="pass the python of an environment "
                             "with rknn-toolkit2 installed, or drop --rknn-python to use `dsops rknn setup`'s env")
        return p
    e = env_path(env)
    p = env_python(e)
    if not p.is_file():
        raise DataError(f"no RKNN Toolkit 2 environment at {e}",
                        fix="create it once with `dsops rknn setup` (1-15 min depending on load; ~125 MB from PyPI, 1.5 GB on disk), "
                            f"set {ENV_VAR}, or pass --rknn-python; --no-rknn skips the RKNN model")
    return p


def probe(python: Path, timeout_s: int = 120) -> dict:
    """Versions of the toolkit and its pinned dependencies inside ``python``'s environment (no toolkit import)."""
    try:
        cp = subprocess.run([str(python), "-I", "-c", PROBE], capture_output=True, text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise DataError(f"cannot run the RKNN interpreter: {e}", file=str(python),
                        fix="recreate the environment with `dsops rknn setup --force`") from e
    if cp.returncode != 0:
        raise DataError(f"the RKNN interpreter failed: {cp.stderr.strip()[-500:]}", file=str(python),
                        fix="recreate the environment with `dsops rknn setup --force`")
    info = json.loads(cp.stdout.strip().splitlines()[-1])
    if not info.get("rknn-toolkit2"):
        raise DataError("rknn-toolkit2 is not installed in this interpreter's environment", file=str(python),
                        fix="run `dsops rknn setup`, or install it there with `pip install --no-deps rknn-toolkit2`")
    return info


def check_python_version(python: Path) -> str:
    cp = subprocess.run([str(python), "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                        capture_output=True, text=True, timeout=60)
    if cp.returncode != 0:
        raise UsageError(f"cannot run {python}: {cp.stderr.strip()}")
    ver = tuple(int(x) for x in cp.stdout.strip().split("."))
    lo, hi = SUPPORTED_PYTHON
    if not lo <= ver <= hi:
        raise UsageError(f"{python} is Python {cp.stdout.strip()}; rknn-toolkit2 ships wheels for "
                         f"{lo[0]}.{lo[1]}-{hi[0]}.{hi[1]} only", fix="pass --python python3.11 (or another)")
    return cp.stdout.strip()


def setup(env: str | os.PathLike | None = None, *, version: str = DEFAULT_VERSION, python: str | None = None,
          torch_requirement: str | None = None, force: bool = False, log=print) -> dict:
    """Create (or reuse) the environment; returns its record (versions, requirements, seconds)."""
    path = env_path(env)
    marker = path / MARKER
    if marker.is_file() and not force:
        record = json.loads(marker.read_text(encoding="utf-8"))
        if record.get("requested_version") == version:
            record["reused"] = True
            record["versions"] = probe(env_python(path))
            return record
        raise UsageError(f"{path} holds rknn-toolkit2 {record.get('requested_version')}, not {version}",
                         fix="pass --force to rebuild it, or --env for a second environment")
    if path.exists() and any(path.iterdir()) and not (path / "pyvenv.cfg").is_file():
        raise UsageError(f"{path} exists and is not a virtual environment", fix="choose another --env path")
    base = Path(python) if python else Path(getattr(sys, "_base_executable", sys.executable))
    pyver = check_python_version(base)
    torch_req = torch_requirement or default_torch_requirement()
    start = time.monotonic()
    path.parent.mkdir(parents=True, exist_ok=True)
    log_file = path.parent / f"{path.name}-setup.log"
    steps = [
        ("create venv", [str(base), "-m", "venv", "--clear", str(path)]),
        ("install rknn-toolkit2", [str(env_python(path)), "-m", "pip", "install", "--no-deps",
                                   f"rknn-toolkit2=={version}"]),
        ("install dependencies", [str(env_python(path)), "-m", "pip", "install", *DEPENDENCIES, torch_req]),
        ("check import", [str(env_python(path)), "-I", "-c", "from rknn.api import RKNN"]),
    ]
    with open(log_file, "w", encoding="utf-8") as logf:
        for name, cmd in steps:
            log(f"rknn setup: {name} ...")
            logf.write(f"$ {' '.join(cmd)}\n")
            logf.flush()
            cp = subprocess.run(cmd, stdout=logf, stderr=subprocess.STDOUT, text=True)
            if cp.returncode != 0:
                tail = log_file.read_text(encoding="utf-8", errors="replace").splitlines()[-25:]
                raise DataError(f"rknn setup step {name!r} failed (exit {cp.returncode}):\n  " + "\n  ".join(tail),
                                file=str(log_file), fix="check the network access to PyPI and the Python version; "
                                                         "then rerun `dsops rknn setup --force`")
    record = {"kind": "dsops.rknn-env", "requested_version": version, "python": pyver,
              "requirements": [f"rknn-toolkit2=={version} (--no-deps)", *DEPENDENCIES, torch_req],
              "seconds": round(time.monotonic() - start, 1), "created": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                      time.gmtime()),
              "versions": probe(env_python(path)), "log": str(log_file), "reused": False}
    atomic_write_json(marker, record)
    return record
