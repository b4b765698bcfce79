"""Work on a thread whose outcome the UI thread picks up later, once per frame: a query on a large
library (``query.run_soon``) and its delta sweep (``evaluation.Evaluation``). One shape for both: a
daemon thread runs one function, keeps its value or the exception it raised, and sets ``done``; the
owner polls ``done`` and decides, on the UI thread, whether the outcome still applies."""

from __future__ import annotations

import threading
from typing import Any, Callable


class Task:
    """``work()`` started on a daemon thread named ``name``. ``value``: what it returned, ``error``: what
    it raised (an ``Exception``: reported by the owner as a message, never lost), both read once
    ``done`` is set."""

    def __init__(self, work: Callable[[], Any], name: str):
        self.done = threading.Event()
        self.value: Any = None
        self.error: BaseException | None = None
        threading.Thread(target=self._run, args=(work,), name=name, daemon=True).start()

    def _run(self, work: Callable[[], Any]) -> None:
        try:
            self.value = work()
        except Exception as exc:  # noqa: BLE001 - the owner reports it on the UI thread
            self.error = exc
        finally:
            self.done.set()

    def wait(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds; True when done."""
        return self.done.wait(timeout)
