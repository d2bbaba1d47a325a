"""What a user names as "the model": a run folder (its best.pt, else last.pt) or a checkpoint file."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from dsops.core.errors import UsageError


@dataclass(frozen=True)
class Weights:
    weights: Path          # the .pt file
    run_dir: Path | None   # the run folder it belongs to (holds run.json), None for a loose checkpoint

    @property
    def out_dir(self) -> Path:
        """Where reports about these weights go: the run folder, else the checkpoint's folder."""
        return self.run_dir or self.weights.parent


def resolve_weights(target: str | os.PathLike) -> Weights:
    p = Path(target)
    if p.is_dir():
        for name in ("best.pt", "last.pt"):
            if (p / name).is_file():
                return Weights(p / name, p)
        raise UsageError("run folder holds no best.pt or last.pt", file=str(p),
                         fix="pass the folder `dsops train` wrote (train first), or a .pt file")
    if p.suffix == ".pt" and p.is_file():
        return Weights(p, p.parent if (p.parent / "run.json").is_file() else None)
    raise UsageError("not a run folder or a .pt checkpoint", file=str(p), fix="pass RUN or RUN/best.pt")


def model_file(target: str | os.PathLike) -> Path:
    """A run folder (its best.pt, else last.pt) or a model file of any kind (.pt, .onnx, .rknn) -> the file."""
    p = Path(target)
    return resolve_weights(p).weights if p.is_dir() else p
