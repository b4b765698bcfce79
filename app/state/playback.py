"""The playback part: the clip view's open motion, its clock and the frame range marked on it. It loads
motions through the library and writes to the shared message log; it knows nothing of the query
(testable alone: tests/test_app_parts.py)."""

from __future__ import annotations

import numpy as np

from app.clock import PlaybackClock
from app.state.library import Library
from app.state.messages import USER_ERRORS, MessageLog, describe
from mocapsphere_core.motion import Motion


class Playback:
    """``selected`` (entry index), ``motion`` (a ``Motion``), ``clock`` (:class:`PlaybackClock`),
    ``selection`` (inclusive frame range on the clip, or ``None``); ``pending_select`` /
    ``pending_path``: what to open once the library's index is ready (asked for while indexing ran);
    ``drag_anchor``: where a range drag on the timeline began."""

    def __init__(self, library: Library, messages: MessageLog):
        self.library = library
        self.messages = messages
        self.selected: int | None = None
        self.motion: Motion | None = None
        self.clock = PlaybackClock()
        self.selection: tuple[int, int] | None = None
        self.pending_select: tuple[int, int | None] | None = None
        self.pending_path: str | None = None
        self.drag_anchor: int | None = None  # the frame a shift-drag on the timeline began at

    def open(self, entry: int, *, frame: int | None = None, segment: tuple[int, int] | None = None,
             selection: tuple[int, int] | None = None) -> bool:
        """Open entry ``entry`` (synchronously: one file, tens of ms) at ``frame``, or looping ``segment``,
        with ``selection`` as its marked range."""
        lib = self.library
        if lib.index is None:
            if lib.indexing:
                self.pending_select = (entry, frame)
            return False
        if not 0 <= entry < len(lib.index.entries):
            self.messages.error(f"no motion #{entry}")
            return False
        path = lib.entry_abs(entry)
        try:
            m = lib.motions.load_now(path)
        except USER_ERRORS as exc:
            self.messages.error(f"{path}: {describe(exc)}")
            return False
        self.selected = entry
        self.motion = m
        self.clock.reset(int(m.positions.shape[0]), float(m.frame_time), start=int(m.first_frame))
        if segment is not None:
            self.clock.set_range(*segment)
            self.clock.seek(segment[0])
            self.clock.playing = True
        elif frame is not None:
            self.clock.seek(frame)
        self.selection = selection
        if selection is not None and segment is None:
            self.clock.set_range(*selection)
        return True

    def set_range(self, start: int | None, end: int | None = None) -> None:
        """The marked range: inclusive, clamped to the clip (``None`` clears it)."""
        if self.motion is None:
            return
        if start is None:
            self.selection = None
            self.clock.clear_range()
            return
        end = start if end is None else end
        a, b = sorted((int(start), int(end)))
        n = self.clock.frames
        a, b = max(0, min(a, n - 1)), max(0, min(b, n - 1))
        self.selection = (a, b)
        self.clock.set_range(a, b)

    def put_range(self, selection: tuple[int, int] | None) -> None:
        """Put back a range recorded earlier on this clip (undo), exactly as it was."""
        self.selection = selection
        if selection is None:
            self.clock.clear_range()
        else:
            self.clock.set_range(*selection)

    def forget(self) -> None:
        """No clip open."""
        self.selected, self.motion, self.selection = None, None, None
        self.pending_select = self.pending_path = None
        self.clock.reset(0, self.clock.frame_time)

    def whole_clip(self) -> tuple[int, int]:
        """The clip's frames after its first (T-pose) frames, inclusive."""
        first = 0 if self.motion is None else int(self.motion.first_frame)
        return first, self.clock.frames - 1

    def features(self) -> np.ndarray | None:
        """``(frames, 24)`` features of the open clip."""
        return None if self.motion is None else np.asarray(self.motion.features)

    def play_toggle(self) -> None:
        self.clock.toggle()

    def step(self, n: int) -> None:
        self.clock.step(n)

    def seek(self, frame: int) -> None:
        self.clock.seek(frame)
