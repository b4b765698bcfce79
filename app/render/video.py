"""Animations on disk: GIF / APNG / PNG frames through Pillow (always), MP4 through the optional
``imageio-ffmpeg`` (``pip install 'mocapsphere[video]'``; its wheel carries its own ffmpeg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
from PIL import Image

VIDEO_SUFFIXES = (".mp4",)
ANIMATION_SUFFIXES = (".gif", ".png", ".apng") + VIDEO_SUFFIXES


def save_mp4(images: Sequence[Image.Image | np.ndarray], path, fps: float = 15) -> None:
    """H.264 MP4 of ``images`` (all one size; cropped to even sides, as yuv420p needs)."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RuntimeError("MP4 needs the optional extra imageio-ffmpeg: pip install 'mocapsphere[video]' "
                           "(GIF/APNG need nothing more)") from None
    frames = [np.asarray(im.convert("RGB") if isinstance(im, Image.Image) else im, np.uint8) for im in images]
    if not frames:
        raise ValueError("no frames to write")
    h, w = (frames[0].shape[0] // 2) * 2, (frames[0].shape[1] // 2) * 2
    gen = imageio_ffmpeg.write_frames(str(path), (w, h), fps=float(fps), macro_block_size=2, ffmpeg_timeout=300)
    gen.send(None)
    try:
        for f in frames:
            gen.send(np.ascontiguousarray(f[:h, :w]))
    finally:
        gen.close()


def save_animation(images: Sequence[Image.Image], path, fps: float = 15) -> None:
    """Animated GIF or APNG, looping forever, or MP4 (by suffix)."""
    images = list(images)
    if Path(path).suffix.lower() in VIDEO_SUFFIXES:
        save_mp4(images, path, fps)
        return
    extra: dict[str, Any] = {"optimize": False} if str(path).lower().endswith(".gif") else {}
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0, **extra)
