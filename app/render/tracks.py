"""A :class:`Track`: one motion ready to draw (positions normalised to skeleton heights), its colour,
matched segment and key frames. Frozen: a caller that wants another colour or segment makes a new
one with ``dataclasses.replace`` (the positions array is shared, not copied)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .skeleton_renderer import Figure
from .skeleton import Skeleton, normalise, skeleton_color, skeleton_height

HIGHLIGHT = np.array([1.0, 0.78, 0.10])   # matched-segment tint
KEY_WEIGHT = 1.3                            # key-pose figures are drawn heavier


@dataclass(frozen=True)
class Track:
    """A motion to draw.

    positions: ``(frames, joints, 3)`` drawing units (see ``skeleton.normalise``).
    segment: inclusive ``(start, end)`` frames of a matched segment, or None.
    key_frames: frames of the query's key poses (marked heavier, labelled in strips).
    """

    positions: np.ndarray
    skeleton: Skeleton
    color: np.ndarray
    frame_time: float = 1 / 120
    segment: tuple[int, int] | None = None
    key_frames: Sequence[int] = ()
    first_frame: int = 0
    label: str = ""

    @classmethod
    def from_positions(cls, positions, parents, side=None, *, color_index=0, height=None, root: int = 0,
                       **kw) -> "Track":
        """From file-unit positions ``(frames, joints, 3)``; the rest pose is frame 0.
        ``root``: the body's root joint (see ``Skeleton``); only it and its descendants are drawn,
        set the ground and scale, and the camera follows it."""
        positions = np.asarray(positions, float)
        sk = Skeleton.build(parents, side, positions[0], root=root)
        return cls(normalise(positions, height, root=sk.root, joints=sk.body), sk, skeleton_color(color_index), **kw)

    @classmethod
    def from_motion(cls, motion, *, color_index=0, **kw) -> "Track":
        """From a ``mocapsphere_core.motion.Motion`` (units normalised by its own height), rooted at
        ``motion.roles.root`` (the pelvis, also where a BVH ROOT sits above it)."""
        first = int(motion.first_frame)
        pos = np.asarray(motion.positions, float)
        root = int(motion.roles.root)
        body = Skeleton.build(motion.bvh.hierarchy.parents, root=root).body
        height = skeleton_height((pos[first:] if len(pos) > first else pos)[:, body])
        kw.setdefault("label", str(getattr(motion, "path", "")))
        return cls.from_positions(pos, motion.bvh.hierarchy.parents, motion.roles.side,
                                  color_index=color_index, height=height, root=root,
                                  frame_time=float(motion.frame_time), first_frame=first, **kw)

    @property
    def frames(self) -> int:
        return len(self.positions)

    @property
    def root(self) -> int:
        """The body's root joint index (``skeleton.root``)."""
        return int(self.skeleton.root)

    def root_at(self, frame: int) -> np.ndarray:
        """``(3,)`` position of the body's root at ``frame`` (what cameras follow and frame)."""
        return self.positions[int(frame), self.root]

    def body_positions(self, frames=slice(None)) -> np.ndarray:
        """``(frames, body joints, 3)``: only the drawn joints (no reference joint on the floor)."""
        return self.positions[frames][:, self.skeleton.body]

    def frame_at(self, time_s: float) -> int:
        """Frame shown at ``time_s`` on the shared clock: loops the segment (or the clip)."""
        s, e = self.segment if self.segment else (self.first_frame, self.frames - 1)
        n = max(1, e - s + 1)
        return s + int(math.floor(max(time_s, 0.0) / self.frame_time)) % n

    def figure(self, frame: int, *, highlight: bool = True, **kw) -> Figure:
        """Pose ``frame`` as a Figure: tinted inside the matched segment, heavier on a key pose."""
        frame = int(np.clip(frame, 0, self.frames - 1))
        in_seg = self.segment is not None and self.segment[0] <= frame <= self.segment[1]
        kw.setdefault("tint", HIGHLIGHT if (highlight and in_seg) else None)
        kw.setdefault("tint_amount", 0.25)
        kw.setdefault("weight", KEY_WEIGHT if frame in set(self.key_frames) else 1.0)
        return Figure(self.positions[frame], self.skeleton, self.color, **kw)

    def near_key(self, frame: int, window_s: float = 0.1) -> bool:
        """True when ``frame`` is within ``window_s`` seconds of a key-pose frame (so a mark stays
        visible during playback instead of flashing for one frame)."""
        w = window_s / self.frame_time
        return any(abs(frame - k) <= w for k in self.key_frames)
