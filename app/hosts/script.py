"""Scripted actions (tests, ``--script``), applied one per frame so the UI draws in between."""

from __future__ import annotations

from pathlib import Path

from app.state.validate import read_json


class Script:
    """A list of one-key actions: :meth:`BrowserState.dispatch` names, plus host-level ones
    ``{"frames": n}`` (let n frames pass), ``{"view": "grid"}``, ``{"screenshot": path}``,
    ``{"contact_sheet": path}`` and ``{"drop": [paths]}`` (through the host's drop callback)."""

    def __init__(self, actions: list[dict]):
        self.actions = list(actions)
        self.wait = 0

    def step(self, host) -> bool:
        """Apply the next action; False when none are left."""
        if self.wait > 0:
            self.wait -= 1
            return True
        if not self.actions:
            return False
        a = self.actions.pop(0)
        key = next(iter(a))
        if key == "frames":
            self.wait = int(a[key])
        elif key == "view":
            host.ui.view_mode = str(a[key])
        elif key == "screenshot":
            host.pending_screenshot = str(a[key])
        elif key == "contact_sheet":
            host.ui.request_contact_sheet = str(a[key])
        elif key == "grid_video":
            host.ui.request_grid_video = str(a[key])
        elif key == "drop":
            host.drop([a[key]] if isinstance(a[key], str) else list(a[key]))
        else:
            host.state.dispatch(a)
        return True


def load_script(path: str | Path) -> list[dict]:
    """The actions of a ``--script`` file (a regular file, size-capped: a FIFO never hangs the browser)."""
    data = read_json(path)
    if not isinstance(data, list) or not all(isinstance(a, dict) and a for a in data):
        raise ValueError(f"{path}: a script is a JSON list of one-key objects")
    return data
