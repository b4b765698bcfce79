"""Several motions side by side: grid layout, cameras and one shared clock.

:func:`playback_views` turns N :class:`~app.render.tracks.Track`, N cameras and one time in seconds
into the :class:`View` list that ``SkeletonRenderer.draw`` takes; the browser calls it every frame.
"""

from __future__ import annotations

import math
from typing import Sequence

from .camera import OrbitCamera
from .skeleton_renderer import View
from .tracks import Track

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
