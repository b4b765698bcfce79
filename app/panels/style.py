"""The look: a readable proportional font (Roboto from imgui-bundle's assets, 15 px at scale 1), the
dark theme, and one UI scale (``--ui-scale`` x the monitor's content scale, View > UI scale) applied to
the font and to every ImGui size, so HiDPI screens get a legible UI."""

from __future__ import annotations

from pathlib import Path

from imgui_bundle import imgui

BASE_FONT_PX = 15.0
SCALES = (0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5)


def _font_file() -> Path | None:
    import imgui_bundle

    f = Path(imgui_bundle.__file__).parent / "assets" / "fonts" / "Roboto" / "Roboto-Regular.ttf"
    return f if f.is_file() else None


def load_font() -> None:
    """Add the UI font before the first frame (ImGui's built-in bitmap font when the file is missing)."""
    f = _font_file()
    if f is not None:
        imgui.get_io().fonts.add_font_from_file_ttf(str(f), BASE_FONT_PX)


def apply_style(scale: float = 1.0) -> None:
    """The dark theme with every size times ``scale`` (safe to call again: it starts from the defaults)."""
    imgui.style_colors_dark()
    st = imgui.get_style()
    fresh = imgui.Style()  # default sizes, so repeated calls do not compound
    for name in ("window_padding", "frame_padding", "item_spacing", "item_inner_spacing", "cell_padding",
                 "indent_spacing", "scrollbar_size", "grab_min_size", "tab_rounding", "popup_rounding",
                 "child_rounding", "grab_rounding", "scrollbar_rounding", "touch_extra_padding",
                 "window_min_size", "columns_min_spacing", "display_safe_area_padding",
                 "display_window_padding", "log_slider_deadzone"):
        if hasattr(fresh, name) and hasattr(st, name):
            setattr(st, name, getattr(fresh, name))
    st.window_rounding = 3.0
    st.frame_rounding = 2.0
    # opaque panels: the scene's full clear never tints them, and llvmpipe blends less
    bg = st.color_(imgui.Col_.window_bg)
    st.set_color_(imgui.Col_.window_bg, imgui.ImVec4(bg.x, bg.y, bg.z, 1.0))
    st.scale_all_sizes(float(scale))
    st.font_scale_main = float(scale)


def em() -> float:
    """The current font size in pixels: the unit every panel's fixed size is written in."""
    return imgui.get_font_size()
