"""Selection and playback: opening a clip in the clip view, the query range, the clock controls."""

from __future__ import annotations

from app.state.messages import USER_ERRORS, describe


class PlaybackActions:
    """Mixin of :class:`~app.state.browser.BrowserState`: ``selected``, ``motion``, ``clock``, ``selection``."""

    def select(self, entry: int, *, frame: int | None = None, segment: tuple[int, int] | None = None) -> bool:
        """Open entry ``entry`` in the clip view (synchronously: one file, tens of ms)."""
        if self.index is None:
            if self.indexing:
                self._pending_select = (entry, frame)
            return False
        if not 0 <= entry < len(self.index.entries):
            self.error(f"no motion #{entry}")
            return False
        path = self.entry_abs(entry)
        try:
            m = self.motions.load_now(path)
        except USER_ERRORS as exc:
            self.error(f"{path}: {describe(exc)}")
            return False
        if self.selected is not None and self.selected == self.query_entry:
            self.query_range = self.selection  # the query clip's range, kept while another clip is open
        self.selected = entry
        self.motion = m
        n = int(m.positions.shape[0])
        first = int(getattr(m, "first_frame", 0))
        self.clock.reset(n, float(m.frame_time), start=first)
        if segment is not None:
            self.clock.set_range(*segment)
            self.clock.seek(segment[0])
            self.clock.playing = True
        elif frame is not None:
            self.clock.seek(frame)
        # the query's own clip gets its range back; any other clip starts without one
        self.selection = self.query_range if entry == self.query_entry else None
        if self.selection is not None and segment is None:
            self.clock.set_range(*self.selection)
        return True

    def query_frame_range(self) -> tuple[int, int] | None:
        """The query clip's range, also while another clip is open (what a saved query keeps)."""
        if self.query_entry is not None and self.selected == self.query_entry:
            return self.selection
        return self.query_range if self.query_entry is not None else self.selection

    def select_path(self, path: str) -> bool:
        """Open the motion at ``path`` (relative, absolute or a unique base name)."""
        if self.index is None and self.indexing:
            self._pending_path = path  # opened as soon as the index is ready
            return False
        i = self.find_entry(path)
        if i is None:
            self.error(f"{path}: not in the library")
            return False
        return self.select(i)

    def set_selection(self, start: int | None, end: int | None = None) -> None:
        """The query clip: inclusive range on the current motion (``None`` clears it)."""
        if self.motion is None:
            return
        with self.change("clear the query range" if start is None else "change the query range", merge="range"):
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
            self._dirty = True

    def play_toggle(self) -> None:
        self.clock.toggle()

    def step(self, n: int) -> None:
        self.clock.step(n)

    def seek(self, frame: int) -> None:
        self.clock.seek(frame)
