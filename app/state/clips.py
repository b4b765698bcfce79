"""Clip actions: opening a library entry in the clip view (the query clip keeps its range while another
clip is open), the query range, opening a result. Functions of the
:class:`~app.state.browser.BrowserState` (bound there as its methods)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from app.state.browser import BrowserState


def select(state: BrowserState, entry: int, *, frame: int | None = None,
           segment: tuple[int, int] | None = None) -> bool:
    """Open entry ``entry`` in the clip view (synchronously: one file, tens of ms)."""
    pb, ss = state.playback, state.session
    leaving_query = pb.selected is not None and pb.selected == ss.query_entry
    query_range = pb.selection if leaving_query else ss.query_range
    # the query's own clip gets its range back; any other clip starts without one
    if not pb.open(entry, frame=frame, segment=segment, selection=query_range if entry == ss.query_entry else None):
        return False
    if leaving_query:
        ss.query_range = query_range  # the query clip's range, kept while another clip is open
    return True


def query_frame_range(state: BrowserState) -> tuple[int, int] | None:
    """The query clip's range, also while another clip is open (what a saved query keeps)."""
    pb, ss = state.playback, state.session
    if ss.query_entry is not None and pb.selected == ss.query_entry:
        return pb.selection
    return ss.query_range if ss.query_entry is not None else pb.selection


def select_path(state: BrowserState, path: str) -> bool:
    """Open the motion at ``path`` (relative, absolute or a unique base name)."""
    lib = state.library
    if lib.index is None and lib.indexing:
        state.playback.pending_path = path  # opened as soon as the index is ready
        return False
    i = lib.find_entry(path)
    if i is None:
        state.messages.error(f"{path}: not in the library")
        return False
    return select(state, i)


def set_selection(state: BrowserState, start: int | None, end: int | None = None) -> None:
    """The query clip: inclusive range on the current motion (``None`` clears it)."""
    if state.playback.motion is None:
        return
    with state.change("clear the query range" if start is None else "change the query range", merge="range"):
        state.playback.set_range(start, end)
        if start is not None:
            state.dirty = True


def open_result(state: BrowserState, r: int) -> None:
    """Open result ``r`` in the clip view, looping its first matched segment."""
    res = state.results
    if not 0 <= r < len(res.rows):
        return
    row = res.rows[r]
    res.result_selected = r
    if row.entry >= 0 and select(state, row.entry, segment=row.segment):
        res.view_mode = "clip"
