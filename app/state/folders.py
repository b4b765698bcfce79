"""Folder actions: opening a library (everything of the old folder forgotten), waiting for its index and
what follows when it is ready (the autosave, what was asked for meanwhile); a folder joins the recent
ones as it opens.
Functions of the :class:`~app.state.browser.BrowserState` (bound there as its methods)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

from app.state.recent import remember_library, remembered_options

if TYPE_CHECKING:
    from app.state.browser import BrowserState


def open_library(state: BrowserState, data_dir: str | Path, *, wait: bool = False,
                 options: dict | None = None) -> None:
    """Index ``data_dir`` in the background (cached, incremental); the UI keeps running.

    ``options``: ``build_index`` options (``frame_time``, ``fps_table``, ``skeletons``, ``asf``);
    ``None`` takes the ones remembered for this folder (:mod:`app.state.recent`).
    """
    folder = Path(data_dir).expanduser()
    if not state.library.can_open(folder):
        return
    forget_library(state)
    state.library.open(folder, remembered_options(folder) if options is None else options)
    # Remembered as it opens, not once indexed: a browser quit while a large folder indexes starts
    # with that folder again (a cancelled build writes nothing; the next one re-reads what is new).
    remember_library(folder, state.library.index_options)
    if wait:
        wait_index(state)


def forget_library(state: BrowserState) -> None:
    """Drop everything that belonged to the open folder: its index, clip, query, results, history."""
    if state.session.key_poses:
        state.autosave(force=True)  # the old folder's query stays restorable when it is opened again
    state.library.forget()
    state.playback.forget()
    ss = state.session
    ss.key_poses, ss.query_entry, ss.query_clip, ss.query_range = [], None, None, None
    ss.robust_delta = ss.auto_delta = ss.paper_delta = None
    ss.radius_scale = 1.0
    state.results.forget()
    state.evaluation.pr_curve = None
    state.history.clear()
    state.dirty = False
    state.restored = state.no_restore  # a folder opened again gets its autosaved query back


def wait_index(state: BrowserState, timeout: float = 600.0) -> None:
    t0 = time.time()
    while state.library.indexing and time.time() - t0 < timeout:
        state.library.join(0.05)
        state.update(0.0)


def index_ready(state: BrowserState) -> None:
    """The index just built: bring back the folder's autosaved query, then open what the user asked
    for while indexing ran (it wins over the autosave's clip)."""
    pb = state.playback
    if not state.restored:
        state.restored = True
        state.restore_autosave()
    if pb.pending_select is not None:
        e, f = pb.pending_select
        pb.pending_select = None
        state.select(e, frame=f)
    if pb.pending_path is not None:
        path, pb.pending_path = pb.pending_path, None
        state.select_path(path)
