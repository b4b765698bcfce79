"""One UI frame of the browser: menu bar, the docked panels, the 3D viewport window, keyboard.

:class:`BrowserUI` is backend-free: the real window (GLFW) and the headless test harness (EGL) both
call :meth:`BrowserUI.frame` between ``imgui.new_frame()`` and ``imgui.render()``, then
:meth:`BrowserUI.draw_scene` to draw the 3D views into the rectangle the viewport window reserved.
"""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Callable

from imgui_bundle import imgui

from app.panels import evaluation, keyposes, library, results, timeline
from app.panels.common import ERROR_COLOR, MATCH_COLORS, WARN_COLOR, fit_text, u32

# First-start dock layout (fractions of the node being split); the ini file remembers changes.
DOCK = {"left": 0.235, "right": 0.28 / 0.765, "library": 0.52, "query": 0.62, "timeline": 0.30}

SHORTCUTS = """space      play / pause
left/right step one frame (shift: ten)
home/end   start / end of the query range
[ / ]      set query range start / end
K          mark the current frame as a new key pose
E          mark it as another example of the last pose
enter      run the query
- / =      delta down / up
G          clip view / side by side
pgup/pgdn  previous / next page of results
ctrl+S     save the query    ctrl+O  open a folder"""


GETTING_STARTED = (
    "1. Open a folder of BVH files (File > Open folder).",
    "2. Pick a motion in the Library (filter: walk); space plays it.",
    "3. Shift+drag on the timeline to select one cycle; scrub to a pose, press K.",
    "   Repeat for each key pose, or press Suggest in Key poses.",
    "4. Enter runs the query: matches play side by side. Drag delta to tune live.",
)


class BrowserUI:
    """Draws :class:`app.state.BrowserState`; owns only view choices (prompts, caches)."""

    @property
    def view_mode(self) -> str:
        """"clip" or "grid": kept in the state (a query run shows the grid, opening a result the clip)."""
        return self.state.view_mode

    @view_mode.setter
    def view_mode(self, mode: str) -> None:
        self.state.view_mode = mode

    def __init__(self, state, scene=None):
        self.state = state
        self.scene = scene  # a BrowserScene (None: panels without 3D, e.g. layout tests)
        self.suggest_p = 4
        self.library_seen = None  # last selection the library list scrolled to
        self.run_cache: dict = {}
        self.scene_rect: tuple[float, float, float, float] | None = None  # screen x, y, w, h
        self._views = []
        self._prompt: tuple[str, str, Callable[[str], object]] | None = None
        self._prompt_open = False
        self.show_help = False
        self.request_screenshot: str | None = None
        self.request_contact_sheet: str | None = None
        self.quit = False
        self._last_rows_id = None
        self._failed: set[str] = set()
        self._docked: dict[str, bool] = {}
        self._dock_id = 0
        self.hits: dict[str, tuple[float, float, float, float]] = {}  # item rects: tests, xdotool

    def mark(self, name: str) -> None:
        """Remember the last item's screen rect under ``name`` (scripted input finds widgets by it)."""
        a, b = imgui.get_item_rect_min(), imgui.get_item_rect_max()
        self.hits[name] = (a.x, a.y, b.x - a.x, b.y - a.y)

    def hit_center(self, name: str) -> tuple[float, float]:
        x, y, w, h = self.hits[name]
        return x + w / 2, y + h / 2

    # -- docking ---------------------------------------------------------------------------

    @staticmethod
    def _build_dock(dock_id: int, vp) -> None:
        """The first-start layout: library and key poses left, query and evaluation right, the 3D
        viewport in the centre over the timeline. ImGui's ini file remembers what the user changes."""
        I = imgui.internal
        I.dock_builder_remove_node(dock_id)
        I.dock_builder_add_node(dock_id, I.DockNodeFlagsPrivate_.dock_space)
        I.dock_builder_set_node_size(dock_id, vp.work_size)
        left, rest = I.dock_builder_split_node_py(dock_id, imgui.Dir.left, DOCK["left"])[1:]
        right, centre = I.dock_builder_split_node_py(rest, imgui.Dir.right, DOCK["right"])[1:]
        lib, poses = I.dock_builder_split_node_py(left, imgui.Dir.up, DOCK["library"])[1:]
        query, ev = I.dock_builder_split_node_py(right, imgui.Dir.up, DOCK["query"])[1:]
        tl, view = I.dock_builder_split_node_py(centre, imgui.Dir.down, DOCK["timeline"])[1:]
        # ``view`` stays empty: the central node, where the 3D scene shows through (passthru)
        for name, node in (("Library", lib), ("Key poses", poses), ("Query", query), ("Evaluation", ev),
                           ("Timeline", tl)):
            I.dock_builder_dock_window(name, node)
        I.dock_builder_finish(dock_id)

    def begin(self, name: str, flags: int = 0) -> bool:
        """``imgui.begin`` for a panel (call ``imgui.end`` after, as usual).

        Docked panels draw no background: the window is cleared to the panel colour underneath
        (:meth:`clear_color`), which on llvmpipe halves ImGui's fill cost. Floating panels keep theirs.
        """
        if self._docked.get(name):
            flags |= imgui.WindowFlags_.no_background
        opened = imgui.begin(name, None, flags)[0]
        self._docked[name] = imgui.is_window_docked()
        return opened

    @staticmethod
    def clear_color() -> tuple[float, float, float, float]:
        c = imgui.get_style().color_(imgui.Col_.window_bg)
        return (c.x, c.y, c.z, 1.0)

    # -- prompts (a path text box instead of native file dialogs: works everywhere) ----------

    def prompt(self, title: str, default: str, action: Callable[[str], object]) -> None:
        self._prompt = (title, default, action)
        self._prompt_open = True

    def _draw_prompt(self) -> None:
        if self._prompt is None:
            return
        title, value, action = self._prompt
        if self._prompt_open:
            imgui.open_popup(title)
            self._prompt_open = False
        imgui.set_next_window_size(imgui.ImVec2(560, 0))
        if imgui.begin_popup_modal(title, None, imgui.WindowFlags_.always_auto_resize)[0]:
            imgui.text("Path:")
            imgui.set_next_item_width(540)
            if imgui.is_window_appearing():
                imgui.set_keyboard_focus_here()
            entered, value = imgui.input_text("##path", value, imgui.InputTextFlags_.enter_returns_true)
            self._prompt = (title, value, action)
            if imgui.button("OK", imgui.ImVec2(120, 0)) or entered:
                self._prompt = None
                imgui.close_current_popup()
                action(value)
            imgui.same_line()
            if imgui.button("Cancel", imgui.ImVec2(120, 0)) or imgui.is_key_pressed(imgui.Key.escape):
                self._prompt = None
                imgui.close_current_popup()
            imgui.end_popup()

    # -- frame -------------------------------------------------------------------------------

    def frame(self) -> None:
        """Build this frame's UI (between new_frame and render)."""
        s = self.state
        self.hits = {}
        if id(s.result) != self._last_rows_id:  # a new query result: fresh strip caches
            self._last_rows_id = id(s.result)
            self.run_cache.clear()
        self._menu()
        vp = imgui.get_main_viewport()
        dock_id = imgui.get_id("MocapSphereDock")
        if imgui.internal.dock_builder_get_node(dock_id) is None:  # first start (no ini): default layout
            self._build_dock(dock_id, vp)
        # The dock space's host would fill everything but the central node with WindowBg; the window is
        # cleared to that colour already, and a transparent colour makes ImGui skip the fill entirely.
        imgui.push_style_color(imgui.Col_.window_bg, imgui.ImVec4(0, 0, 0, 0))
        imgui.dock_space_over_viewport(dock_id, vp, imgui.DockNodeFlags_.passthru_central_node)
        imgui.pop_style_color()
        self._dock_id = dock_id
        panels = {"Viewport": lambda ui, st: ui._viewport(), "Library": library.draw, "Key poses": keyposes.draw,
                  "Timeline": timeline.draw, "Query": results.draw, "Evaluation": evaluation.draw}
        for name, draw in panels.items():
            try:
                draw(self, s)
            except Exception as exc:  # a panel bug becomes a message; ImGui recovers the stack
                if name not in self._failed:
                    self._failed.add(name)
                    traceback.print_exc()
                    s.error(f"{name} panel: {exc.__class__.__name__}: {exc}")
        self._draw_prompt()
        if self.show_help:
            imgui.set_next_window_pos(imgui.ImVec2(W / 2 - 200, H / 2 - 150), imgui.Cond_.appearing)
            _, self.show_help = imgui.begin("Keyboard", True, imgui.WindowFlags_.always_auto_resize)
            imgui.text(SHORTCUTS)
            imgui.end()
        self._keyboard()

    def _menu(self) -> None:
        s = self.state
        if not imgui.begin_main_menu_bar():
            return
        if imgui.begin_menu("File"):
            if imgui.menu_item_simple("Open folder...", "Ctrl+O"):
                self.prompt("Open folder", str(s.data_dir or Path.cwd()), s.open_library)
            imgui.separator()
            if imgui.menu_item_simple("Load query...", ""):
                self.prompt("Load query", str(Path.cwd() / "query.json"), s.load_query)
            if imgui.menu_item_simple("Save query...", "Ctrl+S", False, bool(s.key_poses)):
                self.prompt("Save query", str(Path.cwd() / "query.json"), s.save_query)
            imgui.separator()
            has = s.result is not None
            if imgui.menu_item_simple("Export results (JSON)...", "", False, has):
                self.prompt("Export results", str(Path.cwd() / "results.json"), s.export_results)
            if imgui.menu_item_simple("Export results (CSV)...", "", False, has):
                self.prompt("Export results", str(Path.cwd() / "results.csv"), s.export_results)
            imgui.separator()
            if imgui.menu_item_simple("Save screenshot...", "F12"):
                self.prompt("Save screenshot", str(Path.cwd() / "screenshot.png"),
                            lambda p: setattr(self, "request_screenshot", p))
            if imgui.menu_item_simple("Save contact sheet...", "", False, has):
                self.prompt("Save contact sheet", str(Path.cwd() / "contact-sheet.png"),
                            lambda p: setattr(self, "request_contact_sheet", p))
            imgui.separator()
            if imgui.menu_item_simple("Quit", "Ctrl+Q"):
                self.quit = True
            imgui.end_menu()
        if imgui.begin_menu("View"):
            if imgui.menu_item_simple("Clip view", "G", self.view_mode == "clip"):
                self.view_mode = "clip"
            if imgui.menu_item_simple("Side by side", "G", self.view_mode == "grid"):
                self.view_mode = "grid"
            if self.scene is not None:
                _, self.scene.follow_root = imgui.menu_item("Follow root", "", self.scene.follow_root)
            imgui.end_menu()
        if imgui.begin_menu("Help"):
            if imgui.menu_item_simple("Keyboard shortcuts", "F1"):
                self.show_help = True
            imgui.end_menu()
        if s.messages:  # the latest message, always in sight
            m = s.messages[-1]
            col = ERROR_COLOR if m.level == "error" else WARN_COLOR if m.level == "warning" else (0.7, 0.8, 0.7, 1)
            imgui.same_line(0, 30)
            imgui.text_colored(imgui.ImVec4(*col), m.text[:140])
        imgui.end_main_menu_bar()

    # -- the 3D viewport window --------------------------------------------------------------

    def _viewport(self) -> None:
        s = self.state
        imgui.push_style_var(imgui.StyleVar_.window_padding, imgui.ImVec2(2, 2))
        # An undecorated overlay over the dock space's empty central node: the 3D scene drawn underneath
        # shows through (no background), and it follows the node when the user re-docks the panels.
        central = imgui.internal.dock_builder_get_central_node(self._dock_id) if self._dock_id else None
        if central is not None:
            imgui.set_next_window_pos(central.pos)
            imgui.set_next_window_size(central.size)
        flags = (imgui.WindowFlags_.no_scrollbar | imgui.WindowFlags_.no_scroll_with_mouse
                 | imgui.WindowFlags_.no_background | imgui.WindowFlags_.no_title_bar | imgui.WindowFlags_.no_move
                 | imgui.WindowFlags_.no_resize | imgui.WindowFlags_.no_docking | imgui.WindowFlags_.no_saved_settings
                 | imgui.WindowFlags_.no_bring_to_front_on_focus | imgui.WindowFlags_.no_collapse)
        opened = imgui.begin("Viewport", None, flags)[0]
        imgui.pop_style_var()
        self.scene_rect = None
        self._views = []
        if not opened:
            imgui.end()
            return
        # the toolbar row gets its own dark plate: the window has no background over the scene
        tp, ww = imgui.get_cursor_screen_pos(), imgui.get_window_width()
        wp = imgui.get_window_pos()
        imgui.get_window_draw_list().add_rect_filled(
            imgui.ImVec2(wp.x, tp.y - 2), imgui.ImVec2(wp.x + ww, tp.y + imgui.get_frame_height() + 2),
            imgui.get_color_u32(imgui.Col_.window_bg))
        if imgui.radio_button("Clip", self.view_mode == "clip"):
            self.view_mode = "clip"
        imgui.same_line()
        n = len(s.rows)
        if imgui.radio_button(f"Side by side ({n})", self.view_mode == "grid"):
            self.view_mode = "grid"
        self.mark("side_by_side")
        imgui.same_line()
        if self.view_mode == "grid":
            if imgui.arrow_button("##prev", imgui.Dir.left):
                s.page(-1)
            imgui.same_line()
            imgui.text(f"page {s.grid_page + 1}/{s.grid_pages()}")
            imgui.same_line()
            if imgui.arrow_button("##next", imgui.Dir.right):
                s.page(1)
            imgui.same_line()
            if imgui.small_button("Pause" if s.grid_clock.playing else "Play"):
                s.grid_clock.playing = not s.grid_clock.playing
        elif s.selected is not None:
            imgui.text(s.index.entries[s.selected].path + (f"  [{s.entry_label(s.selected)}]"
                                                                       if s.entry_label(s.selected) else ""))
        else:
            imgui.text_disabled("no motion selected")  # ends the toolbar line either way
        p = imgui.get_cursor_screen_pos()
        avail = imgui.get_content_region_avail()
        w, h = max(avail.x, 1), max(avail.y, 1)
        imgui.invisible_button("scene", imgui.ImVec2(w, h))
        self.mark("viewport")
        self.scene_rect = (p.x, p.y, w, h)
        io = imgui.get_io()
        if self.scene is not None:
            # GL viewports are in framebuffer pixels (y up); ImGui works in window points (HiDPI: x2)
            sx, sy = io.display_framebuffer_scale.x or 1.0, io.display_framebuffer_scale.y or 1.0
            fb_h = io.display_size.y * sy
            rect_gl = (int(p.x * sx), int(fb_h - (p.y + h) * sy), int(w * sx), int(h * sy))
            if self.view_mode == "clip":
                if imgui.is_item_active() and imgui.is_mouse_dragging(0, 1.0):
                    self.scene.camera.orbit(-io.mouse_delta.x * 0.01, io.mouse_delta.y * 0.01)
                if imgui.is_item_hovered() and io.mouse_wheel:
                    self.scene.camera.zoom(0.9 ** io.mouse_wheel)
                self._views = self.scene.clip_view(s, rect_gl)
                if s.result is None:  # a new user's first steps, until a query has run
                    dl = imgui.get_window_draw_list()
                    for i, line in enumerate(GETTING_STARTED):
                        done = (i == 0 and s.index is not None) or (i == 1 and s.motion is not None) or \
                               (i == 2 and len(s.key_poses) >= 2)
                        dl.add_text(imgui.ImVec2(p.x + 12, p.y + 10 + 17 * i),
                                    u32(0.45, 0.47, 0.5) if done else u32(0.12, 0.14, 0.2), line)
            else:
                self._views, tiles = self.scene.grid(s, rect_gl, int(fb_h), (sx, sy))
                dl = imgui.get_window_draw_list()
                for t in tiles:
                    row = s.rows[t.row]
                    x, y, tw, th = t.rect
                    col = u32(*MATCH_COLORS.get(row.match, (0.3, 0.3, 0.3, 1)))
                    dl.add_rect(imgui.ImVec2(x, y), imgui.ImVec2(x + tw, y + th), u32(0.55, 0.57, 0.62), 0.0, 1.0)
                    dl.add_rect_filled(imgui.ImVec2(x, y), imgui.ImVec2(x + tw, y + 18), u32(1, 1, 1, 0.75))
                    kind = "similar" if row.match == "similar" else "main similar"
                    kind_w = imgui.calc_text_size(kind).x
                    dl.add_text(imgui.ImVec2(x + 4, y + 2), u32(0.1, 0.1, 0.12),
                                fit_text(f"{t.row + 1}. {row.name}", tw - kind_w - 16))
                    dl.add_text(imgui.ImVec2(x + tw - kind_w - 6, y + 2), col, kind)
                    if t.frame is None:
                        dl.add_text(imgui.ImVec2(x + 8, y + 26), u32(0.3, 0.3, 0.3), "loading...")
                    else:
                        a, b = row.segment
                        dl.add_text(imgui.ImVec2(x + 4, y + th - 16), u32(0.3, 0.3, 0.35),
                                    f"frames {a}-{b}  @{t.frame}")
                if not tiles:
                    dl.add_text(imgui.ImVec2(p.x + 20, p.y + 20), u32(0.3, 0.3, 0.35),
                                "No results yet: mark key poses and run the query.")
                if imgui.is_item_clicked(0):
                    mx, my = io.mouse_pos.x, io.mouse_pos.y
                    for t in tiles:
                        x, y, tw, th = t.rect
                        if x <= mx < x + tw and y <= my < y + th:
                            s.open_result(t.row)
                            self.view_mode = "clip"
        imgui.end()

    def draw_scene(self, framebuffer=None) -> None:
        """Draw the 3D views reserved this frame (after imgui.render, before its draw data)."""
        if self.scene is not None and self._views:
            try:
                self.scene.draw(self._views, framebuffer)
            except Exception as exc:  # a GL/shader problem: report it once, keep the panels working
                if "scene" not in self._failed:
                    self._failed.add("scene")
                    traceback.print_exc()
                    self.state.error(f"3D view: {exc.__class__.__name__}: {exc}")

    # -- keyboard ----------------------------------------------------------------------------

    def _keyboard(self) -> None:
        io = imgui.get_io()
        if io.want_text_input:
            return
        s = self.state
        K = imgui.Key
        pressed = imgui.is_key_pressed
        ctrl, shift = io.key_ctrl, io.key_shift
        if pressed(K.space, False):
            s.play_toggle()
        if pressed(K.left_arrow):
            s.step(-10 if shift else -1)
        if pressed(K.right_arrow):
            s.step(10 if shift else 1)
        if pressed(K.home, False):
            s.seek(s.selection[0] if s.selection else 0)
        if pressed(K.end, False):
            s.seek(s.selection[1] if s.selection else s.clock.frames - 1)
        if pressed(K.left_bracket, False) and s.motion is not None:
            s.set_selection(s.clock.frame, s.selection[1] if s.selection else s.clock.frames - 1)
        if pressed(K.right_bracket, False) and s.motion is not None:
            s.set_selection(s.selection[0] if s.selection else 0, s.clock.frame)
        if pressed(K.k, False) and not ctrl:
            s.mark_new_pose()
        if pressed(K.e, False) and not ctrl and s.key_poses:
            s.mark_example(len(s.key_poses) - 1)
        if pressed(K.enter, False) or pressed(K.keypad_enter, False):
            s.run_query()
        if pressed(K.minus):
            s.set_delta(s.delta * 0.97)
        if pressed(K.equal):
            s.set_delta(s.delta / 0.97)
        if pressed(K.g, False) and not ctrl:
            self.view_mode = "grid" if self.view_mode == "clip" else "clip"
        if pressed(K.page_down):
            s.page(1)
        if pressed(K.page_up):
            s.page(-1)
        if pressed(K.f1, False):
            self.show_help = True
        if pressed(K.f12, False):
            self.request_screenshot = str(Path.cwd() / "screenshot.png")
        if ctrl and pressed(K.s, False) and s.key_poses:
            self.prompt("Save query", str(Path.cwd() / "query.json"), s.save_query)
        if ctrl and pressed(K.o, False):
            self.prompt("Open folder", str(s.data_dir or Path.cwd()), s.open_library)
        if ctrl and pressed(K.q, False):
            self.quit = True
