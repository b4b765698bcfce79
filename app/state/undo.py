"""Undo and redo over every change to the query: key poses and their examples, order, range, delta or
radius scale, method, Suggest, clear, loading a query file and the new query that K starts on another clip.

A change is recorded as a :class:`QuerySnapshot` of the query *before* it (plus its result, so undoing a
deletion brings back the results that were on screen). Actions wrap their change in
``with self.change("delete pose 2"):``; nested changes (Suggest delta calls set_delta) record once, and a
change that changed nothing records nothing. Slider drags merge into one step (``merge=`` key).
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

from app.state.session import QuerySession

MERGE_S = 1.5  # repeated changes of one merge key closer than this are one undo step (a slider drag)
HISTORY = 200


@dataclass(frozen=True)
class QuerySnapshot:
    """A copy of the query session, plus the clip range it was set on and the result on screen then."""

    session: QuerySession
    selected: int | None
    selection: tuple[int, int] | None
    result: object = field(compare=False, default=None)
    pr_curve: object = field(compare=False, default=None)


@dataclass
class _Step:
    label: str
    before: QuerySnapshot
    merge: str | None = None
    at: float = 0.0


class UndoHistory:
    """Two stacks of (label, snapshot); ``push`` clears the redo stack as a new change does."""

    def __init__(self, limit: int = HISTORY):
        self.limit = limit
        self.undo: list[_Step] = []
        self.redo: list[_Step] = []

    def push(self, label: str, before: QuerySnapshot, merge: str | None = None) -> None:
        now = time.monotonic()
        top = self.undo[-1] if self.undo else None
        if merge is not None and top is not None and top.merge == merge and now - top.at < MERGE_S and not self.redo:
            top.at = now  # the same drag goes on: keep the state from before it began
            return
        self.undo.append(_Step(label, before, merge, now))
        del self.undo[:-self.limit]
        self.redo.clear()

    def seal(self) -> None:
        """End the current drag: the next change of the same kind is a step of its own (after a run)."""
        if self.undo:
            self.undo[-1].merge = None

    def clear(self) -> None:
        self.undo.clear()
        self.redo.clear()

    def undo_label(self) -> str | None:
        return self.undo[-1].label if self.undo else None

    def redo_label(self) -> str | None:
        return self.redo[-1].label if self.redo else None


class UndoActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``history`` (:class:`UndoHistory`)."""

    def snapshot(self) -> QuerySnapshot:
        return QuerySnapshot(self.session.copy(), self.selected,
                             None if self.selection is None else tuple(self.selection), self.result, self.pr_curve)

    @contextmanager
    def change(self, label: str, merge: str | None = None):
        """Record the query before the wrapped change as one undo step named ``label``."""
        if self._changing:
            yield
            return
        self._changing = True
        before = self.snapshot()
        try:
            yield
        finally:
            self._changing = False
            if self.snapshot() != before:
                self.history.push(label, before, merge)

    def restore(self, snap: QuerySnapshot) -> None:
        """Put the query back as ``snap`` holds it (results included: no re-run needed)."""
        self.session = snap.session.copy()
        if self.selected == snap.selected and self.motion is not None:
            if snap.selection is None:
                self.selection = None
                self.clock.clear_range()
            else:
                self.selection = snap.selection
                self.clock.set_range(*snap.selection)
        self.result, self.pr_curve = snap.result, snap.pr_curve
        self._labels_cache.clear()
        self.result_selected = None
        self._refresh_rows()
        self._dirty = True

    def undo(self) -> bool:
        """Take back the last change; the status line says what was undone."""
        if not self.history.undo:
            self.info("nothing to undo")
            return False
        step = self.history.undo.pop()
        self.history.redo.append(_Step(step.label, self.snapshot()))
        self.restore(step.before)
        self.info(f"undid: {step.label} ({self._query_summary()}; Ctrl+Shift+Z redoes it)")
        return True

    def redo(self) -> bool:
        if not self.history.redo:
            self.info("nothing to redo")
            return False
        step = self.history.redo.pop()
        self.history.undo.append(_Step(step.label, self.snapshot()))
        self.restore(step.before)
        self.info(f"redid: {step.label} ({self._query_summary()})")
        return True

    def _query_summary(self) -> str:
        res = f", {len(self.rows)} results" if self.result is not None and self.key_poses else ""
        return self.session.summary() + res
