"""Scripted actions (tests, ``--script``): one dict per action, dispatched to the state's methods."""

from __future__ import annotations

from app.state.messages import describe


class ScriptActions:
    """Mixin of :class:`~app.state.browser.BrowserState`."""

    def dispatch(self, action: dict) -> None:
        """Apply one scripted action, e.g. ``{"select": "07_01.bvh"}`` or ``{"mark": 120}``."""
        (name, arg), = action.items() if len(action) == 1 else [(action.get("do"), action.get("arg"))]
        fn = {
            "open": lambda a: self.open_library(a, wait=True),
            "wait_index": lambda a: self.wait_index(),
            "select": lambda a: self.select_path(a) if isinstance(a, str) else self.select(int(a)),
            "seek": lambda a: self.seek(int(a)),
            "range": lambda a: self.set_selection(*a) if a else self.set_selection(None),
            "mark": lambda a: self.mark_new_pose(a),
            "mark_example": lambda a: self.mark_example(int(a[0]), a[1] if len(a) > 1 else None),
            "suggest_poses": lambda a: self.suggest_poses(int(a or 4)),
            "delta": lambda a: self.set_delta(float(a)),
            "suggest_delta": lambda a: self.suggest_delta(),
            "method": lambda a: self.set_method(str(a)),
            "run_query": lambda a: self.run_query(),
            "load_query": lambda a: self.load_query(a),
            "save_query": lambda a: self.save_query(a),
            "export": lambda a: self.export_results(a),
            "open_result": lambda a: self.open_result(int(a)),
            "play": lambda a: setattr(self.clock, "playing", bool(True if a is None else a)),
            "page": lambda a: self.page(int(a)),
            "view": lambda a: setattr(self, "view_mode", "grid" if a == "grid" else "clip"),
            "filter": lambda a: setattr(self, "filter_text", str(a)),
            "drop": lambda a: self.drop([a] if isinstance(a, str) else list(a)),
            "undo": lambda a: self.undo(),
            "redo": lambda a: self.redo(),
            "delete_pose": lambda a: self.delete_pose(int(a)),
            "export_bvh": lambda a: self.export_segments(a),
        }.get(name)
        if fn is None:
            self.error(f"unknown scripted action {name!r}")
            return
        try:
            fn(arg)
        except Exception as exc:  # noqa: BLE001 - a scripted action fails like a click: a message
            self.error(f"action {name}: {describe(exc)}")
