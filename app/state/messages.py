"""User-facing messages: the :class:`Message` log entry and the actions that append one.

Errors from the core become messages and never escape an action; :func:`describe` words an exception.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from app.state.text import shown
from mocapsphere_core.errors import MocapError

# What a bad file, folder, path or value raises: reported as a message. Anything else is a bug and is
# caught only where a worker thread or a panel must survive it (marked there).
USER_ERRORS = (MocapError, OSError, ValueError)


@dataclass
class Message:
    level: str  # "info" | "warning" | "error"
    text: str
    time: float = field(default_factory=time.time)



def describe(exc: BaseException) -> str:
    return str(exc) or exc.__class__.__name__


class MessageLog(list[Message]):
    """The one message log every part writes to (a list of :class:`Message`, newest last): the library,
    the playback, the results and the evaluation each hold the same log, the status bar reads it."""

    def info(self, text: str) -> None:
        self.append(Message("info", shown(text)))

    def error(self, text: str) -> None:
        self.append(Message("error", shown(text)))

    def warn(self, text: str) -> None:
        self.append(Message("warning", shown(text)))
