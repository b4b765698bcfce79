"""Files and folders dropped on the window (GLFW's drop callback; ``{"drop": [...]}`` in scripts): an
action of the :class:`~app.state.browser.BrowserState` (bound there as its method)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from app.state.browser import BrowserState

MOTION_SUFFIXES = (".bvh", ".amc", ".bvh.gz", ".amc.gz")


def drop(state: BrowserState, paths) -> None:
    """A folder opens as the library; a motion file is selected (its folder opened first when it is
    not in the library); a ``.json`` file is loaded as a query. Several paths: each in turn."""
    for raw in paths:
        p = Path(raw).expanduser()
        name = p.name.lower()
        if p.is_dir():
            state.open_library(p)
        elif name.endswith(".json"):
            state.load_query(p)
        elif name.endswith(MOTION_SUFFIXES):
            entry = state.library.entry_at(p)
            if entry is not None:
                state.select(entry)
                state.results.view_mode = "clip"
            else:  # open its folder, then the file once the index is ready
                state.open_library(p.parent)
                if state.library.indexing:
                    state.playback.pending_path = str(p.resolve())
        elif p.exists():
            state.messages.warn(f"{p}: drop a folder, a .bvh/.amc file or a query .json")
        else:
            state.messages.error(f"{p}: dropped path not found")
