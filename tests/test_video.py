"""Animations: MP4 through the optional imageio-ffmpeg (read back frame by frame), GIF without it."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from app.render.video import save_animation


def frames(n=12, size=(81, 50)):  # odd width: cropped to even for yuv420p
    out = []
    for i in range(n):
        a = np.zeros((size[1], size[0], 3), np.uint8)
        a[:, : (i + 1) * size[0] // n] = (200, 40, 40)  # a red bar growing frame by frame
        out.append(Image.fromarray(a))
    return out


def test_mp4_reads_back_with_every_frame(tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="the optional video extra (imageio-ffmpeg) is not installed")
    out = tmp_path / "grid.mp4"
    save_animation(frames(), out, fps=10)
    reader = ffmpeg.read_frames(str(out))
    meta = reader.__next__()
    got = [np.frombuffer(f, np.uint8).reshape(meta["size"][1], meta["size"][0], 3) for f in reader]
    assert meta["size"] == (80, 50) and len(got) == 12 and meta["fps"] == pytest.approx(10)
    red = [(np.abs(g.astype(int) - (200, 40, 40)).sum(-1) < 90).mean() for g in got]
    assert red[0] < 0.2 and red[-1] > 0.85 and all(b >= a - 0.05 for a, b in zip(red, red[1:]))


def test_gif_needs_nothing_more(tmp_path):
    out = tmp_path / "grid.gif"
    save_animation(frames(5), out, fps=10)
    im = Image.open(out)
    assert im.n_frames == 5 and im.size == (81, 50)
