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
from typing import TYPE_CHECKING, Any, Callable

from app.state.keyposes import pose_centres, query_features
from app.state.messages import USER_ERRORS, describe
from app.state.background import Task
from app.state.evaluation import BACKGROUND_SWEEP_FRAMES
from app.state.session import slider_scales
from app.state.suggestions import best_f1_delta, suggest_delta_from_poses
from mocapsphere_core.methods import DEFAULT_METHOD
from mocapsphere_core.methods import METHODS as REGISTRY
from mocapsphere_core.query import Query

if TYPE_CHECKING:
    from app.state.browser import BrowserState

#: How long Suggest delta waits for a background delta sweep (evaluation.BACKGROUND_SWEEP_FRAMES).
SWEEP_WAIT_S = 30.0
#: Above this many library frames, a query the user runs (Enter, the Run button: :func:`run_soon`)
#: computes on a thread and lands through ``BrowserState.update``: at 4.1M frames it held the UI thread
#: 0.40-0.87 s (the walk queries). Scripts, method switches and loaded query files run it inline (their
#: next step reads its result). The same size as the delta sweep's, for the same reason.
BACKGROUND_QUERY_FRAMES = BACKGROUND_SWEEP_FRAMES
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
    ran = state.results.result is not None or state.query_job is not None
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
        run_soon(state)  # on a large library on a thread: the undo step holds the state before it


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
        run_soon(state)
        if state.query_job is not None:  # a large library: the radii come with the result
            state.messages.info("automatic radii: the query runs again with them")
            return None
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


class QueryJob(Task):
    """A query computing on a thread (:func:`run_soon`): what it was started with, and once ``done``
    is set its ``value`` (the result) or ``error`` and how long the engine took (``ms``)."""

    def __init__(self, query: Query, index: Any, features: Any, engine: Callable[..., Any]):
        self.query, self.index, self.features, self.ms = query, index, features, 0.0
        super().__init__(lambda: self._compute(engine), name="query")

    def _compute(self, engine: Callable[..., Any]) -> Any:
        t0 = time.perf_counter()
        result = engine(self.index, self.query, clip_features=self.features)
        self.ms = (time.perf_counter() - t0) * 1000  # what "query ran in" says, as for an inline run
        # The matches at the delta the panel will show: the verified method's time-warped check of
        # every retrieved motion (kept by the result) runs here too, not on the UI thread as it lands
        # (at 4.1M frames a walk's 1,728 matches took 260-370 ms there).
        result.at_delta(float(result.delta))
        return result


def _prepare(state: BrowserState) -> tuple[Query, Any] | None:
    """``(query, clip features)`` of the session, or None (with a message) when none can run."""
    if state.library.index is None:
        state.messages.warn("no library open")
        return None
    try:
        q = build_query(state)
    except USER_ERRORS as exc:
        state.messages.warn(describe(exc))
        return None
    state.history.seal()  # a slider move after this run is its own undo step
    return q, query_features(state)


def run(state: BrowserState) -> bool:
    """Compute the distances once (the expensive step); later delta moves only threshold."""
    prepared = _prepare(state)
    if prepared is None:
        return False
    q, features = prepared
    index = state.library.index
    t0 = time.perf_counter()
    try:
        result = state.engine(index, q, clip_features=features)
    except Exception as exc:  # noqa: BLE001 - a matcher's bug is a message, the browser goes on
        state.messages.error(f"query failed: {describe(exc)}")
        return False
    _show(state, q, result, (time.perf_counter() - t0) * 1000)
    return True


def run_soon(state: BrowserState) -> bool:
    """:func:`run`, on a thread for a library of more than :data:`BACKGROUND_QUERY_FRAMES` frames (the
    result lands through :func:`poll`; the browser goes on drawing meanwhile). True when the query ran
    or started. The same query while one runs starts nothing; another one (a method switched meanwhile)
    takes its place: the one running is left to finish unseen."""
    lib = state.library
    if lib.index is None or lib.index.total_frames <= BACKGROUND_QUERY_FRAMES:
        return run(state)
    running = state.query_job
    if running is not None and not running.done.is_set():
        try:
            same = build_query(state) == running.query and lib.index is running.index
        except USER_ERRORS:
            same = False
        if same:
            state.messages.info("a query is still running")
            return False
    prepared = _prepare(state)
    if prepared is None:
        return False
    state.query_job = QueryJob(prepared[0], lib.index, prepared[1], state.engine)
    return True


def finish(state: BrowserState, timeout: float = 600.0) -> None:
    """Wait for a query on a thread and show it now: a script's next action reads its result."""
    job = state.query_job
    if job is not None:
        job.done.wait(timeout)
        poll(state)


def poll(state: BrowserState) -> None:
    """Show a background query's result once it is done (called once per frame). A result whose query
    no longer is the session's (key poses, range, threshold or method edited meanwhile) or whose
    library is no longer open is dropped with a message: it answers another question."""
    job = state.query_job
    if job is None or not job.done.is_set():
        return
    state.query_job = None
    if job.error is not None:
        state.messages.error(f"query failed: {describe(job.error)}")
        return
    try:
        current = build_query(state)
    except USER_ERRORS:
        current = None
    if current != job.query or state.library.index is not job.index:
        state.messages.info("the query changed while it ran; its result was dropped (run it again)")
        return
    _show(state, job.query, job.value, job.ms)


def _show(state: BrowserState, q: Query, result, ms: float) -> None:
    """Put a finished query's result on screen: the slider, the rows, the delta sweep, the message."""
    ss, res = state.session, state.results
    res.last_query_ms = ms
    ss.auto_delta = None
    if slider_scales(ss.method):  # the slider starts where the engine put it
        ss.delta = float(result.delta)
        if q.delta is None:
            ss.auto_delta = float(result.auto_delta)
    res.show(result, ss.delta, ss.method)
    state.evaluation.sweep(ss.query_entry, ss.method)
    if res.rows:
        res.view_mode = "grid"  # show what was found, side by side
    at = (f"radius x{ss.threshold_value():.2f} (mean radius {ss.delta:.3f})"
          if ss.threshold_kind() == "scale" else f"delta {ss.delta:.3f}")
    state.messages.info(f"query ran in {res.last_query_ms:.0f} ms ({ss.method}): {len(res.rows)} results at {at}"
                        + ("" if res.rows else "; nothing matches: raise the threshold"))
