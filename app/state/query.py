"""The query: delta (threshold of the kept distances) and running the query through the core."""

from __future__ import annotations

import time

from app.state.messages import USER_ERRORS, describe
from app.state.suggestions import best_f1_delta, suggest_delta_from_poses
from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.methods import METHODS as REGISTRY

from app.state.session import slider_scales  # noqa: F401 - re-exported: persistence and panels use it here

# The core's method names -> the combo's labels, the default method first (the registry is the one list).
METHODS = {name: m.label + (" (default)" if name == DEFAULT_METHOD else "")
           for name, m in sorted(REGISTRY.items(), key=lambda item: item[0] != DEFAULT_METHOD)}


class QueryActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``delta``, ``method``, ``radius_scale``,
    ``result``, ``last_query_ms``.

    The registry says what the slider is (``Method.slider``). "delta" (the paper's method): the query's
    delta. "scale" (the default method): ``delta`` is the result's (robust: the mean per-pose radius), a
    run uses the automatic thresholds times ``radius_scale``, and the panel's slider shows that scale
    (:meth:`threshold_value`, the same before and after a run); ``radius_scale = delta / result.auto_delta``
    is what a saved query holds and the CLI reproduces. A query file with "delta" fixes every threshold:
    the slider is then that delta.
    """

    def set_delta(self, delta: float) -> None:
        """Threshold the kept distances again: cheap, called on every slider move."""
        with self.change("change delta", merge="delta"):
            self.delta = float(max(1e-4, delta))
            if slider_scales(self.method):
                if self.robust_delta is not None:
                    self.robust_delta = self.delta
                elif self._auto_delta:
                    self.radius_scale = self.delta / self._auto_delta
            self._refresh_rows()
            self._dirty = True

    # -- the method's threshold parameter (what the Query panel's slider shows) -------------

    def threshold_kind(self) -> str:
        return self.session.threshold_kind()

    def threshold_value(self) -> float:
        return self.session.threshold_value()

    def set_threshold(self, value: float) -> None:
        """Move the slider: a scale before any run only sets ``radius_scale`` (the run uses it)."""
        value = float(max(1e-4, value))
        if self.threshold_kind() == "scale" and not self._auto_delta:
            with self.change("change the radius scale", merge="delta"):
                self.radius_scale = value
                self._dirty = True
            return
        self.set_delta(value * self._auto_delta if self.threshold_kind() == "scale" else value)

    def pose_radii(self):
        """``(p,)`` the radius of each pose at the current threshold, or None (no run, or one radius)."""
        at = getattr(self.result, "radii_at", None)
        if at is None:
            return None
        try:
            return at(self.delta)
        except Exception:  # noqa: BLE001 - a result without per-pose radii
            return None

    def set_method(self, method: str) -> bool:
        """Switch matcher (a registry name); re-runs the query when one was run."""
        if method not in METHODS:
            self.warn(f"unknown method {method!r}; known: {', '.join(METHODS)}")
            return False
        if method == self.method:
            return True
        with self.change(f"method {METHODS[self.method]} -> {METHODS[method]}"):
            self._switch_method(method)
        return True

    def _switch_method(self, method: str) -> None:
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

    def suggest_delta(self) -> float | None:
        """robust: back to the automatic radii (scale 1). paper: best-F1 delta when labels are known and a
        query ran, else from the poses' own spacing."""
        if slider_scales(self.method):
            with self.change("automatic radii"):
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
        with self.change("Suggest delta"):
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
            frame_range=tuple(self.query_frame_range()) if self.query_frame_range() else None,
            **extra,
        )

    def run_query(self) -> bool:
        """Compute the distances once (the expensive step); later delta moves only threshold."""
        if self.index is None:
            self.warn("no library open")
            return False
        try:
            q = self.build_query()
        except USER_ERRORS as exc:
            self.warn(describe(exc))
            return False
        self.history.seal()  # a slider move after this run is its own undo step
        t0 = time.perf_counter()
        try:
            feats = self._query_features()
            self.result = self.core.run_query(self.index, q, clip_features=feats)
        except Exception as exc:  # noqa: BLE001 - a matcher's bug is a message, the browser goes on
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
        at = (f"radius x{self.threshold_value():.2f} (mean radius {self.delta:.3f})"
              if self.threshold_kind() == "scale" else f"delta {self.delta:.3f}")
        self.info(f"query ran in {self.last_query_ms:.0f} ms ({self.method}): {len(self.rows)} results at {at}"
                  + ("" if self.rows else "; nothing matches: raise the threshold"))
        return True
