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

MERGE_S = 1.5  # repeated changes of one merge key closer than this are one undo step (a slider drag)
HISTORY = 200


@dataclass(frozen=True)
class QuerySnapshot:
    """Everything a query change can touch. ``selection`` belongs to ``selected`` (the clip it was set on)."""

    query_entry: int | None
    query_clip: str | None
    key_poses: tuple[tuple[int, ...], ...]
    selected: int | None
    selection: tuple[int, int] | None
    query_range: tuple[int, int] | None
    delta: float
    method: str
    radius_scale: float
    robust_delta: float | None
    auto_delta: float | None = field(compare=False)
    paper_delta: float | None = field(compare=False)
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
        return QuerySnapshot(
            query_entry=self.query_entry, query_clip=self.query_clip,
            key_poses=tuple(tuple(int(f) for f in kp.frames) for kp in self.key_poses),
            selected=self.selected, selection=None if self.selection is None else tuple(self.selection),
            query_range=self.query_range,
            delta=float(self.delta), method=self.method, radius_scale=float(self.radius_scale),
            robust_delta=self.robust_delta, auto_delta=self._auto_delta, paper_delta=self._paper_delta,
            result=self.result, pr_curve=self.pr_curve)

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
        from app.state.keyposes import KeyPose

        self.query_entry, self.query_clip, self.query_range = snap.query_entry, snap.query_clip, snap.query_range
        self.key_poses = [KeyPose(list(f)) for f in snap.key_poses]
        self.delta, self.method, self.radius_scale = snap.delta, snap.method, snap.radius_scale
        self.robust_delta, self._auto_delta, self._paper_delta = snap.robust_delta, snap.auto_delta, snap.paper_delta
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
        n = len(self.key_poses)
        if not n:
            return "no key poses"
        where = f" on {self.query_clip}" if self.query_clip else ""
        res = f", {len(self.rows)} results" if self.result is not None else ""
        return f"{n} key pose{'s' * (n != 1)}{where}{res}"
