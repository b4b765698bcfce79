"""The browser's 3D content, drawn with ``app.render`` on whatever moderngl context the window has.

``BrowserScene`` turns :class:`app.state.BrowserState` into renderer ``View`` lists: the clip view (one
figure, camera following the root), the side-by-side grid (one tile per result, looping its matched
segment on the shared clock), and small offscreen images for the key-pose thumbnails and the filmstrip
that ImGui shows with ``imgui.image``.  No skeleton GL drawing of its own: that is the renderer's job.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import moderngl
import numpy as np

from app.render.camera import OrbitCamera
from app.render.context import OffscreenTarget
from app.render.filmstrip import filmstrip, sample_frames
from app.render.skeleton_renderer import SkeletonRenderer, View
from app.render.skeleton import skeleton_color
from app.render.tracks import Track
from app.render.viewports import grid_rects

# Pose k's colour (1-based; 0 = uncovered is left blank): the same in timeline ticks, strips, thumbnails.
POSE_COLORS = np.array([
    [0.12, 0.47, 0.71], [0.89, 0.40, 0.10], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16],
    [0.58, 0.40, 0.74], [0.55, 0.34, 0.29], [0.89, 0.47, 0.76], [0.74, 0.74, 0.13],
    [0.09, 0.75, 0.81], [0.50, 0.50, 0.50],
])


def pose_color(k: int) -> tuple[float, float, float]:
    """RGB of pose ``k`` (1-based)."""
    r, g, b = (float(c) for c in POSE_COLORS[(k - 1) % len(POSE_COLORS)])
    return r, g, b


@dataclass
class Tile:
    """One grid tile as drawn: screen rect (x, y, w, h from the top left), result row, frame."""

    rect: tuple[float, float, float, float]
    row: int
    frame: int | None  # None while the motion loads


class BrowserScene:
    """Draws the clip view and the results grid; caches tracks per motion and small images."""

    THUMB = (96, 96)

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.renderer = SkeletonRenderer(ctx)
        self.camera = OrbitCamera()
        self.follow_root = True
        self._camera_for: object = None
        self._tracks: dict[int, tuple[object, Track]] = {}
        self._thumbs: dict[tuple, OffscreenTarget] = {}
        self._strip: tuple[tuple, OffscreenTarget] | None = None
        self.grid_cameras = [OrbitCamera() for _ in range(16)]
        self._extent: dict[tuple, tuple[float, float]] = {}

    # -- tracks ------------------------------------------------------------------------------

    def track(self, motion, color_index: int = 0, *, segment: tuple[int, int] | None = None,
              key_frames=()) -> Track:
        """A fresh (frozen) :class:`Track` of ``motion`` in colour ``color_index`` with this call's
        ``segment`` (clamped to the clip) and ``key_frames``: the positions are converted once per motion
        and shared."""
        key = id(motion)
        hit = self._tracks.get(key)
        if hit is None or hit[0] is not motion:
            if len(self._tracks) > 48:
                self._tracks.clear()
                self._extent.clear()
            hit = (motion, Track.from_motion(motion))
            self._tracks[key] = hit
        if segment is not None:
            n = hit[1].frames
            segment = (min(int(segment[0]), n - 1), min(int(segment[1]), n - 1))
        return replace(hit[1], color=skeleton_color(color_index), segment=segment, key_frames=tuple(key_frames))

    # -- clip view ---------------------------------------------------------------------------

    def clip_view(self, state, rect_gl: tuple[int, int, int, int]) -> list[View]:
        """The selected motion at the clock's frame; key-pose frames heavier."""
        m = state.playback.motion
        if m is None:
            return [View(rect_gl, self.camera, [])]
        on_query = state.session.query_entry == state.playback.selected
        keys = [f for f, _ in state.session.key_frames()] if on_query else ()
        tr = self.track(m, segment=state.playback.selection, key_frames=keys)
        f = min(state.playback.clock.frame, tr.frames - 1)
        if self._camera_for is not m:  # a new clip: frame the figure once, then the user orbits
            self._camera_for = m
            self.camera.frame_figure(tr.root_at(f), rect_gl[2] / max(rect_gl[3], 1))
            self.camera.distance *= 1.25
        if self.follow_root:
            self.camera.follow(tr.root_at(f))
        return [View(rect_gl, self.camera, [tr.figure(f, highlight=False)])]

    # -- grid --------------------------------------------------------------------------------

    def grid(self, state, rect_gl: tuple[int, int, int, int], fb_height: int,
             scale: tuple[float, float] = (1.0, 1.0)) -> tuple[list[View], list[Tile]]:
        """Tiles of the current grid page: each loops its first matched segment on the shared clock."""
        rows = state.results.grid_rows()
        n = state.results.tiles
        x0, y0, w, h = rect_gl
        cols = int(round(np.sqrt(n)))
        rects = [(x0 + x, y0 + y, tw, th) for x, y, tw, th in grid_rects(n, (w, h), cols=cols, gap=3)]
        views, tiles = [], []
        for slot, r in enumerate(rows):
            rect = rects[slot]
            row = state.results.rows[r]
            sx, sy = scale  # tile rects back in window points, where ImGui draws the labels
            screen = (rect[0] / sx, (fb_height - rect[1] - rect[3]) / sy, rect[2] / sx, rect[3] / sy)
            m = state.library.motions.get(state.library.entry_abs(row.entry)) if row.entry >= 0 else None
            if m is None:
                views.append(View(rect, self.grid_cameras[slot], []))
                tiles.append(Tile(screen, r, None))
                continue
            tr = self.track(m, color_index=0 if row.match == "similar" else 1, segment=row.segment)
            f = tr.frame_at(state.results.grid_clock.time)
            cam = self.grid_cameras[slot]
            self.frame_tile(cam, tr, f, rect)
            bg = (0.93, 0.95, 0.98) if row.match == "similar" else (0.96, 0.95, 0.92)
            # no ground grid in tiles: its shader is a third of a 3x3 frame on llvmpipe; shadows stay
            views.append(View(rect, cam, [tr.figure(f, highlight=False)], background=bg, grid=False))
            tiles.append(Tile(screen, r, f))
        for slot in range(len(rows), n):  # empty tiles stay background, no stale figure
            views.append(View(rects[slot], self.grid_cameras[slot], [], grid=False))
        return views, tiles

    def frame_tile(self, cam: OrbitCamera, tr: Track, f: int, rect) -> None:
        """Frame a tile by its segment's vertical extent (stable size), centred on the current root."""
        s, e = tr.segment if tr.segment is not None else (0, len(tr.positions) - 1)
        key = (id(tr.positions), s, e)  # the positions are shared per motion; the Track is per call
        ext = self._extent.get(key)
        if ext is None:
            y = tr.positions[s:e + 1][:, tr.skeleton.body, 1]
            ext = self._extent[key] = (float(y.min()), float(y.max()))
        root = tr.root_at(f)
        lo = np.array([root[0] - 0.35, ext[0], root[2] - 0.35])
        hi = np.array([root[0] + 0.35, ext[1] + 0.05, root[2] + 0.35])
        cam.frame_bounds(lo, hi, rect[2] / max(rect[3], 1), margin=0.95)

    def draw(self, views: list[View], framebuffer=None) -> None:
        """Draw into the window's framebuffer: only the views' rects, the panels around them untouched."""
        self.renderer.draw(views, framebuffer, clear=False)

    # -- small images ------------------------------------------------------------------------

    def thumbnail(self, motion, frame: int, k: int) -> int:
        """Texture id of a ``THUMB``-sized image of ``motion`` at ``frame`` (pose ``k`` 1-based)."""
        key = (id(motion), int(frame), int(k))
        t = self._thumbs.get(key)
        if t is None:
            if len(self._thumbs) > 64:
                for old in self._thumbs.values():
                    old.release()
                self._thumbs.clear()
            t = OffscreenTarget(self.ctx, self.THUMB, samples=0)
            tr = self.track(motion)
            cam = OrbitCamera()
            rect = (0, 0, *self.THUMB)
            pose = tr.positions[frame][tr.skeleton.body]  # the body only (not a reference joint at the origin)
            cam.frame_bounds(pose.min(0), pose.max(0), 1.0, margin=0.9)  # the pose fills its thumbnail
            fig = tr.figure(frame, highlight=False, tint=None)
            fig.color = np.asarray(pose_color(k))
            self.renderer.draw([View(rect, cam, [fig], grid=False)], t.fbo)
            self._thumbs[key] = t
        return t.glo

    def filmstrip_image(self, state, size: tuple[int, int]) -> int | None:
        """Texture id of the filmstrip of the query range: poses spread along X, key poses heavier."""
        m = state.playback.motion
        if m is None or size[0] < 32 or size[1] < 16:
            return None
        tr = self.track(m)
        a, b = state.playback.selection or (int(m.first_frame), tr.frames - 1)
        # one heavy figure per pose (its first example in the range), ghosts in between
        keys = []
        if state.session.query_entry == state.playback.selected:
            for kp in state.session.key_poses:
                inside = [f for f in kp.frames if a <= f <= b]
                if inside:
                    keys.append(inside[0])
        frames = sorted(set(sample_frames(a, b, 12)) | set(keys))
        key = (id(m), a, b, tuple(keys), size)
        if self._strip is not None and self._strip[0] == key:
            return self._strip[1].glo
        if self._strip is not None:
            self._strip[1].release()
        t = OffscreenTarget(self.ctx, size, samples=0)
        view, _ = filmstrip(tr, frames, (0, 0, *size), key_frames=keys)
        self.renderer.draw([view], t.fbo)
        self._strip = (key, t)
        return t.glo
