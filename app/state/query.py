"""The query: delta (threshold of the kept distances) and running the query through the core."""

from __future__ import annotations

import time

from mocapsphere_core.methods import DEFAULT_METHOD, METHODS as REGISTRY

from app.state.messages import describe
from app.state.suggestions import best_f1_delta, suggest_delta_from_poses

# The core's method names -> the combo's labels, the default method first (the registry is the one list).
METHODS = {name: m.label + (" (default)" if name == DEFAULT_METHOD else "")
           for name, m in sorted(REGISTRY.items(), key=lambda item: item[0] != DEFAULT_METHOD)}


def slider_scales(method: str) -> bool:
    """True when ``method``'s slider scales its automatic thresholds (the query file's
    ``radius_scale``); False when the slider is its delta itself (the paper's method)."""
    m = REGISTRY.get(method)
    return m is not None and m.slider == "scale"


class QueryActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``delta``, ``method``, ``radius_scale``,
    ``result``, ``last_query_ms``.

    The registry says what the slider is (``Method.slider``). "delta" (the paper's method): the slider is
    the query's delta. "scale" (the default method): it is the result's ``delta`` (robust: the mean
    per-pose radius); a run uses the automatic thresholds times ``radius_scale`` and puts the slider on
    the result's ``delta``; moving it sets ``radius_scale = slider / result.auto_delta`` (what a saved
    query holds, and what the CLI reproduces). A query file with "delta" keeps that: the slider is then
    that delta.
    """

    def set_delta(self, delta: float) -> None:
        """Threshold the kept distances again: cheap, called on every slider move."""
        self.delta = float(max(1e-4, delta))
        if slider_scales(self.method):
            if self.robust_delta is not None:
                self.robust_delta = self.delta
            elif self._auto_delta:
                self.radius_scale = self.delta / self._auto_delta
        self._refresh_rows()
        self._dirty = True

    def set_method(self, method: str) -> bool:
        """Switch matcher (a registry name); re-runs the query when one was run."""
        if method not in METHODS:
            self.warn(f"unknown method {method!r}; known: {', '.join(METHODS)}")
            return False
        if method == self.method:
            return True
        ran = self.result is not None
        if not slider_scales(method):  # a scaled slider is no delta: the paper gets its own delta back
            self.delta = self._paper_delta or suggest_delta_from_poses(self.pose_centres()) or self.delta
        else:
            self._paper_delta = self.delta
        self.method = method
        self.result, self.rows, self.pr_curve, self._auto_delta = None, [], None, None
        self._dirty = True
        self.info(f"method: {METHODS[method]}")
        if ran:
            self.run_query()
        return True

    def suggest_delta(self) -> float | None:
        """A scaling method: back to the automatic thresholds (scale 1). The paper's: best-F1 delta when
        labels are known and a query ran, else from the poses' own spacing."""
        if slider_scales(self.method):
            return self._reset_radii()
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

    def _reset_radii(self) -> float | None:
        fixed, self.robust_delta, self.radius_scale = self.robust_delta, None, 1.0
        self._dirty = True
        if fixed is not None and self.result is not None:  # the result has uniform radii: run again
            self.run_query()
        elif self._auto_delta:
            self.set_delta(self._auto_delta)
        else:
            self.info("automatic radii: run the query to see them")
            return None
        self.info(f"automatic radii (mean radius {self.delta:.3f})")
        return self.delta

    # -- running the query -------------------------------------------------------------------

    def build_query(self):
        if not self.key_poses or self.query_clip is None:
            raise ValueError("mark at least one key pose")
        extra = {}
        if slider_scales(self.method):  # automatic thresholds (x radius_scale), or a file's fixed delta
            delta = self.robust_delta
            if delta is None and self.radius_scale != 1.0:
                extra["radius_scale"] = self.radius_scale
        else:
            delta = self.delta
        return self.core.make_query(
            clip=self.query_clip,
            key_poses=[list(kp.frames) for kp in self.key_poses],
            delta=delta,
            method=self.method,
            frame_range=tuple(self.selection) if self.selection and self.selected == self.query_entry else None,
            **extra,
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
        self._auto_delta = None
        mean = getattr(self.result, "delta", None)
        if slider_scales(self.method) and mean is not None:  # the slider starts where the engine put it
            self.delta = float(mean)
            if q.delta is None:
                auto = getattr(self.result, "auto_delta", None)
                self._auto_delta = float(auto) if auto else self.delta / float(getattr(q, "radius_scale", None) or 1.0)
        self._labels_cache.clear()
        self.grid_page = 0
        self.result_selected = None
        self.grid_clock.restart()
        self._refresh_rows()
        self._compute_pr_curve()
        if self.rows:
            self.view_mode = "grid"  # show what was found, side by side
        at = "threshold" if slider_scales(self.method) else "delta"
        self.info(f"query ran in {self.last_query_ms:.0f} ms ({self.method}): {len(self.rows)} results "
                  f"at {at} {self.delta:.3f}")
        return True
