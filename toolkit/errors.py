"""Errors that reach the user as one line (exit code 2), never as a traceback."""

from __future__ import annotations


class UserError(Exception):
    """Bad usage or bad input; the message names the file (and line) at fault."""


class InputFileError(UserError):
    """A file that cannot be parsed or decoded.

    Attributes:
        path: the file.
        line: 1-based line number, when the problem is on a line.
        reason: what is wrong, without the path.
    """

    def __init__(self, path, reason: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = reason
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {reason}")


def first_line(exc: BaseException) -> str:
    """The first non-empty line of an exception's message, or its class name when it has none
    (for one-line errors about a third-party library's failure)."""
    lines = [ln for ln in str(exc).splitlines() if ln.strip()]
    return lines[0].strip() if lines else type(exc).__name__
