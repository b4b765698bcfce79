"""Headless images: one frame, a filmstrip, side-by-side playback, via EGL + MSAA + pillow."""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np
from PIL import Image

from . import labels
from .camera import OrbitCamera
from .context import OffscreenTarget, standalone_context
from .filmstrip import filmstrip
from .skeleton_renderer import SkeletonRenderer, View
from .tracks import Track
from .viewports import grid_rects, playback_views, reset_camera, track_view

_RENDERER: SkeletonRenderer | None = None


def headless_renderer() -> SkeletonRenderer:
    """A SkeletonRenderer on the process's standalone EGL context (built once)."""
    global _RENDERER
    if _RENDERER is None:
        _RENDERER = SkeletonRenderer(standalone_context())
    return _RENDERER


def render_views(views: Sequence[View], size: tuple[int, int], samples: int = 4) -> Image.Image:
    """Draw ``views`` into a fresh ``size`` MSAA target and return the resolved image."""
    r = headless_renderer()
    target = OffscreenTarget(r.ctx, size, samples)
    try:
        target.fbo.clear(1.0, 1.0, 1.0, 1.0, depth=1.0)   # gaps between tiles stay white
        r.draw(views, target.fbo, clear=False)
        return target.image()
    finally:
        target.release()


def key_pose_numbers(key_frames) -> dict[int, int]:
    """Key-pose numbers when each key frame is its own pose: frame -> 1, 2, ... in frame order."""
    return {f: k for k, f in enumerate(sorted({int(f) for f in key_frames}), 1)}


def draw_strip_labels(layer_draw, anchors, camera: OrbitCamera, rect, height: int, size=13,
                      poses: Mapping[int, int] | None = None) -> None:
    """Labels above each pose: a key pose gets its key-pose number ("P1", bold and boxed) with its
    frame number small beside it; other poses their frame number, small and grey.

    ``poses``: frame -> key-pose number (1-based); None numbers the key anchors 1, 2, ... in frame
    order. A key anchor missing from ``poses`` is labelled with its frame number in bold.
    """
    if not anchors:
        return
    if poses is None:
        poses = key_pose_numbers(a[0] for a in anchors if a[2])
    pts = camera.project(np.array([a[1] for a in anchors]), rect, height)
    grey = (110, 110, 120)
    xs = np.sort(pts[:, 0])
    for (frame, _, is_key), (x, y) in zip(anchors, pts):
        if not is_key:
            labels.text(layer_draw, (x, y), str(frame), size=size - 2, anchor="mb", fill=grey)
        elif frame in poses:
            s = f"P{poses[frame]}"
            labels.text(layer_draw, (x, y), s, size=size + 2, anchor="mb", box=True, bold=True)
            right = layer_draw.textbbox((x, y), s, font=labels.font(size + 2), anchor="mb")[2]
            end = layer_draw.textbbox((right + 4, y), str(frame), font=labels.font(size - 3), anchor="lb")[2]
            nxt = xs[xs > x + 0.5]
            if not nxt.size or end < nxt[0] - 14:     # only where it does not run into the next label
                labels.text(layer_draw, (right + 4, y), str(frame), size=size - 3, anchor="lb", fill=grey)
        else:
            labels.text(layer_draw, (x, y), str(frame), size=size + 2, anchor="mb", box=True, bold=True)


def render_frame(track: Track, frame: int, size=(800, 600), *, samples=4, caption: str | None = None) -> Image.Image:
    rect = (0, 0, *size)
    view = track_view(track, frame, rect, reset_camera(track, frame, rect))
    img = render_views([view], size, samples)
    if caption:
        layer, d = labels.overlay(img)
        labels.text(d, (10, 8), caption, size=16, box=True)
        img = labels.flatten(img, layer)
    return img


def render_strip(track: Track, frames: Sequence[int], size=(1280, 400), *, key_frames=(), mode="spread",
                 samples=4, caption: str | None = None, key_poses: Mapping[int, int] | None = None) -> Image.Image:
    """A filmstrip image; key frames drawn heavier and labelled with their key-pose number
    (``key_poses``: frame -> number; default 1, 2, ... in frame order)."""
    rect = (0, 0, *size)
    view, anchors = filmstrip(track, frames, rect, key_frames=key_frames, mode=mode)
    img = render_views([view], size, samples)
    layer, d = labels.overlay(img)
    # Ghosts in place overlap, so only key poses are numbered there (and in very long strips).
    crowded = (mode == "ghost" and any(a[2] for a in anchors)) or len(anchors) > 40
    show = [a for a in anchors if a[2]] if crowded else anchors
    draw_strip_labels(d, show, view.camera, rect, size[1],
                      poses=key_poses if key_poses is not None else key_pose_numbers(key_frames))
    if caption:
        labels.text(d, (10, 8), caption, size=16, box=True)
    return labels.flatten(img, layer)


def render_playback(tracks: Sequence[Track], seconds: float, fps: float = 15, size=(800, 450), *,
                    samples=4, follow_root=True, highlight=None) -> list[Image.Image]:
    """Side-by-side playback: one image per tick of a shared clock, each track in its own tile
    looping its matched segment (or whole clip), labelled with its track label. Segment tint is
    off by default when every track loops its own segment (it would tint every frame)."""
    if highlight is None:
        highlight = not all(t.segment for t in tracks)
    rects = grid_rects(len(tracks), size)
    cams = [reset_camera(t, t.frame_at(0.0), r) for t, r in zip(tracks, rects)]
    images = []
    for i in range(max(1, int(round(seconds * fps)))):
        time_s = i / fps
        views = playback_views(tracks, time_s, rects, cams, follow_root=follow_root, highlight=highlight)
        img = render_views(views, size, samples)
        layer, d = labels.overlay(img)
        for t, rect in zip(tracks, rects):
            l, top, _, _ = labels.gl_rect_to_box(rect, size[1])
            labels.text(d, (l + 6, top + 5), f"{t.label}  frame {t.frame_at(time_s)}", size=13, box=True)
        images.append(labels.flatten(img, layer))
    return images


def save_animation(images: Sequence[Image.Image], path, fps: float = 15) -> None:
    """Animated GIF or APNG (by suffix), looping forever; MP4 with the optional video extra."""
    from .video import save_animation as save

    save(images, path, fps)
