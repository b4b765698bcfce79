"""Small drawing helpers shared by the panels (colours, cover strips, formatting)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from imgui_bundle import imgui

from app.scene import pose_color

MATCH_COLORS = {"similar": (0.20, 0.62, 0.25, 1.0), "main_similar": (0.85, 0.55, 0.10, 1.0)}
ERROR_COLOR = (0.90, 0.30, 0.25, 1.0)
WARN_COLOR = (0.90, 0.70, 0.20, 1.0)


def u32(r: float, g: float, b: float, a: float = 1.0) -> int:
    return imgui.color_convert_float4_to_u32(imgui.ImVec4(r, g, b, a))


@lru_cache(maxsize=256)
def pose_u32(k: int, a: float = 1.0) -> int:
    return u32(*pose_color(k), a)


def runs(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of equal non-zero labels: ``(starts, ends_exclusive, values)``, vectorised."""
    lab = np.asarray(labels)
    if lab.size == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    cut = np.flatnonzero(np.diff(lab)) + 1
    starts = np.r_[0, cut]
    ends = np.r_[cut, lab.size]
    vals = lab[starts]
    keep = vals != 0
    return starts[keep], ends[keep], vals[keep]


def cover_strip(draw_list, x0: float, y0: float, w: float, h: float, labels: np.ndarray | None,
                segments=(), cached_runs=None) -> None:
    """A bar over a motion's frames coloured by covering pose (0 blank), matched segments outlined."""
    draw_list.add_rect_filled(imgui.ImVec2(x0, y0), imgui.ImVec2(x0 + w, y0 + h), u32(0.16, 0.16, 0.18))
    if labels is None or len(labels) == 0:
        return
    n = len(labels)
    s, e, v = cached_runs if cached_runs is not None else runs(labels)
    sx = w / n
    for a, b, k in zip(s.tolist(), e.tolist(), v.tolist()):
        draw_list.add_rect_filled(imgui.ImVec2(x0 + a * sx, y0), imgui.ImVec2(x0 + max(b * sx, a * sx + 1), y0 + h),
                                  pose_u32(k))
    for a, b in segments:
        draw_list.add_rect(imgui.ImVec2(x0 + a * sx, y0 - 1), imgui.ImVec2(x0 + (b + 1) * sx, y0 + h + 1),
                           u32(1, 1, 1, 0.9), 0.0, 1.5)


def duration(frames: int, frame_time: float) -> str:
    s = frames * frame_time
    return f"{int(s // 60)}:{s % 60:04.1f}"


def help_marker(text: str) -> None:
    imgui.same_line()
    imgui.text_disabled("(?)")
    if imgui.is_item_hovered():
        imgui.set_tooltip(text)


def fit_text(text: str, width: float) -> str:
    """``text`` cut (with an ellipsis) to fit ``width`` pixels in the current font."""
    if width <= 0:
        return ""
    if imgui.calc_text_size(text).x <= width:
        return text
    lo, hi = 0, len(text)
    while lo < hi:  # longest prefix that fits with the ellipsis
        mid = (lo + hi + 1) // 2
        if imgui.calc_text_size(text[:mid] + "...").x <= width:
            lo = mid
        else:
            hi = mid - 1
    return text[:lo] + "..."
