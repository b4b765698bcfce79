"""Several motions side by side: grid layout, per-motion tracks and one shared clock.

A :class:`Track` is a motion ready to draw (positions normalised to skeleton heights).
:func:`playback_views` turns N tracks, N cameras and one time in seconds into the
:class:`View` list that ``SkeletonRenderer.draw`` takes; the browser calls it every frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .camera import OrbitCamera
from .scene import Figure, View
from .skeleton import Skeleton, normalise, skeleton_color, skeleton_height

HIGHLIGHT = np.array([1.0, 0.78, 0.10])   # matched-segment tint
KEY_WEIGHT = 1.3                            # key-pose figures are drawn heavier


@dataclass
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
        first = int(getattr(motion, "first_frame", 0))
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


def grid_shape(n: int, aspect: float = 1.6) -> tuple[int, int]:
    """``(cols, rows)`` for n tiles, near-square tiles in a frame of ``aspect`` (w/h)."""
    if n <= 0:
        return (1, 1)
    cols = max(1, round(math.sqrt(n * aspect / 1.25)))
    cols = min(cols, n)
    return cols, math.ceil(n / cols)


def grid_rects(n: int, size: tuple[int, int], cols: int | None = None, gap: int = 2,
               top: int = 0) -> list[tuple[int, int, int, int]]:
    """Viewport rects (x, y, w, h), GL convention (y up), tile 0 at the top left, row-major.

    ``top`` reserves pixels at the top of the frame (a title bar)."""
    w, h = size
    if cols is None:
        cols, rows = grid_shape(n, w / max(h - top, 1))
    else:
        rows = math.ceil(n / cols)
    tw = (w - gap * (cols - 1)) // cols
    th = (h - top - gap * (rows - 1)) // rows
    rects = []
    for i in range(n):
        r, c = divmod(i, cols)
        x = c * (tw + gap)
        y = h - top - (r + 1) * th - r * gap
        rects.append((x, y, tw, th))
    return rects


def reset_camera(track: Track, frame: int, rect, camera: OrbitCamera | None = None) -> OrbitCamera:
    """'Reset view': frame the figure at ``frame`` by its height (same fill for every motion)."""
    cam = camera or OrbitCamera()
    cam.frame_figure(track.root_at(frame), rect[2] / max(rect[3], 1))
    return cam


def track_view(track: Track, frame: int, rect, camera: OrbitCamera, *, follow_root: bool = True,
               highlight: bool = True) -> View:
    """The View of ``track`` at ``frame``: tinted inside its matched segment (if ``highlight``),
    a ground ring under the root near a key-pose frame; the camera follows the root if asked."""
    root = track.root_at(frame)
    if follow_root:
        camera.follow(root)
    marker = (float(root[0]), float(root[2])) if track.near_key(frame) else None
    return View(rect, camera, [track.figure(frame, highlight=highlight)], marker=marker)


def frame_motion(track: Track, rect, camera: OrbitCamera | None = None, frames: slice | None = None) -> OrbitCamera:
    """'Reset view' for a whole clip (or ``frames``): fit every pose of it, keeping yaw/pitch."""
    cam = camera or OrbitCamera()
    p = track.body_positions(frames or slice(track.first_frame, None)).reshape(-1, 3)
    lo, hi = p.min(0), p.max(0)
    lo[1] = 0.0
    cam.frame_bounds(lo - 0.05, hi + 0.05, rect[2] / max(rect[3], 1))
    return cam


def playback_views(tracks: Sequence[Track], time_s: float, rects, cameras: Sequence[OrbitCamera],
                   *, follow_root: bool = True, highlight: bool = True) -> list[View]:
    """One View per track at shared clock time ``time_s`` (each loops its segment)."""
    return [track_view(tr, tr.frame_at(time_s), rect, cam, follow_root=follow_root, highlight=highlight)
            for tr, rect, cam in zip(tracks, rects, cameras)]
