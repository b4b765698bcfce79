"""Scripted actions (tests, ``--script``): one dict per action, dispatched to the state's actions and
parts; an action of the :class:`~app.state.browser.BrowserState` (bound there as its method)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.state import query
from app.state.messages import describe

if TYPE_CHECKING:
    from app.state.browser import BrowserState


def dispatch(state: BrowserState, action: dict) -> None:
    """Apply one scripted action, e.g. ``{"select": "07_01.bvh"}`` or ``{"mark": 120}``."""
    (name, arg), = action.items() if len(action) == 1 else [(action.get("do"), action.get("arg"))]
    s, pb, res = state, state.playback, state.results

    def set_view(a) -> None:
        res.view_mode = "grid" if a == "grid" else "clip"

    def set_filter(a) -> None:
        state.library.filter_text = str(a)

    def play(a) -> None:
        pb.clock.playing = bool(True if a is None else a)

    fn = {
        "open": lambda a: s.open_library(a, wait=True),
        "wait_index": lambda a: s.wait_index(),
        "select": lambda a: s.select_path(a) if isinstance(a, str) else s.select(int(a)),
        "seek": lambda a: pb.seek(int(a)),
        "range": lambda a: s.set_selection(*a) if a else s.set_selection(None),
        "mark": lambda a: s.mark_new_pose(a),
        "mark_example": lambda a: s.mark_example(int(a[0]), a[1] if len(a) > 1 else None),
        "suggest_poses": lambda a: s.suggest_poses(int(a or 4)),
        "delta": lambda a: s.set_delta(float(a)),
        "suggest_delta": lambda a: s.suggest_delta(),
        "method": lambda a: s.set_method(str(a)),
        "run_query": lambda a: s.run_query(),
        "load_query": lambda a: s.load_query(a),
        "save_query": lambda a: s.save_query(a),
        "export": lambda a: s.export_results(a),
        "open_result": lambda a: s.open_result(int(a)),
        "play": play,
        "page": lambda a: res.page(int(a)),
        "view": set_view,
        "filter": set_filter,
        "drop": lambda a: s.drop([a] if isinstance(a, str) else list(a)),
        "undo": lambda a: s.undo(),
        "redo": lambda a: s.redo(),
        "delete_pose": lambda a: s.delete_pose(int(a)),
        "export_bvh": lambda a: s.export_segments(a),
    }.get(str(name))
    if fn is None:
        state.messages.error(f"unknown scripted action {name!r}")
        return
    try:
        fn(arg)
        query.finish(state)  # an action that started a query on a thread (a method switch) lands first
    except Exception as exc:  # noqa: BLE001 - a scripted action fails like a click: a message
        state.messages.error(f"action {name}: {describe(exc)}")
