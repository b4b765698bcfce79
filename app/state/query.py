"""The query: delta (threshold of the kept distances) and running the query through the core."""

from __future__ import annotations

import time

from app.state.messages import describe
from app.state.suggestions import best_f1_delta, suggest_delta_from_poses


class QueryActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``delta``, ``method``, ``result``, ``last_query_ms``."""

    def set_delta(self, delta: float) -> None:
        """Threshold the kept distances again: cheap, called on every slider move."""
        self.delta = float(max(1e-4, delta))
        self._refresh_rows()
        self._dirty = True

    def suggest_delta(self) -> float | None:
        """Best-F1 delta when labels are known and a query ran, else from the poses' own spacing."""
        d = None
        if self.pr_curve is not None:
            d = best_f1_delta(self.pr_curve)
            how = "best F1 against the clip's label"
        if d is None:
            d = suggest_delta_from_poses(self.pose_centres())
            how = "from the spacing of the key poses: half the median distance between different poses"
        if d is None:
            self.warn("mark at least two key poses to suggest delta")
            return None
        self.info(f"suggested delta {d:.3f} ({how})")
        self.set_delta(d)
        return d

    # -- running the query -------------------------------------------------------------------

    def build_query(self):
        if not self.key_poses or self.query_clip is None:
            raise ValueError("mark at least one key pose")
        return self.core.make_query(
            clip=self.query_clip,
            key_poses=[list(kp.frames) for kp in self.key_poses],
            delta=self.delta,
            method=self.method,
            frame_range=tuple(self.selection) if self.selection and self.selected == self.query_entry else None,
        )

    def run_query(self) -> bool:
        """Compute the distances once (the expensive step); later delta moves only threshold."""
        if self.index is None:
            self.warn("no library open")
            return False
        try:
            q = self.build_query()
        except Exception as exc:
            self.warn(describe(exc))
            return False
        t0 = time.perf_counter()
        try:
            feats = self._query_features()
            self.result = self.core.run_query(self.index, q, clip_features=feats)
        except Exception as exc:
            self.error(f"query failed: {describe(exc)}")
            return False
        self.last_query_ms = (time.perf_counter() - t0) * 1000
        self._labels_cache.clear()
        self.grid_page = 0
        self.result_selected = None
        self.grid_clock.restart()
        self._refresh_rows()
        self._compute_pr_curve()
        if self.rows:
            self.view_mode = "grid"  # show what was found, side by side
        self.info(f"query ran in {self.last_query_ms:.0f} ms: {len(self.rows)} results at delta {self.delta:.3f}")
        return True
