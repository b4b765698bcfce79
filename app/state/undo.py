"""Undo and redo over every change to the query: key poses and their examples, order, range, delta or
radius scale, method, Suggest, clear, loading a query file and the new query that K starts on another clip.

A change is recorded as a :class:`QuerySnapshot` of the query *before* it (plus its result, so undoing a
deletion brings back the results that were on screen). Actions wrap their change in
``with state.change("delete pose 2"):``; nested changes (Suggest delta calls set_delta) record once, and a
change that changed nothing records nothing. Slider drags merge into one step (``merge=`` key).
:class:`UndoHistory` is a part with its own data; the functions below are actions of the
:class:`~app.state.browser.BrowserState` (bound there as its methods).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from app.state.session import QuerySession
from mocapsphere_core.protocols import ResultLike

if TYPE_CHECKING:
    from app.state.browser import BrowserState

MERGE_S = 1.5  # repeated changes of one merge key closer than this are one undo step (a slider drag)
HISTORY = 200


@dataclass(frozen=True)
class QuerySnapshot:
    """A copy of the query session, plus the clip range it was set on and the result on screen then."""

    session: QuerySession
    selected: int | None
    selection: tuple[int, int] | None
    result: ResultLike | None = field(compare=False, default=None)
    pr_curve: dict | None = field(compare=False, default=None)


@dataclass
class _Step:
    label: str
    before: QuerySnapshot
    merge: str | None = None
    at: float = 0.0


class UndoHistory:
    """Two stacks of (label, snapshot); ``push`` clears the redo stack as a new change does.
    ``changing``: a change is being recorded (nested changes record once)."""

    def __init__(self, limit: int = HISTORY):
        self.limit = limit
        self.undo: list[_Step] = []
        self.redo: list[_Step] = []
        self.changing = False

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


def snapshot(state: BrowserState) -> QuerySnapshot:
    pb = state.playback
    return QuerySnapshot(state.session.copy(), pb.selected, pb.selection, state.results.result,
                         state.evaluation.pr_curve)


@contextmanager
def change(state: BrowserState, label: str, merge: str | None = None) -> Iterator[None]:
    """Record the query before the wrapped change as one undo step named ``label``."""
    history = state.history
    if history.changing:
        yield
        return
    history.changing = True
    before = snapshot(state)
    try:
        yield
    finally:
        history.changing = False
        if snapshot(state) != before:
            history.push(label, before, merge)


def restore(state: BrowserState, snap: QuerySnapshot) -> None:
    """Put the query back as ``snap`` holds it (results included: no re-run needed)."""
    state.session = snap.session.copy()
    pb = state.playback
    if pb.selected == snap.selected and pb.motion is not None:
        pb.put_range(snap.selection)
    same_result = snap.result is state.results.result
    state.results.put_back(snap.result, state.session.delta, state.session.method)
    if not same_result:  # the curve is the result's: the same result keeps it, or its sweep still running
        state.evaluation.pr_curve = snap.pr_curve  # (a step taken before a background sweep landed holds None)
    state.dirty = True


def undo(state: BrowserState) -> bool:
    """Take back the last change; the status line says what was undone."""
    return _step(state, state.history.undo, state.history.redo, "undo", "undid: {} ({}; Ctrl+Shift+Z redoes it)")


def redo(state: BrowserState) -> bool:
    return _step(state, state.history.redo, state.history.undo, "redo", "redid: {} ({})")


def _step(state: BrowserState, source: list, target: list, verb: str, done: str) -> bool:
    """Move the last step of ``source`` to ``target`` (holding the present state), restore its snapshot."""
    if not source:
        state.messages.info(f"nothing to {verb}")
        return False
    step = source.pop()
    target.append(_Step(step.label, snapshot(state)))
    restore(state, step.before)
    state.messages.info(done.format(step.label, _query_summary(state)))
    return True


def _query_summary(state: BrowserState) -> str:
    res = f", {len(state.results.rows)} results" if state.results.result is not None and state.session.key_poses else ""
    return state.session.summary() + res
