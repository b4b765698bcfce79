"""Query actions: the method's threshold (delta or a scale of the automatic radii), switching method,
Suggest delta, and running the query through the core. Functions of the
:class:`~app.state.browser.BrowserState` (bound there as its methods).

The registry says what the slider is (``Method.slider``). "delta" (the paper's method): the query's
delta. "scale" (the default method): ``delta`` is the result's (robust: the mean per-pose radius), a
run uses the automatic thresholds times ``radius_scale``, and the panel's slider shows that scale
(``session.threshold_value()``, the same before and after a run); ``radius_scale = delta /
result.auto_delta`` is what a saved query holds and the CLI reproduces. A query file with "delta"
fixes every threshold: the slider is then that delta.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from app.state.keyposes import pose_centres, query_features
from app.state.messages import USER_ERRORS, describe
from app.state.session import slider_scales
from app.state.suggestions import best_f1_delta, suggest_delta_from_poses
from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.methods import METHODS as REGISTRY
from mocapsphere_core.query import Query

if TYPE_CHECKING:
    from app.state.browser import BrowserState

#: How long Suggest delta waits for a background delta sweep (evaluation.BACKGROUND_SWEEP_FRAMES).
SWEEP_WAIT_S = 30.0
# The core's method names -> the combo's labels, the default method first (the registry is the one list).
METHODS = {name: m.label + (" (default)" if name == DEFAULT_METHOD else "")
           for name, m in sorted(REGISTRY.items(), key=lambda item: item[0] != DEFAULT_METHOD)}


def refresh_rows(state: BrowserState) -> None:
    """The results' rows at the session's delta."""
    state.results.refresh(state.session.delta, state.session.method)


def set_delta(state: BrowserState, delta: float) -> None:
    """Threshold the kept distances again: cheap, called on every slider move."""
    with state.change("change delta", merge="delta"):
        ss = state.session
        ss.delta = float(max(1e-4, delta))
        if slider_scales(ss.method):
            if ss.robust_delta is not None:
                ss.robust_delta = ss.delta
            elif ss.auto_delta:
                ss.radius_scale = ss.delta / ss.auto_delta
        refresh_rows(state)
        state.dirty = True


def set_threshold(state: BrowserState, value: float) -> None:
    """Move the slider: a scale before any run only sets ``radius_scale`` (the run uses it)."""
    ss = state.session
    value = float(max(1e-4, value))
    if ss.threshold_kind() == "scale" and not ss.auto_delta:
        with state.change("change the radius scale", merge="delta"):
            state.session.radius_scale = value
            state.dirty = True
        return
    set_delta(state, value * ss.auto_delta if ss.threshold_kind() == "scale" and ss.auto_delta else value)


def set_method(state: BrowserState, method: str) -> bool:
    """Switch matcher (a registry name); re-runs the query when one was run."""
    if method not in METHODS:
        state.messages.warn(f"unknown method {method!r}; known: {', '.join(METHODS)}")
        return False
    if method == state.session.method:
        return True
    with state.change(f"method {METHODS[state.session.method]} -> {METHODS[method]}"):
        _switch_method(state, method)
    return True


def _switch_method(state: BrowserState, method: str) -> None:
    ss = state.session
    ran = state.results.result is not None
    if not slider_scales(method):  # a scaled slider is no delta: the paper gets its own delta back
        ss.delta = ss.paper_delta or suggest_delta_from_poses(pose_centres(state)) or ss.delta
    else:
        ss.paper_delta = ss.delta
    ss.method = method
    state.results.clear()
    state.evaluation.pr_curve = None
    ss.auto_delta = None
    state.dirty = True
    state.messages.info(f"method: {METHODS[method]}")
    if ran:
        run(state)


def suggest_delta(state: BrowserState) -> float | None:
    """robust: back to the automatic radii (scale 1). paper: best-F1 delta when labels are known and a
    query ran, else from the poses' own spacing."""
    if slider_scales(state.session.method):
        with state.change("automatic radii"):
            return _reset_radii(state)
    d, how = None, ""
    state.evaluation.wait(SWEEP_WAIT_S)  # a background sweep of a large library: the same answer as later
    if state.evaluation.pr_curve is not None:
        d = best_f1_delta(state.evaluation.pr_curve)
        how = "best F1 against the clip's label"
    if d is None:
        d = suggest_delta_from_poses(pose_centres(state))
        how = "from the spacing of the key poses: half the median distance between different poses"
    if d is None:
        state.messages.warn("mark at least two key poses to suggest delta")
        return None
    state.messages.info(f"suggested delta {d:.3f} ({how})")
    with state.change("Suggest delta"):
        set_delta(state, d)
    return d


def _reset_radii(state: BrowserState) -> float | None:
    ss = state.session
    fixed, ss.robust_delta, ss.radius_scale = ss.robust_delta, None, 1.0
    state.dirty = True
    if fixed is not None and state.results.result is not None:  # the result has uniform radii: run again
        run(state)
    elif ss.auto_delta:
        set_delta(state, ss.auto_delta)
    else:
        state.messages.info("automatic radii: run the query to see them")
        return None
    state.messages.info(f"automatic radii (mean radius {state.session.delta:.3f})")
    return state.session.delta


def build_query(state: BrowserState) -> Query:
    """The core's :class:`Query` of the session (raises ValueError without key poses)."""
    ss = state.session
    if not ss.key_poses or ss.query_clip is None:
        raise ValueError("mark at least one key pose")
    scale = None
    if slider_scales(ss.method):  # automatic thresholds (x radius_scale), or a file's fixed delta
        delta = ss.robust_delta
        if delta is None and ss.radius_scale != 1.0:
            scale = ss.radius_scale
    else:
        delta = ss.delta
    return Query(clip=ss.query_clip, key_poses=[list(kp.frames) for kp in ss.key_poses], delta=delta,
                 method=ss.method, frame_range=state.query_frame_range(), radius_scale=scale)


def run(state: BrowserState) -> bool:
    """Compute the distances once (the expensive step); later delta moves only threshold."""
    lib, ss, res = state.library, state.session, state.results
    if lib.index is None:
        state.messages.warn("no library open")
        return False
    try:
        q = build_query(state)
    except USER_ERRORS as exc:
        state.messages.warn(describe(exc))
        return False
    state.history.seal()  # a slider move after this run is its own undo step
    t0 = time.perf_counter()
    features = query_features(state)
    try:
        result = state.engine(lib.index, q, clip_features=features)
    except Exception as exc:  # noqa: BLE001 - a matcher's bug is a message, the browser goes on
        state.messages.error(f"query failed: {describe(exc)}")
        return False
    res.last_query_ms = (time.perf_counter() - t0) * 1000
    ss.auto_delta = None
    if slider_scales(ss.method):  # the slider starts where the engine put it
        ss.delta = float(result.delta)
        if q.delta is None:
            ss.auto_delta = float(result.auto_delta)
    res.show(result, ss.delta, ss.method)
    index, engine = lib.index, state.engine
    state.evaluation.sweep(ss.query_entry, ss.method, twin=lambda: engine(index, q, clip_features=features))
    if res.rows:
        res.view_mode = "grid"  # show what was found, side by side
    at = (f"radius x{ss.threshold_value():.2f} (mean radius {ss.delta:.3f})"
          if ss.threshold_kind() == "scale" else f"delta {ss.delta:.3f}")
    state.messages.info(f"query ran in {res.last_query_ms:.0f} ms ({ss.method}): {len(res.rows)} results at {at}"
                        + ("" if res.rows else "; nothing matches: raise the threshold"))
    return True
