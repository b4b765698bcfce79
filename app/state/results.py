"""Results: ranked rows at the current delta (:class:`ResultRow`), cover labels and grid paging."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.state.messages import describe

GRID_TILES = 9  # 3x3 side-by-side grid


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


class ResultActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``rows``, ``result_selected``, ``grid_page``, ``tiles``."""

    def _refresh_rows(self) -> None:
        if self.result is None:
            self.rows = []
            return
        t0 = time.perf_counter()
        self.rows = self.rows_at(self.delta)
        self.last_delta_ms = (time.perf_counter() - t0) * 1000
        if self.result_selected is not None and self.result_selected >= len(self.rows):
            self.result_selected = None
        self.grid_page = min(self.grid_page, max(0, self.grid_pages() - 1))

    def rows_at(self, delta: float) -> list[ResultRow]:
        """Ranked results at ``delta`` in the core's order (paper: similar first, then main similar)."""
        matches = self.result.at_delta(delta)
        rows = []
        for m in matches:
            entry = getattr(m, "entry", None)
            if entry is None:
                entry = self.find_entry(m.file)
            segs = [tuple(int(v) for v in s[:2]) for s in (getattr(m, "segments", None) or [])]
            rows.append(
                ResultRow(
                    entry=-1 if entry is None else int(entry),
                    file=str(m.file),
                    match=str(m.match),
                    score=float(getattr(m, "score", 0.0)),
                    segments=segs,
                    label=self.entry_label(entry) if entry is not None else None,
                    name=self.entry_name(entry) if entry is not None else Path(str(m.file)).stem,
                )
            )
        if self.method == "paper":  # paper: similar first; robust ranks by match quality alone
            order = {"similar": 0, "main_similar": 1}
            rows.sort(key=lambda r: order.get(r.match, 2))  # stable: keeps the core's ranking inside a kind
        return rows

    def cover_labels(self, entry: int) -> np.ndarray | None:
        """Per-frame cover labels (0 = uncovered) of ``entry`` at the current delta, cached."""
        if self.result is None or entry < 0:
            return None
        key = (entry, self.delta)
        lab = self._labels_cache.get(key)
        if lab is None:
            try:
                lab = np.asarray(self.result.labels_for(entry, self.delta))
            except Exception as exc:  # noqa: BLE001 - one motion's labels failing leaves the others drawn
                self.error(f"cover labels: {describe(exc)}")
                lab = np.zeros(0, np.int16)
            if len(self._labels_cache) > 512:
                self._labels_cache.clear()
            self._labels_cache[key] = lab
        return lab

    def open_result(self, r: int) -> None:
        """Open result ``r`` in the clip view, looping its first matched segment."""
        if not 0 <= r < len(self.rows):
            return
        row = self.rows[r]
        self.result_selected = r
        if row.entry >= 0 and self.select(row.entry, segment=row.segment):
            self.view_mode = "clip"

    # -- grid --------------------------------------------------------------------------------

    def grid_pages(self) -> int:
        return max(1, -(-len(self.rows) // self.tiles))

    def grid_rows(self) -> list[int]:
        """Result indices shown on the current grid page."""
        a = self.grid_page * self.tiles
        return list(range(a, min(a + self.tiles, len(self.rows))))

    def page(self, d: int) -> None:
        self.grid_page = int(np.clip(self.grid_page + d, 0, self.grid_pages() - 1))
