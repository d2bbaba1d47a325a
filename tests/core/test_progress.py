"""Progress bars: tqdm on a terminal; off one (a log file, a pipe, CI) whole lines only, never a carriage return."""
from __future__ import annotations

import io

from dsops.core import progress as progress_mod
from dsops.core.progress import LineProgress, progress_bar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_every_write_is_a_whole_line():
    log = io.StringIO()  # isatty() is False, as for a file or a pipe
    items = list(progress_bar(range(5), desc="checking images", unit="img", file=log, every_s=0))
    assert items == list(range(5))
    text = log.getvalue()
    assert "\r" not in text and text.endswith("\n")
    lines = text.splitlines()
    assert len(lines) == 5 and lines[-1].startswith("checking images: 5/5 img (100%), ")


def test_a_bar_driven_by_hand_shows_its_postfix_and_nothing_when_disabled():
    log = io.StringIO()
    bar = progress_bar(total=4, desc="detect", unit="frame", file=log, every_s=0)
    bar.set_postfix(fps="12.5", refresh=False)
    bar.update(2)
    bar.close()
    assert log.getvalue() == "detect: 2/4 frame (50%), 0 s, fps=12.5\n"

    quiet = io.StringIO()
    bar = progress_bar(total=4, file=quiet, every_s=0, enabled=False)
    bar.update(4)
    bar.close()
    assert list(progress_bar(range(3), file=quiet, enabled=False)) == [0, 1, 2] and quiet.getvalue() == ""


def test_off_a_terminal_a_short_loop_writes_nothing(monkeypatch):
    monkeypatch.setattr(progress_mod, "LINE_EVERY_S", 3600.0)
    log = io.StringIO()
    assert sum(progress_bar(range(100), file=log)) == 4950
    assert log.getvalue() == ""


def test_on_a_terminal_it_is_a_tqdm_bar():
    tty = Terminal()
    bar = progress_bar(range(3), desc="epoch 1/2", file=tty)
    assert not isinstance(bar, LineProgress)
    assert list(bar) == [0, 1, 2]
    assert "\r" in tty.getvalue() and "epoch 1/2" in tty.getvalue()
