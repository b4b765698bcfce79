"""Playback clocks: plain Python, no GL, driven by the window's frame delta (seconds).

``PlaybackClock`` plays one clip (the clip view's timeline): a frame cursor inside a loop range,
play/pause, speed, stepping, looping.  ``SharedClock`` is the one clock that the side-by-side grid
plays every result from, so tiles stay in step; each tile maps the shared time onto its own
matched segment with :func:`loop_frame`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


def loop_frame(time_s: float, start: int, end: int, frame_time: float) -> int:
    """The frame shown at ``time_s`` when looping the inclusive range ``[start, end]``.

    Each tile of the grid calls this with the shared clock's time and its own segment, so all tiles
    restart from the same instant when their segments have the same length.
    """
    length = max(1, end - start + 1)
    if frame_time <= 0:
        return start
    return start + int(math.floor(time_s / frame_time)) % length


@dataclass
class PlaybackClock:
    """A frame cursor over ``frames`` frames at ``frame_time`` seconds a frame.

    ``range_start``/``range_end`` (inclusive) bound playback; looping wraps inside them, and without
    looping playback stops at the end.  The fractional position ``position`` (in frames) keeps speed
    changes smooth; ``frame`` is the integer frame shown.
    """

    frames: int = 1
    frame_time: float = 1 / 30
    playing: bool = False
    speed: float = 1.0
    loop: bool = True
    position: float = 0.0
    range_start: int = 0
    range_end: int = 0

    def __post_init__(self):
        if self.range_end <= 0:
            self.range_end = max(0, self.frames - 1)

    @property
    def frame(self) -> int:
        return int(self.position)

    def reset(self, frames: int, frame_time: float, start: int = 0) -> None:
        """Point the clock at a new clip, paused at ``start``, playing the whole clip."""
        self.frames = max(1, int(frames))
        self.frame_time = float(frame_time) if frame_time > 0 else 1 / 30
        self.range_start, self.range_end = 0, self.frames - 1
        self.position = float(min(max(start, 0), self.frames - 1))
        self.playing = False

    def set_range(self, start: int, end: int) -> None:
        """Limit playback to ``[start, end]`` (clamped, ordered); the cursor is moved inside."""
        a, b = sorted((int(start), int(end)))
        a = min(max(a, 0), self.frames - 1)
        b = min(max(b, 0), self.frames - 1)
        self.range_start, self.range_end = a, b
        if not a <= self.position <= b + 0.999:
            self.position = float(a)

    def clear_range(self) -> None:
        self.range_start, self.range_end = 0, self.frames - 1

    def seek(self, frame: float) -> None:
        """Jump to ``frame`` (clamped to the clip, not the range, so scrubbing reaches every frame)."""
        self.position = float(min(max(frame, 0), self.frames - 1))

    def step(self, n: int = 1) -> None:
        """Move ``n`` whole frames (pauses playback, as every player does on a frame step)."""
        self.playing = False
        self.seek(self.frame + n)

    def toggle(self) -> None:
        if not self.playing and not self.loop and self.frame >= self.range_end:
            self.position = float(self.range_start)  # play again from the start once finished
        self.playing = not self.playing

    def advance(self, dt: float) -> None:
        """Advance by ``dt`` seconds of wall time when playing."""
        if not self.playing or dt <= 0:
            return
        pos = self.position + dt * self.speed / self.frame_time
        lo, hi = self.range_start, self.range_end
        length = hi - lo + 1
        if pos < lo:  # a cursor left of the range (after scrubbing) jumps in
            pos = float(lo)
        if pos >= hi + 1:
            if self.loop and length > 0:
                pos = lo + (pos - lo) % length
            else:
                pos = float(hi)
                self.playing = False
        self.position = pos


@dataclass
class SharedClock:
    """One time line in seconds for every tile of the side-by-side grid."""

    time: float = 0.0
    playing: bool = True
    speed: float = 1.0

    def advance(self, dt: float) -> None:
        if self.playing and dt > 0:
            self.time += dt * self.speed

    def restart(self) -> None:
        self.time = 0.0

    def frame_for(self, start: int, end: int, frame_time: float) -> int:
        return loop_frame(self.time, start, end, frame_time)
