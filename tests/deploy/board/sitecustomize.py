"""The board's Python for tests/deploy/test_board_guide.py: only the standard library, dsops and the modules named
in $DSOPS_BOARD_ALLOW (what the guide's `pip install` line brings, and the stand-in rknnlite) can be imported.

The host's stack (torch, onnx, FiftyOne, ...) is there on the host; here importing it raises ImportError, as on a
board that never installed it. The stand-in rknnlite package's own imports (onnxruntime) pass: they play the NPU.
At exit the third-party top-level modules imported (and those refused) are appended as one JSON line to
$DSOPS_BOARD_LOG, with the file dsops was imported from.
"""
import atexit
import json
import os
import sys

NEVER = {"torch", "torchvision", "onnx", "onnxruntime", "albumentations", "fiftyone", "matplotlib",
         "faster_coco_eval"}
ALLOW = set(filter(None, os.environ.get("DSOPS_BOARD_ALLOW", "").split(os.pathsep)))
imported, refused = set(), set()


def _from_standin() -> bool:
    f = sys._getframe(2)
    while f is not None:
        if f.f_globals.get("__name__", "").startswith("rknnlite"):
            return True
        f = f.f_back
    return False


class BoardOnly:
    """A meta path finder ahead of every other: refuses a top-level module the board does not have."""

    @staticmethod
    def find_spec(name, path=None, target=None):
        top = name.partition(".")[0]
        if path is not None or top in sys.stdlib_module_names or top in ("dsops", "sitecustomize"):
            return None  # submodules were decided with their package
        if top.startswith("_sysconfigdata_"):  # the standard library's, named for the platform
            return None  # submodules were decided with their package
        if _from_standin():
            return None
        if top in ALLOW and top not in NEVER:
            imported.add(top)
            return None
        refused.add(top)
        raise ImportError(f"{name} is not installed on the board (tests/deploy/board/sitecustomize.py)", name=name)


sys.meta_path.insert(0, BoardOnly)


@atexit.register
def _log():
    log = os.environ.get("DSOPS_BOARD_LOG")
    if log:
        dsops = sys.modules.get("dsops")
        with open(log, "a", encoding="utf-8") as f:
            f.write(json.dumps({"argv": sys.argv, "imported": sorted(imported), "refused": sorted(refused),
                                "dsops": getattr(dsops, "__file__", None)}) + "\n")
