"""The 3D viewport window: the toolbar (clip / side by side, paging), camera input, grid tile captions.

An undecorated window over the dock space's empty central node; it reserves the rectangle the 3D views are
drawn into (``ui.scene_rect``, ``ui._views``) after ImGui renders.
"""

from __future__ import annotations

from imgui_bundle import imgui

from app.panels.common import MATCH_COLORS, fit_text, u32
from app.state.text import shown

GETTING_STARTED = (  # one line at a time, the next step only, so it never covers the figure
    "Next: open a folder of BVH files (File > Open folder, or drop one on the window).",
    "Next: pick a motion in the Library (filter: walk); space plays it.",
    "Next: shift+drag on the timeline over one cycle, scrub to a pose, press K (or Suggest).",
    "Next: Enter runs the query; matches play side by side. F1 lists every shortcut.",
)


def draw(ui, state) -> None:
    """The viewport window of ``ui`` (a :class:`~app.panels.layout.BrowserUI`) over ``state``."""
    s = state
    imgui.push_style_var(imgui.StyleVar_.window_padding, imgui.ImVec2(2, 2))
    # An undecorated overlay over the dock space's empty central node: the 3D scene drawn underneath
    # shows through (no background), and it follows the node when the user re-docks the panels.
    central = imgui.internal.dock_builder_get_central_node(ui._dock_id) if ui._dock_id else None
    if central is not None:
        imgui.set_next_window_pos(central.pos)
        imgui.set_next_window_size(central.size)
    flags = (imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
             | imgui.WindowFlags_.no_background | imgui.WindowFlags_.no_title_bar | imgui.WindowFlags_.no_move
             | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_docking | imgui.WindowFlags_.no_saved_settings
             | imgui.WindowFlags_.no_bring_to_front_on_focus | imgui.WindowFlags_.no_collapse)
    opened = imgui.begin("Viewport", None, flags)[0]
    imgui.pop_style_var()
    ui.scene_rect = None
    ui._views = []
    if not opened:
        imgui.end()
        return
    # the toolbar row gets its own dark plate: the window has no background over the scene
    tp, ww = imgui.get_cursor_screen_pos(), imgui.get_window_width()
    wp = imgui.get_window_pos()
    imgui.get_window_draw_list().add_rect_filled(
        imgui.ImVec2(wp.x, tp.y - 2), imgui.ImVec2(wp.x + ww, tp.y + imgui.get_frame_height() + 2),
        imgui.get_color_u32(imgui.Col_.window_bg))
    if imgui.radio_button("Clip", ui.view_mode == "clip"):
        ui.view_mode = "clip"
    imgui.same_line()
    n = len(s.results.rows)
    if imgui.radio_button(f"Side by side ({n})", ui.view_mode == "grid"):
        ui.view_mode = "grid"
    ui.mark("side_by_side")
    imgui.same_line()
    if ui.view_mode == "grid":
        if imgui.arrow_button("##prev", imgui.Dir.left):
            s.results.page(-1)
        imgui.same_line()
        imgui.text(f"page {s.results.grid_page + 1}/{s.results.grid_pages()}")
        imgui.same_line()
        if imgui.arrow_button("##next", imgui.Dir.right):
            s.results.page(1)
        imgui.same_line()
        if imgui.small_button("Pause" if s.results.grid_clock.playing else "Play"):
            s.results.grid_clock.playing = not s.results.grid_clock.playing
    elif s.playback.selected is not None:
        label = s.library.entry_label(s.playback.selected)
        imgui.text(shown(s.library.entry_path(s.playback.selected)) + (f"  [{label}]" if label else ""))
    else:
        imgui.text_disabled("no motion selected")  # ends the toolbar line either way
    p = imgui.get_cursor_screen_pos()
    avail = imgui.get_content_region_avail()
    w, h = max(avail.x, 1), max(avail.y, 1)
    imgui.invisible_button("scene", imgui.ImVec2(w, h))
    ui.mark("viewport")
    ui.scene_rect = (p.x, p.y, w, h)
    io = imgui.get_io()
    if ui.scene is not None:
        # GL viewports are in framebuffer pixels (y up); ImGui works in window points (HiDPI: x2)
        sx, sy = io.display_framebuffer_scale.x or 1.0, io.display_framebuffer_scale.y or 1.0
        fb_h = io.display_size.y * sy
        rect_gl = (int(p.x * sx), int(fb_h - (p.y + h) * sy), int(w * sx), int(h * sy))
        if ui.view_mode == "clip":
            if imgui.is_item_active() and imgui.is_mouse_dragging(0, 1.0):
                ui.scene.camera.orbit(-io.mouse_delta.x * 0.01, io.mouse_delta.y * 0.01)
            if imgui.is_item_hovered() and io.mouse_wheel:
                ui.scene.camera.zoom(0.9 ** io.mouse_wheel)
            ui._views = ui.scene.clip_view(s, rect_gl)
            if s.results.result is None:  # a new user's next step, until a query has run
                done = (s.library.index is not None, s.playback.motion is not None, len(s.session.key_poses) >= 2)
                step = GETTING_STARTED[next((i for i, d in enumerate(done) if not d), 3)]
                imgui.get_window_draw_list().add_text(imgui.ImVec2(p.x + 12, p.y + 8), u32(0.12, 0.14, 0.2), step)
        else:
            ui._views, tiles = ui.scene.grid(s, rect_gl, int(fb_h), (sx, sy))
            dl = imgui.get_window_draw_list()
            for t in tiles:
                row = s.results.rows[t.row]
                x, y, tw, th = t.rect
                col = u32(*MATCH_COLORS.get(row.match, (0.3, 0.3, 0.3, 1)))
                dl.add_rect(imgui.ImVec2(x, y), imgui.ImVec2(x + tw, y + th), u32(0.55, 0.57, 0.62), 0.0, 1.0)
                dl.add_rect_filled(imgui.ImVec2(x, y), imgui.ImVec2(x + tw, y + 18), u32(1, 1, 1, 0.75))
                kind = "similar" if row.match == "similar" else "main similar"
                kind_w = imgui.calc_text_size(kind).x
                full = f"{t.row + 1}. {row.name}"
                dl.add_text(imgui.ImVec2(x + 4, y + 2), u32(0.1, 0.1, 0.12), fit_text(full, tw - kind_w - 16))
                mx, my = io.mouse_pos.x, io.mouse_pos.y
                if x <= mx < x + tw and y <= my < y + th and imgui.is_window_hovered():
                    imgui.set_tooltip(f"{full}  ({row.label or 'no label'})\n{shown(row.file)}\n"
                                      f"{row.match.replace('_', ' ')}, score {row.score:.3f}; click to open")
                dl.add_text(imgui.ImVec2(x + tw - kind_w - 6, y + 2), col, kind)
                if t.frame is None:
                    dl.add_text(imgui.ImVec2(x + 8, y + 26), u32(0.3, 0.3, 0.3), "loading...")
                else:
                    a, b = row.segment
                    dl.add_text(imgui.ImVec2(x + 4, y + th - 16), u32(0.3, 0.3, 0.35),
                                f"frames {a}-{b}  @{t.frame}")
            if not tiles:
                msg = ("No motion matches at this threshold: raise delta / radius x in the Query panel."
                       if s.results.result is not None else "No results yet: mark key poses and run the query.")
                dl.add_text(imgui.ImVec2(p.x + 20, p.y + 20), u32(0.3, 0.3, 0.35), msg)
            if imgui.is_item_clicked(0):
                mx, my = io.mouse_pos.x, io.mouse_pos.y
                for t in tiles:
                    x, y, tw, th = t.rect
                    if x <= mx < x + tw and y <= my < y + th:
                        s.open_result(t.row)
                        ui.view_mode = "clip"
    imgui.end()
