"""What a stage may ask of the runner while it runs (pass ``context`` in its run signature to get one)."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, TypeVar

from dsops.core.progress import progress_bar

T = TypeVar("T")


@dataclass(frozen=True)
class Progress:
    """How far a resumable stage's staged outputs have come: ``done`` of ``total`` ``unit``s (train: epochs)."""

    done: int
    total: int
    unit: str

    def to_dict(self) -> dict:
        return {"done": self.done, "total": self.total, "unit": self.unit}

    @classmethod
    def from_dict(cls, d: dict) -> "Progress":
        return cls(int(d["done"]), int(d["total"]), str(d["unit"]))

    def __str__(self) -> str:
        return f"{self.done}/{self.total} {self.unit}s"


@dataclass(frozen=True)
class StageContext:
    stage: str                                   # the stage's name in the pipeline
    workdir: Path
    final_outputs: dict[str, Path]               # where each output lands after a successful run
    show_progress: bool = True
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("dsops.stage"))
    # RESUMABLE kinds only: what the staged outputs already hold from an interrupted run with the same params,
    # code and inputs (None: they start empty), and where checkpoint() reports to (the runner's lock writer).
    resume: Progress | None = None
    on_checkpoint: Callable[[Progress], None] | None = None

    def progress(self, iterable: Iterable[T], total: int | None = None, desc: str = "") -> Iterator[T]:
        """A progress bar on stderr (dsops.core.progress: plain lines off a terminal; none with --json)."""
        return iter(progress_bar(iterable, total=total, desc=f"{self.stage}: {desc}" if desc else self.stage,
                                 enabled=self.show_progress))

    def checkpoint(self, done: int, total: int, unit: str) -> None:
        """Say that the staged outputs now hold a state the stage can resume from (``done`` of ``total``
        ``unit``s). The runner writes it to the lock file at once, so after a kill -9 the next `dsops run` knows
        how far the kept outputs got; nothing is recorded for a kind that is not RESUMABLE."""
        if self.on_checkpoint is not None:
            self.on_checkpoint(Progress(done, total, unit))
