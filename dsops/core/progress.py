"""Progress bars on an interactive terminal only.

A tqdm bar redraws itself with carriage returns. Written to a file (``nohup``, ``2>&1 | tee run.log``, a CI log)
that is one long line of overdrawn bars. So ``progress_bar`` gives a tqdm bar when its stream is a terminal, and
elsewhere a bar that writes one plain line at most every ``every_s`` seconds (nothing for anything shorter), as
Ultralytics and Lightning do in CI logs:

    for batch in progress_bar(loader, desc="epoch 3/30", unit="batch"): ...
    bar = progress_bar(total=len(jobs), desc="checking images", unit="img", enabled=len(jobs) >= 500)
    bar.update(); bar.set_postfix(fps="12.5"); bar.close()
"""
from __future__ import annotations

import sys
import time
from typing import IO, Iterable

LINE_EVERY_S = 60.0   # off a terminal: at most one line a minute


def progress_bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "", unit: str = "it",
                 enabled: bool = True, leave: bool = False, file: IO[str] | None = None,
                 every_s: float | None = None):
    """A bar over ``iterable`` (or driven by hand with ``update``): tqdm on a terminal, plain lines elsewhere (at
    most every ``every_s`` seconds, default LINE_EVERY_S), silent when not ``enabled``. Every kind iterates and has
    ``update``, ``set_postfix`` and ``close``."""
    stream = sys.stderr if file is None else file
    every_s = LINE_EVERY_S if every_s is None else every_s
    if total is None and iterable is not None and hasattr(iterable, "__len__"):
        total = len(iterable)
    if enabled and _is_terminal(stream):
        from tqdm import tqdm

        return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave, file=stream, dynamic_ncols=True)
    return LineProgress(iterable, total=total, desc=desc, unit=unit, file=stream,
                        every_s=every_s if enabled else None)


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


class LineProgress:
    """The bar off a terminal: ``desc: 120/480 batch (25%), 61 s, box=1.234`` at most every ``every_s`` seconds,
    each a whole line; ``every_s`` None writes nothing."""

    def __init__(self, iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
                 unit: str = "it", file: IO[str] | None = None, every_s: float | None = LINE_EVERY_S):
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.file, self.every_s = sys.stderr if file is None else file, every_s
        self.n = 0
        self.postfix: dict[str, object] = {}
        self.t0 = time.monotonic()
        self._next = self.t0 + (every_s or 0.0)

    def __iter__(self):
        for x in self.iterable:
            yield x
            self.update()

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.every_s is not None and time.monotonic() >= self._next:
            self._next = time.monotonic() + self.every_s
            self.file.write(self.line() + "\n")
            self.file.flush()

    def set_postfix(self, refresh: bool = True, **values) -> None:
        self.postfix = values

    def line(self) -> str:
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        pct = f" ({100 * self.n / self.total:.0f}%)" if self.total else ""
        post = "".join(f", {k}={v}" for k, v in self.postfix.items())
        head = f"{self.desc}: " if self.desc else ""
        return f"{head}{done} {self.unit}{pct}, {time.monotonic() - self.t0:.0f} s{post}"

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
