"""A per-case time limit for the fuzz suites: :func:`deadline` raises :class:`Hang` in the main thread
after ``seconds`` (SIGALRM interrupts blocking calls such as an open of a FIFO)."""

from __future__ import annotations

import signal
from contextlib import contextmanager


class Hang(Exception):
    pass


@contextmanager
def deadline(seconds: float):
    """Raise :class:`Hang` in the main thread after ``seconds``; the previous handler comes back after."""
    def on_alarm(signum, frame):
        raise Hang(f"no result after {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
