"""Contact sheet of retrieval results (the paper's Fig. 5): one tile per retrieved motion.

Each tile is a filmstrip of the motion's matched segment (poses spread along a line) with a
caption: file name, match type, score. Key-pose frames are drawn heavier and labelled with their
pose number: in the query's tile the marked key poses, in a result's tile the frames its cover
sequence assigns to each pose (default without key poses: the segment's ends, by frame number).
Built from plain :class:`SheetTile` values, so it is testable without an index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

from PIL import Image

from . import labels
from .filmstrip import filmstrip, sample_frames
from .headless import draw_strip_labels, render_views
from .tracks import Track
from .viewports import grid_rects

TITLE_H = 34
CAPTION_H = 24


@dataclass
class SheetTile:
    """track: the motion; segment: inclusive matched frames; caption: the tile's label line;
    key_frames: frames drawn heavier (default: the keys of ``key_poses``, else the segment's ends);
    key_poses: frame -> key-pose number (1-based) for the labels ("P1" ...)."""

    track: Track
    segment: tuple[int, int]
    caption: str
    key_frames: Sequence[int] | None = None
    key_poses: Mapping[int, int] | None = None


def strip_frames(start: int, end: int, keys: Sequence[int], poses: int) -> list[int]:
    """About ``poses`` frames over [start, end] that include every key frame; evenly spaced
    fillers too close to a key frame are dropped so poses do not pile up."""
    keys = sorted({int(k) for k in keys if start <= k <= end})
    fill = sample_frames(start, end, max(poses, 2))
    gap = (end - start) / max(2 * (poses - 1), 1)
    fill = [f for f in fill if all(abs(f - k) >= gap for k in keys)]
    return sorted(set(keys) | set(fill))


def render_sheet(tiles: Sequence[SheetTile], *, tile_size=(520, 260), cols: int | None = None,
                 poses: int = 7, title: str | None = None, samples: int = 4) -> Image.Image:
    """A grid image, one tile per entry of ``tiles``, labelled; ``poses`` poses per strip."""
    n = max(len(tiles), 1)
    cols = cols or min(n, 3)
    rows = math.ceil(n / cols)
    gap = 4
    top = TITLE_H if title else 0
    size = (cols * tile_size[0] + gap * (cols - 1), top + rows * tile_size[1] + gap * (rows - 1))
    rects = grid_rects(n, size, cols=cols, gap=gap, top=top)
    views, strips = [], []
    for tile, rect in zip(tiles, rects):
        s, e = (int(v) for v in tile.segment)
        track = replace(tile.track, segment=(s, e))  # the caller's track stays as it was
        if tile.key_frames is not None:
            keys = tile.key_frames
        elif tile.key_poses:
            keys = sorted(tile.key_poses)
        else:
            keys = (s, e)
        # Leave room for the caption: the 3D view is the rect minus the caption band.
        x, y, w, h = rect
        view, anchors = filmstrip(track, strip_frames(s, e, keys, poses), (x, y, w, h - CAPTION_H),
                                  key_frames=keys, mode="spread", highlight=False)
        views.append(view)
        strips.append((view, anchors, tile.key_poses if tile.key_poses is not None else {}))
    img = render_views(views, size, samples) if views else Image.new("RGB", size, (255, 255, 255))
    layer, d = labels.overlay(img)
    if title:
        d.rectangle((0, 0, size[0], top - 1), fill=(40, 44, 52, 255))
        labels.text(d, (10, top // 2), title, size=17, fill=(255, 255, 255), anchor="lm")
    for tile, rect, (view, anchors, pose_of_frame) in zip(tiles, rects, strips):
        l, t, r, b = labels.gl_rect_to_box(rect, size[1])
        d.rectangle((l, t, r - 1, t + CAPTION_H - 1), fill=(250, 250, 252, 255))
        labels.text(d, (l + 6, t + CAPTION_H // 2), tile.caption, size=14, anchor="lm")
        draw_strip_labels(d, anchors, view.camera, view.rect, size[1], size=12, poses=pose_of_frame)
    return labels.flatten(img, layer)


def match_key_frames(result, match, segment, delta=None) -> list[int]:
    """Per key pose k, the frame inside ``segment`` covered by k that lies nearest its centre
    (``result`` is a ``mocapsphere_core.query.QueryResult``). Poses not covered there are skipped."""
    return sorted(match_key_poses(result, match, segment, delta))


def match_key_poses(result, match, segment, delta=None) -> dict[int, int]:
    """frame -> key-pose number k: per pose k, the frame inside ``segment`` that the cover
    sequence assigns to k and that lies nearest its centre (as :func:`match_key_frames`)."""
    import numpy as np

    s, e = segment
    labels = np.asarray(result.labels_for(match.entry, delta))[s:e + 1]
    base = int(result.starts[match.entry])
    frames: dict[int, int] = {}
    for k in range(1, result.poses + 1):
        hit = np.flatnonzero(labels == k)
        if hit.size:
            d = np.asarray(result.distances[base + s + hit, k - 1])
            frames.setdefault(int(s + hit[np.argmin(d)]), k)
    return frames


def browser_contact_sheet(ctx, scene, state, cols: int = 4, tile=(300, 240), limit: int = 48):
    """The browser's results (the first ``limit``) as labelled tiles, each the pose at its matched
    segment's middle, drawn with the window's ``scene`` on ``ctx``. Returns (image, tiles shown)."""
    from pathlib import Path

    from .camera import OrbitCamera
    from .context import OffscreenTarget
    from .labels import flatten, gl_rect_to_box, overlay, text
    from .skeleton_renderer import View

    rows = state.results.rows[:limit]
    if not rows:
        raise ValueError("no results to put on a contact sheet")
    n_rows = -(-len(rows) // cols)
    W, H = cols * tile[0], n_rows * tile[1]
    target = OffscreenTarget(ctx, (W, H))
    views, captions = [], []
    for i, row in enumerate(rows):
        r, c = divmod(i, cols)
        rect = (c * tile[0], H - (r + 1) * tile[1], tile[0] - 2, tile[1] - 2)
        m = state.library.motions.load_now(state.library.entry_abs(row.entry))
        tr = scene.track(m, color_index=0 if row.match == "similar" else 1, segment=row.segment)
        a, b = row.segment
        f = min((a + b) // 2, tr.frames - 1)
        cam = OrbitCamera()
        scene.frame_tile(cam, tr, f, rect)
        views.append(View(rect, cam, [tr.figure(f, highlight=False)]))
        captions.append((rect, f"{i + 1}. {Path(row.file).stem}  {row.match.replace('_', ' ')}  {row.score:.2f}",
                         f"frames {a}-{b}"))
    scene.renderer.draw(views, target.use())
    img = target.image()
    target.release()
    layer, draw = overlay(img)
    for rect, t1, t2 in captions:
        left, top, _r, bottom = gl_rect_to_box(rect, H)
        text(draw, (left + 6, top + 6), t1, box=True)
        text(draw, (left + 6, bottom - 20), t2, size=12, box=True)
    return flatten(img, layer), len(rows)


def browser_grid_frames(ctx, scene, state, size=(960, 600), seconds: float = 4.0, fps: float = 15):
    """The side-by-side grid's current page as it plays (each tile looping its matched segment on one
    clock), ``seconds`` at ``fps``, captioned: a list of images for GIF / APNG / MP4."""
    from pathlib import Path

    from .context import OffscreenTarget
    from .labels import flatten, overlay, text

    rows = state.results.grid_rows()
    if not rows:
        raise ValueError("no results on the grid")
    for r in rows:  # the grid shows a tile only once its motion is loaded
        state.library.motions.load_now(state.library.entry_abs(state.results.rows[r].entry))
    W, H = size
    target = OffscreenTarget(ctx, size)
    saved = state.results.grid_clock.time
    images = []
    try:
        for i in range(max(1, int(round(seconds * fps)))):
            state.results.grid_clock.time = i / fps
            views, tiles = scene.grid(state, (0, 0, W, H), H)
            scene.renderer.draw(views, target.use())
            img = target.image()
            layer, draw = overlay(img)
            for t in tiles:
                row = state.results.rows[t.row]
                x, y, _w, th = t.rect
                text(draw, (x + 6, y + 5), f"{t.row + 1}. {Path(row.file).stem}  {row.match.replace('_', ' ')}",
                     size=13, box=True)
                if t.frame is not None:
                    text(draw, (x + 6, y + th - 20), f"frame {t.frame}", size=12, box=True)
            images.append(flatten(img, layer))
    finally:
        state.results.grid_clock.time = saved
        target.release()
    return images
