"""The results part: the last run's result, its ranked rows at a delta (:class:`ResultRow`), the result
opened, per-frame cover labels and the side-by-side grid's paging. It reads entry names and labels from
the library and writes to the shared message log; it knows nothing of the query being edited (the
caller passes delta and method; testable alone: tests/test_app_parts.py)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from app.clock import SharedClock
from app.state.library import Library
from app.state.messages import MessageLog, describe
from mocapsphere_core.protocols import ResultLike

GRID_TILES = 9  # 3x3 side-by-side grid
#: How the results list says what orders it (the core result's ``ranked_by``).
RANKED_BY = {"score": "ranked by score", "verified": "ranked by verified cost (time-warped check)",
             "pose_distance": "ranked by pose distance (query moves about)"}


def similar_first(method: str) -> bool:
    """Whether the rows of ``method`` list every similar match before the main similar ones (the paper's
    rule; the other methods rank by match quality alone)."""
    return method == "paper"


@dataclass
class ResultRow:
    """One retrieved motion as the results panel shows it."""

    entry: int  # index into library entries
    file: str
    match: str  # "similar" | "main_similar"
    score: float
    segments: list[tuple[int, int]]  # inclusive frame ranges of the matched runs
    label: str | None = None
    name: str = ""  # short display name

    @property
    def segment(self) -> tuple[int, int]:
        return self.segments[0] if self.segments else (0, 0)


class Results:
    """``result`` (the core's result, or ``None``), ``rows`` (ranked :class:`ResultRow` at the current
    delta), ``result_selected`` (the row opened), ``last_query_ms`` / ``last_delta_ms`` (timings),
    ``view_mode`` (what the 3D viewport shows: "clip" or "grid"), ``grid_clock`` (:class:`SharedClock`),
    ``grid_page`` and ``tiles`` (per page)."""

    def __init__(self, library: Library, messages: MessageLog):
        self.library = library
        self.messages = messages
        self.result: ResultLike | None = None
        self.rows: list[ResultRow] = []
        self.result_selected: int | None = None
        self.last_query_ms = 0.0
        self.last_delta_ms = 0.0
        self.view_mode = "clip"
        self.grid_clock = SharedClock()
        self.grid_page = 0
        self.tiles = GRID_TILES
        self._labels: dict[tuple[int, float], np.ndarray] = {}
        self._method = ""  # of the rows shown (refresh)

    def ranking_note(self) -> str:
        """What orders the rows, in words (empty without a result; the paper method's rows put similar
        before main similar, :meth:`rows_at`)."""
        if self.result is None:
            return ""
        note = RANKED_BY.get(self.result.ranked_by, f"ranked by {self.result.ranked_by}")
        if self.result.any_order:
            note += "; any order"  # of the key poses (the help marker says when)
        return "similar first, then " + note if similar_first(self._method) else note

    def show(self, result: ResultLike | None, delta: float, method: str) -> None:
        """Show ``result`` (a new run, or one brought back by undo) at ``delta``: rows, first page."""
        self.result = result
        self._labels.clear()
        self.grid_page = 0
        self.result_selected = None
        self.grid_clock.restart()
        self.refresh(delta, method)

    def put_back(self, result: ResultLike | None, delta: float, method: str) -> None:
        """Show ``result`` again (undo) at ``delta``, on the page shown now."""
        self.result = result
        self._labels.clear()
        self.result_selected = None
        self.refresh(delta, method)

    def clear(self) -> None:
        """No result (the query changed): nothing listed."""
        self.result, self.rows = None, []
        self._labels.clear()

    def forget(self) -> None:
        """A new folder: no result, first page, the clip view."""
        self.clear()
        self.result_selected = None
        self.grid_page, self.view_mode = 0, "clip"

    def refresh(self, delta: float, method: str) -> None:
        """The rows at ``delta`` (a slider move: thresholds only, no new distances)."""
        if self.result is None:
            self.rows = []
            return
        t0 = time.perf_counter()
        self.rows = self.rows_at(delta, method)
        self._method = method
        self.last_delta_ms = (time.perf_counter() - t0) * 1000
        if self.result_selected is not None and self.result_selected >= len(self.rows):
            self.result_selected = None
        self.grid_page = min(self.grid_page, max(0, self.grid_pages() - 1))

    def rows_at(self, delta: float, method: str) -> list[ResultRow]:
        """Ranked results at ``delta`` in the core's order (paper: similar first, then main similar)."""
        if self.result is None:
            return []
        lib = self.library
        rows = [ResultRow(entry=int(m.entry), file=str(m.file), match=str(m.match), score=float(m.score),
                          segments=[(int(s[0]), int(s[1])) for s in m.segments],
                          label=lib.entry_label(int(m.entry)), name=lib.entry_name(int(m.entry)))
                for m in self.result.at_delta(delta)]
        if similar_first(method):
            order = {"similar": 0, "main_similar": 1}
            rows.sort(key=lambda r: order.get(r.match, 2))  # stable: keeps the core's ranking inside a kind
        return rows

    def cover_labels(self, entry: int, delta: float) -> np.ndarray | None:
        """Per-frame cover labels (0 = uncovered) of ``entry`` at ``delta``, cached."""
        if self.result is None or entry < 0:
            return None
        key = (entry, delta)
        lab = self._labels.get(key)
        if lab is None:
            try:
                lab = np.asarray(self.result.labels_for(entry, delta))
            except Exception as exc:  # noqa: BLE001 - one motion's labels failing leaves the others drawn
                self.messages.error(f"cover labels: {describe(exc)}")
                lab = np.zeros(0, np.int16)
            if len(self._labels) > 512:
                self._labels.clear()
            self._labels[key] = lab
        return lab

    def pose_radii(self, delta: float) -> np.ndarray | None:
        """``(p,)`` the radius of each pose at ``delta``, or None (no run, or a method with one radius)."""
        at = getattr(self.result, "radii_at", None)  # only the robust family has per-pose radii
        return None if at is None else np.asarray(at(delta))

    # -- grid --------------------------------------------------------------------------------

    def grid_pages(self) -> int:
        return max(1, -(-len(self.rows) // self.tiles))

    def grid_rows(self) -> list[int]:
        """Result indices shown on the current grid page."""
        a = self.grid_page * self.tiles
        return list(range(a, min(a + self.tiles, len(self.rows))))

    def page(self, d: int) -> None:
        self.grid_page = int(np.clip(self.grid_page + d, 0, self.grid_pages() - 1))
