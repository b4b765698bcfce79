"""The main menu bar: File (folders, queries, exports, pictures), View, Help, and the latest message."""

from __future__ import annotations

from imgui_bundle import imgui

from app.panels import files
from app.panels.common import ERROR_COLOR, WARN_COLOR, fit_text
from app.panels.style import SCALES
from app.state.recent import recent_folders
from app.state.text import shown


def draw(ui, state) -> None:
    """The menu bar of ``ui`` (a :class:`~app.panels.layout.BrowserUI`) over ``state``."""
    s = state
    if not imgui.begin_main_menu_bar():
        return
    if imgui.begin_menu("File"):
        if imgui.menu_item_simple("Open folder...", "Ctrl+O"):
            files.open_folder(ui, s)
        recent = [p for p in recent_folders() if p != s.library.data_dir]
        if imgui.begin_menu("Recent folders", bool(recent)):
            for p in recent:
                if imgui.menu_item_simple(shown(p), "", False, p.is_dir()):
                    s.open_library(p)
            imgui.end_menu()
        imgui.separator()
        if imgui.menu_item_simple("Load query...", "Ctrl+L"):
            files.load_query(ui, s)
        if imgui.menu_item_simple("Save query...", "Ctrl+S", False, bool(s.session.key_poses)):
            files.save_query(ui, s)
        imgui.separator()
        has = s.results.result is not None
        if imgui.menu_item_simple("Export results (JSON)...", "", False, has):
            files.export_results(ui, s, ".json")
        if imgui.menu_item_simple("Export results (CSV)...", "", False, has):
            files.export_results(ui, s, ".csv")
        if imgui.menu_item_simple("Export matched segments (BVH)...", "", False, bool(s.results.rows)):
            files.export_segments(ui, s)
        imgui.separator()
        if imgui.menu_item_simple("Save screenshot...", "F12"):
            files.screenshot(ui, s)
        if imgui.menu_item_simple("Save contact sheet...", "", False, bool(s.results.rows)):
            files.contact_sheet(ui, s)
        if imgui.menu_item_simple("Save grid video (MP4/GIF)...", "", False, bool(s.results.rows)):
            files.grid_video(ui, s)
        imgui.separator()
        if imgui.menu_item_simple("Quit", "Ctrl+Q"):
            ui.quit = True
        imgui.end_menu()
    if imgui.begin_menu("Edit"):
        u, r = s.history.undo_label(), s.history.redo_label()
        if imgui.menu_item_simple(f"Undo {u}" if u else "Undo", "Ctrl+Z", False, u is not None):
            s.undo()
        if imgui.menu_item_simple(f"Redo {r}" if r else "Redo", "Ctrl+Shift+Z", False, r is not None):
            s.redo()
        imgui.separator()
        if imgui.menu_item_simple("Clear key poses", "", False, bool(s.session.key_poses)):
            s.clear_poses()
        imgui.end_menu()
    if imgui.begin_menu("View"):
        if imgui.menu_item_simple("Clip view", "G", ui.view_mode == "clip"):
            ui.view_mode = "clip"
        if imgui.menu_item_simple("Side by side", "G", ui.view_mode == "grid"):
            ui.view_mode = "grid"
        if ui.scene is not None:
            _, ui.scene.follow_root = imgui.menu_item("Follow root", "", ui.scene.follow_root)
        if imgui.begin_menu("UI scale"):
            for sc in SCALES:
                if imgui.menu_item_simple(f"{sc:g}x", "", abs(ui.ui_scale - sc) < 1e-6):
                    ui.ui_scale = sc
            imgui.end_menu()
        imgui.end_menu()
    if imgui.begin_menu("Help"):
        if imgui.menu_item_simple("Keyboard shortcuts", "F1", ui.show_help):
            ui.show_help = not ui.show_help
        imgui.end_menu()
    if s.results.result is not None:  # the live count: the same number the Query panel and the grid show
        imgui.same_line(0, 30)
        imgui.text(f"{len(s.results.rows)} result{'s' * (len(s.results.rows) != 1)}")
    if s.messages:  # the latest message, always in sight (hover: all of it)
        m = s.messages[-1]
        col = ERROR_COLOR if m.level == "error" else WARN_COLOR if m.level == "warning" else (0.7, 0.8, 0.7, 1)
        imgui.same_line(0, 30)
        room = imgui.get_content_region_avail().x
        imgui.text_colored(imgui.ImVec4(*col), fit_text(m.text, room - 8))
        if imgui.is_item_hovered():
            imgui.set_tooltip(m.text)
    imgui.end_main_menu_bar()
