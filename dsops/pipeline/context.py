"""What a stage may ask of the runner while it runs (pass ``context`` in its run signature to get one)."""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, TypeVar

from dsops.core.progress import progress_bar

T = TypeVar("T")


@dataclass(frozen=True)
class StageContext:
    stage: str                                   # the stage's name in the pipeline
    workdir: Path
    final_outputs: dict[str, Path]               # where each output lands after a successful run
    show_progress: bool = True
    log: logging.Logger = field(default_factory=lambda: logging.getLogger("dsops.stage"))

    def progress(self, iterable: Iterable[T], total: int | None = None, desc: str = "") -> Iterator[T]:
        """A progress bar on stderr (dsops.core.progress: plain lines off a terminal; none with --json)."""
        return iter(progress_bar(iterable, total=total, desc=f"{self.stage}: {desc}" if desc else self.stage,
                                 enabled=self.show_progress))
