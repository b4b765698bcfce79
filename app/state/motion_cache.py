"""Motions loaded on a worker thread (:class:`MotionCache`), so the UI never stalls on a file."""

from __future__ import annotations

import queue
import threading
from typing import Any, Callable

from app.state.messages import describe


class MotionCache:
    """Motions loaded on a worker thread, so opening a result or filling the grid never stalls a frame.

    ``get(path)`` returns the loaded motion, or ``None`` while it loads (it queues the load), or raises
    nothing: a failure is kept in ``errors[path]``.
    """

    def __init__(self, load: Callable, capacity: int = 32):
        self._load = load
        self.capacity = capacity
        self._items: dict[str, Any] = {}
        self.errors: dict[str, str] = {}
        self._pending: set[str] = set()
        self._queue: queue.Queue[str] = queue.Queue()
        self._lock = threading.Lock()
        self._idle = threading.Condition(self._lock)  # notified when the last pending load is done
        self._thread = threading.Thread(target=self._work, name="motion-loader", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while True:
            path = self._queue.get()
            try:
                m = self._load(path)
                with self._lock:
                    self._items[path] = m
                    while len(self._items) > self.capacity:
                        self._items.pop(next(iter(self._items)))
            except Exception as exc:  # noqa: BLE001 - a bad file becomes an error entry, never a dead loader
                with self._lock:
                    self.errors[path] = describe(exc)
            finally:
                with self._lock:
                    self._pending.discard(path)
                    if not self._pending:
                        self._idle.notify_all()

    def get(self, path: str) -> Any | None:
        with self._lock:
            if path in self._items:
                return self._items[path]
            if path in self.errors or path in self._pending:
                return None
            self._pending.add(path)
        self._queue.put(path)
        return None

    def load_now(self, path: str) -> Any:
        """Load synchronously (raises the core's error); cached for later ``get``."""
        with self._lock:
            if path in self._items:
                return self._items[path]
        m = self._load(path)
        with self._lock:
            self._items[path] = m
            self.errors.pop(path, None)
        return m

    def busy(self) -> bool:
        with self._lock:
            return bool(self._pending)

    def wait_idle(self, timeout: float) -> bool:
        """Block up to ``timeout`` seconds until no load is pending; True when none is. A caller
        that only waits for the loads should block here rather than poll :meth:`busy` between
        frames: a frame loop drawing flat out holds the interpreter lock and starves this thread."""
        with self._idle:
            return self._idle.wait_for(lambda: not self._pending, timeout)
