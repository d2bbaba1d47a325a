"""The board guide (docs/guides/board.md), run as written: its ```bash title="host"``` block gathers a wheel of
dsops, the export's .rknn and export.json and the guide's cam.yaml into a board folder; its ```bash title="board"```
blocks install and run `dsops detect` and `dsops range calibrate` there, each `dsops` line through `python -m dsops`.

The board is emulated: dsops is imported from the wheel the host block built (unzipped, as `pip install --no-deps`
would), rknnlite is a stand-in (tests/deploy/board/rknnlite/api.py) that runs the FP32 ONNX the .rknn was converted
from, and tests/deploy/board/sitecustomize.py refuses every module but the standard library, dsops and what the
guide's `pip install` line brings (with its requirements). So the guide's commands must work on the board's
packages only, and the `pip install` line must list each of them: a package dsops needs there and the line lacks
fails the command; a package the line lists and nothing imports fails the test.

The model (tests/conftest.py `exported`) was trained on the synthetic class drone1 (a 0.62 m span); on the board it
stands for a user's own class, so the board's export.json names it as the guide's `--width` does. The guide's width
for it is not the rendered one: `dsops range calibrate`, from photos at known distances, must fit a focal length
that gives the true distances anyway, and the calibrated profile must reach the second `dsops detect`.
"""
from __future__ import annotations

import csv
import glob
import importlib.metadata as md
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from packaging.requirements import Requirement

from dsops.core.schema import validate
from dsops.optics.classes import CLASS_WIDTHS

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
GUIDE = ROOT / "docs" / "guides" / "board.md"
STANDIN = Path(__file__).resolve().parent / "board"   # rknnlite/ and sitecustomize.py
FENCE = re.compile(r'^```(\w*)(?:\s+title="([^"]*)")?\s*$')
RKNNLITE = "rknn-toolkit-lite2"   # the one package of the pip line not on the host: the stand-in plays it
FLIGHT_M = (3.0, 8.0)             # the flight's distances: boxes of 285-107 px in 640x480 frames (27-71 at 160 px)
TAPE_M = (3.0, 5.0, 8.0)
RENDERED = "drone1"               # the fixture model's class, which the flight and the tape photos show


def guide_blocks(title: str) -> list[list[str]]:
    """The lines of each fenced block of the guide with this title, in order."""
    out, body, current = [], None, None
    for line in GUIDE.read_text(encoding="utf-8").splitlines():
        m = FENCE.match(line)
        if m and body is None:
            body, current = [], m.group(2)
        elif line.startswith("```") and body is not None:
            if current == title:
                out.append(body)
            body = None
        elif body is not None:
            body.append(line)
    assert out, f"{GUIDE.name} has no block titled {title!r}"
    return out


def shell_lines(title: str) -> list[list[str]]:
    """Each command of the guide's blocks with this title as argv (`a && b` are two commands)."""
    cmds = []
    for body in guide_blocks(title):
        for line in body:
            for part in line.split("&&"):
                if part.strip() and not part.strip().startswith("#"):
                    cmds.append(shlex.split(part))
    return cmds


def dist_modules() -> dict[str, set[str]]:
    """Distribution name (normalised) -> the top-level modules it installs."""
    out: dict[str, set[str]] = {}
    for module, dists in md.packages_distributions().items():
        for d in dists:
            out.setdefault(_norm(d), set()).add(module)
    return out


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def installed_by(packages: list[str]) -> tuple[dict[str, set[str]], set[str]]:
    """(package -> its own top-level modules, every top-level module pip brings with the packages' requirements)."""
    modules = dist_modules()
    own, everything, todo, seen = {}, set(), [(p, p) for p in packages], set()
    while todo:
        root, name = todo.pop()
        if _norm(name) in seen:
            continue
        seen.add(_norm(name))
        mods = modules.get(_norm(name), set())
        assert mods, f"{name} (needed by {root}) is not installed on the host: the test cannot stand in for it"
        everything |= mods
        if name == root:
            own[root] = mods
        for r in md.requires(name) or []:
            req = Requirement(r)
            if req.marker is None or req.marker.evaluate({"extra": ""}):
                todo.append((root, req.name))
    return own, everything


def render(cam, cls: str, d0: float, d1: float, frames: int, clip: int):
    """(RGB frames, true distances) of one synthetic clip flying away from d0 to d1 metres, level pose."""
    from dsops.synth import SequenceConfig, SynthConfig
    from dsops.synth.dataset import render_clip

    cfg = SynthConfig(camera=cam, classes=(cls,), pose="fixed", seed=3,
                      sequence=SequenceConfig(clips=1, frames=frames, d0=d0, d1=d1, cls=cls))
    shots = [(img, objs[0].distance_m) for _, _, img, objs, _ in render_clip(cfg, clip)]
    return [s[0] for s in shots], [s[1] for s in shots]


@dataclass
class Board:
    dir: Path                       # ~/dsops on the board
    env: dict                       # the board's Python: stand-in rknnlite, the unzipped wheel, the allowed modules
    commands: list[list[str]]       # the guide's `dsops` lines, in order
    truth: list[float]              # flight.mp4's true distance per frame
    cls: str                        # the class the guide's --width names
    width_m: float                  # and the width it gives it
    own: dict[str, set[str]]        # each package of the guide's pip line -> its top-level modules
    log: Path                       # what each board command imported (sitecustomize.py)

    def outputs(self, command: str) -> list[str]:
        return [argv[argv.index("--out") + 1] for argv in self.commands if argv[1] == command]


def follow_host_block(out: Path, root: Path) -> Path:
    """The guide's host block, run from the clone's root with the export at export/x: the board's ~/dsops."""
    host_cam = root / "cam.yaml"
    (yaml_block,) = guide_blocks("cam.yaml")
    host_cam.write_text("\n".join(yaml_block) + "\n", encoding="utf-8")

    def on_host(arg: str) -> str:
        for prefix, real in (("board/", root / "board"), ("export/x/", out)):
            if arg.startswith(prefix):
                return str(Path(real, arg[len(prefix):]))
        return {".": str(ROOT), "cam.yaml": str(host_cam)}.get(arg, arg)

    board_dir = root / "home" / "dsops"
    for argv in shell_lines("host"):
        if argv[:4] == ["python", "-m", "pip", "wheel"]:
            (root / "board").mkdir(exist_ok=True)
            p = subprocess.run([sys.executable, *map(on_host, argv[1:])], cwd=ROOT, capture_output=True, text=True)
            assert p.returncode == 0, p.stdout + p.stderr
            assert glob.glob(str(root / "board" / "dsops-*.whl")), f"no wheel in board/ after {shlex.join(argv)}"
        elif argv[0] == "cp":
            for src in argv[1:-1]:
                shutil.copy(on_host(src), on_host(argv[-1]))
        elif argv[0] == "scp":
            assert argv[-2] == "board/" and argv[-1].endswith(":dsops/"), argv
            shutil.copytree(root / "board", board_dir)
        else:
            pytest.fail(f"the guide's host block has `{shlex.join(argv)}`, which this test does not emulate")
    return board_dir


def follow_install(board_dir: Path) -> tuple[list[str], list[list[str]]]:
    """The board blocks' install lines (the wheel unzipped into env/site): (the pip line's packages, the `dsops`
    lines as argv, in order)."""
    commands, packages = [], None
    for argv in shell_lines("board"):
        if argv[0] == "cd":
            assert argv[1] == "~/dsops", argv
        elif argv[:3] == ["python3", "-m", "venv"] or argv[0] == ".":
            pass  # the venv: PYTHONPATH, on the host's interpreter (Board.env)
        elif argv[:3] == ["pip", "install", "--no-deps"]:
            (wheel,) = glob.glob(str(board_dir / argv[3]))
            zipfile.ZipFile(wheel).extractall(board_dir / "env" / "site")
        elif argv[:2] == ["pip", "install"]:
            packages = argv[2:]
        elif argv[0] == "dsops":
            commands.append(argv)
        else:
            pytest.fail(f"the guide's board block has `{shlex.join(argv)}`, which this test does not emulate")
    assert packages and RKNNLITE in packages, "the board block installs no rknn-toolkit-lite2"
    return packages, commands


def write_user_files(board_dir: Path, cls: str) -> list[float]:
    """What the user brings: flight.mp4 (returns its true distance per frame) and photos at tape-measured
    distances listed in tape.csv with the guide's columns."""
    import cv2

    from dsops.optics.camera import get_camera

    cam = get_camera(board_dir / "cam.yaml")
    flight, truth = render(cam, RENDERED, *FLIGHT_M, frames=30, clip=0)
    video = cv2.VideoWriter(str(board_dir / "flight.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30.0,
                            (cam.width, cam.height))
    for rgb in flight:
        video.write(np.ascontiguousarray(rgb[..., ::-1]))
    video.release()
    (tape_block,) = guide_blocks("tape.csv")
    rows = []
    (board_dir / "tape").mkdir()
    for k, d in enumerate(TAPE_M):
        (rgb,), (true_d,) = render(cam, RENDERED, d, d, frames=1, clip=10 + k)
        name = f"tape/{int(d):02d}m.jpg"
        cv2.imwrite(str(board_dir / name), rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
        rows.append({"image": name, "distance_m": round(true_d, 3), "cls": cls})
    with open(board_dir / "tape.csv", "w", newline="") as f:
        w = csv.DictWriter(f, tape_block[0].split(","))
        w.writeheader()
        w.writerows(rows)
    return truth


@pytest.fixture(scope="module")
def board(exported, tmp_path_factory) -> Board:
    """The guide followed up to its `dsops` lines: the host block, the board's install, the user's files."""
    rc, out, _, _ = exported
    assert rc == 0
    root = tmp_path_factory.mktemp("board-guide")
    board_dir = follow_host_block(out, root)
    packages, commands = follow_install(board_dir)
    own, everything = installed_by([p for p in packages if p != RKNNLITE])
    own[RKNNLITE] = {"rknnlite"}
    env = {"PATH": os.environ["PATH"], "HOME": str(root / "home"), "PYTHONNOUSERSITE": "1",
           "PYTHONPATH": os.pathsep.join([str(STANDIN), str(board_dir / "env" / "site")]),
           "DSOPS_BOARD_ALLOW": os.pathsep.join(sorted(everything | {"rknnlite"})),
           "DSOPS_BOARD_LOG": str(root / "imports.jsonl"), "RKNNLITE_STANDIN_ONNX": str(out / "model-fp32.onnx")}
    # the model's class stands for the user's own: export.json on the board names it as the guide's --width does
    widths = {a for argv in commands for a, flag in zip(argv[1:], argv) if flag == "--width"}
    assert len(widths) == 1, f"the guide's commands give widths {widths}: one class and width expected"
    cls, width_m = widths.pop().split("=")
    record = json.loads((board_dir / "export.json").read_text())
    assert record["source"]["names"] == [RENDERED]
    record["source"]["names"] = [cls]
    (board_dir / "export.json").write_text(json.dumps(record, indent=2))
    truth = write_user_files(board_dir, cls)
    return Board(board_dir, env, commands, truth, cls, float(width_m), own, root / "imports.jsonl")


@pytest.fixture(scope="module")
def ran(board: Board) -> Board:
    """Every `dsops` line of the guide's board blocks, in order, on the emulated board."""
    for argv in board.commands:
        p = subprocess.run([sys.executable, "-m", *argv], cwd=board.dir, env=board.env, capture_output=True,
                           text=True)
        assert p.returncode == 0, f"`{shlex.join(argv)}` on the board exited {p.returncode}:\n{p.stdout}{p.stderr}"
    return board


def test_detect_writes_distances_and_calibration_makes_them_right(ran):
    first, second = ran.outputs("detect")
    truth = ran.truth
    recs = [json.loads(line) for line in (ran.dir / first).read_text().splitlines()]
    assert len(recs) == len(truth)
    ranged = {r["frame"]: o["distance_m"] for r in recs for o in r["objects"] if o["distance_m"] is not None}
    assert len(ranged) >= len(truth) // 2, f"distances in {len(ranged)} of {len(truth)} frames"
    assert {o["name"] for r in recs for o in r["objects"]} == {ran.cls}
    with open(ran.dir / second, newline="") as f:
        calibrated = {int(r["frame"]): float(r["distance_m"]) for r in csv.DictReader(f) if r["distance_m"]}
    assert len(calibrated) >= len(truth) // 2

    def median_error(dist):
        return float(np.median([abs(d / truth[i] - 1) for i, d in dist.items()]))

    # the guide's width is not the rendered span: datasheet distances are off by their ratio, calibrated ones right
    off = abs(ran.width_m / CLASS_WIDTHS[RENDERED] - 1)
    assert median_error(ranged) == pytest.approx(off, abs=0.1) and median_error(calibrated) < 0.15, (
        off, median_error(ranged), median_error(calibrated))


def test_the_calibrated_profile_is_a_valid_camera_with_a_fitted_focal_length(ran):
    (out,) = ran.outputs("range")
    doc = yaml.safe_load((ran.dir / out).read_text())
    validate(doc, "camera")
    nominal = doc["focal_mm"] / (doc["pixel_um"] / 1000)
    assert doc["calibrated_focal_px"] == pytest.approx(nominal * CLASS_WIDTHS[RENDERED] / ran.width_m, rel=0.1)


def test_the_board_runs_the_wheel_and_the_pip_line_lists_what_it_imports(ran):
    """dsops came from the wheel, and every package of the guide's `pip install` line is imported by a command
    (a package dsops needs that the line lacks was refused, and its command failed above)."""
    runs = [json.loads(line) for line in ran.log.read_text().splitlines()]
    assert len(runs) == len(ran.commands)
    site = ran.dir / "env" / "site"
    assert all(Path(r["dsops"]).is_relative_to(site) for r in runs), {r["dsops"] for r in runs}
    imported = set().union(*(r["imported"] for r in runs))
    unused = [p for p, mods in ran.own.items() if not mods & imported]
    assert not unused, f"the guide's pip line installs {unused}, which no board command imports"
