"""Filmstrip ('onion-skin') figures, as in the paper's Fig. 3.

Poses of one clip either spread along a line (``mode='spread'``: each pose moved to its
slot on +X) or ghosted in place (``mode='ghost'``: the real trajectory). The clip is first
turned so it travels along +X, and the camera looks along -Z, side-on to the motion.
Key-pose frames are drawn heavier and unfaded, and get a label anchor for their number.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .camera import OrbitCamera
from .skeleton_renderer import Figure, View
from .skeleton import heading_rotation
from .tracks import HIGHLIGHT, KEY_WEIGHT, Track

SPACING = 0.52      # skeleton heights between poses in 'spread' mode
GHOST_FADE = 0.6


def sample_frames(start: int, end: int, count: int) -> list[int]:
    """``count`` frames evenly over inclusive [start, end] (all of them if fewer)."""
    if end - start + 1 <= count:
        return list(range(start, end + 1))
    return sorted(set(np.linspace(start, end, count).round().astype(int).tolist()))


def filmstrip(track: Track, frames: Sequence[int], rect, *, key_frames: Sequence[int] = (),
              mode: str = "spread", spacing: float = SPACING, ghost_fade: float = GHOST_FADE,
              highlight: bool = True) -> tuple[View, list[tuple[int, np.ndarray, bool]]]:
    """A View of the strip and label anchors ``(frame, point above the head (3,), is_key)``.

    Non-key poses are faded towards the background when any key frames are given (ghosts);
    poses inside ``track.segment`` are tinted when ``highlight``.
    """
    frames = [int(f) for f in frames]
    keys = set(int(k) for k in key_frames)
    root, body = track.root, track.skeleton.body
    pos = heading_rotation(track.positions, root)
    poses = pos[frames].copy()                                    # (n, joints, 3)
    if mode == "spread":
        slots = np.arange(len(frames)) * spacing
        poses[:, :, 0] += (slots - poses[:, root, 0])[:, None]
        poses[:, :, 2] -= poses[:, root:root + 1, 2]
    elif mode != "ghost":
        raise ValueError(f"filmstrip mode must be 'spread' or 'ghost', not {mode!r}")
    seg = track.segment
    figures, anchors = [], []
    for f, p in zip(frames, poses):
        is_key = f in keys
        in_seg = highlight and seg is not None and seg[0] <= f <= seg[1]
        fade = 0.0 if (is_key or not keys) else ghost_fade
        # Ghosts in place overlap: thinner, so the key poses stand out among them.
        weight = KEY_WEIGHT if is_key else (0.75 if mode == "ghost" and keys else 1.0)
        # Ghosts in place are plain capsules (no joint balls): they read as motion trails, and
        # their ~40% fewer impostors keep a 60-pose onion skin cheap on llvmpipe.
        figures.append(Figure(p, track.skeleton, track.color, weight=weight,
                              fade=fade, tint=HIGHLIGHT if in_seg else None, tint_amount=0.3,
                              shadow=is_key or not keys or mode == "spread",
                              joints=is_key or not keys or mode == "spread"))
        top = p[body[np.argmax(p[body, 1])]]
        anchors.append((f, np.array([top[0], top[1] + 0.08, top[2]]), is_key))
    # Key poses drawn last so ghosts never hide them at equal depth.
    figures.sort(key=lambda fg: fg.weight)
    cam = OrbitCamera(yaw=0.0, pitch=math.radians(10))
    drawn = poses[:, body].reshape(-1, 3)
    lo = drawn.min(0) - [0.15, 0.0, 0.15]
    hi = drawn.max(0) + [0.15, 0.2, 0.15]
    lo[1] = 0.0
    cam.frame_bounds(lo, hi, rect[2] / max(rect[3], 1), margin=1.04)
    return View(rect, cam, figures, ground_center=cam.target[[0, 2]]), anchors
