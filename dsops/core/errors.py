"""User-facing errors. Each one says what was wrong, where, and what to do; the CLI maps them to exit codes."""
from __future__ import annotations


class DsopsError(Exception):
    """An error meant for the user. ``exit_code`` follows the CLI contract: 1 data/check failure, 2 usage."""

    exit_code = 1

    def __init__(self, message: str, *, file: str | None = None, line: int | None = None, fix: str | None = None):
        self.message = message
        self.file = file
        self.line = line
        self.fix = fix
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = ""
        if self.file:
            where = f"{self.file}:{self.line}: " if self.line is not None else f"{self.file}: "
        text = f"{where}{self.message}"
        if self.fix:
            text += f"\n  fix: {self.fix}"
        return text


class DataError(DsopsError):
    """Input data is wrong (a bad annotation, a manifest that does not parse, a failed check)."""

    exit_code = 1


class UsageError(DsopsError):
    """The user asked for something that cannot work (bad flag, invalid config, missing file argument)."""

    exit_code = 2
