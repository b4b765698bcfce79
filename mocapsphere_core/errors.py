"""The package's one exception type: every bad input ends here, naming file, line and reason."""

from __future__ import annotations

from pathlib import Path

from .printable import printable


class MocapError(Exception):
    """A problem with an input file or a request.

    Attributes:
        path: the file concerned (``None`` when there is none, for example a bad argument).
        line: 1-based line number in that file (``None`` when not tied to a line).
        reason: what was wrong, in words a user can act on.
    """

    def __init__(self, reason: str, path: str | Path | None = None, line: int | None = None):
        self.reason = reason
        self.path = None if path is None else str(path)
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.path or ""
        if self.line is not None:
            where = f"{where}:{self.line}" if where else f"line {self.line}"
        text = f"{where}: {self.reason}" if where else self.reason
        # One line, whatever the names in it hold (newlines, undecodable bytes).
        return printable(text)

    def __reduce__(self):
        # Keep the fields when errors cross process boundaries (parallel indexing).
        return (MocapError, (self.reason, self.path, self.line))
