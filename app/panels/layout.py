"""One UI frame of the browser: menu bar, the docked panels, the 3D viewport window, keyboard.

:class:`BrowserUI` is backend-free: the real window (GLFW) and the headless test harness (EGL) both
call :meth:`BrowserUI.frame` between ``imgui.new_frame()`` and ``imgui.render()``, then
:meth:`BrowserUI.draw_scene` to draw the 3D views into the rectangle the viewport window reserved.
"""

from __future__ import annotations

import traceback
from typing import Callable

from imgui_bundle import imgui

from app.panels import evaluation, keyboard, keyposes, library, menu, results, timeline, viewport
from app.panels.common import ERROR_COLOR
from app.panels.dialogs import Dialogs
from app.panels.style import apply_style
from app.state.messages import describe

# First-start dock layout (fractions of the node being split); the ini file remembers changes.
DOCK = {"left": 0.235, "right": 0.28 / 0.765, "library": 0.52, "query": 0.62, "timeline": 0.30}



def guarded(ui, name: str, draw: Callable, state) -> bool:
    """Run one panel's ``draw(ui, state)``; when it raises, end every ImGui scope it began (windows,
    children, tab bars, IDs, groups, styles), show the error inside the panel, and carry on with the
    rest of the frame. The error is printed once and logged once per distinct message."""
    saved = imgui.internal.ErrorRecoveryState()
    imgui.internal.error_recovery_store_state(saved)
    try:
        draw(ui, state)
        ui.panel_errors.pop(name, None)
        return True
    except Exception as exc:  # noqa: BLE001 - any panel bug: recover ImGui's stack, show it inline
        imgui.internal.error_recovery_try_to_recover_state(saved)
        text = f"{exc.__class__.__name__}: {describe(exc)}"
        if ui.panel_errors.get(name) != text:
            ui.panel_errors[name] = text
            traceback.print_exc()
            state.messages.error(f"{name} panel: {text}")
        if name != "Viewport":  # the viewport shows the scene; its error stays in the status line
            imgui.begin(name)
            imgui.text_colored(imgui.ImVec4(*ERROR_COLOR), "This panel failed:")
            imgui.text_wrapped(text)
            imgui.text_disabled("The rest of the browser keeps working; the message log has the details.")
            imgui.end()
        return False


class BrowserUI:
    """Draws :class:`app.state.BrowserState`; owns only view choices (prompts, caches)."""

    @property
    def view_mode(self) -> str:
        """"clip" or "grid": kept in the state (a query run shows the grid, opening a result the clip)."""
        return self.state.results.view_mode

    @view_mode.setter
    def view_mode(self, mode: str) -> None:
        self.state.results.view_mode = mode

    def __init__(self, state, scene=None):
        self.state = state
        self.scene = scene  # a BrowserScene (None: panels without 3D, e.g. layout tests)
        self.suggest_p = 4
        self.library_seen = None  # last selection the library list scrolled to
        self.run_cache: dict = {}
        self.cache: dict = {}  # panels' small per-index caches (e.g. column widths)
        self.scene_rect: tuple[float, float, float, float] | None = None  # screen x, y, w, h
        self._views = []
        self.dialogs = Dialogs()
        self.ui_scale = 1.0  # View > UI scale, --ui-scale
        self.content_scale = 1.0  # the monitor's (HiDPI), set by the GLFW host
        self._applied_scale = 1.0
        self.show_help = False
        self.request_screenshot: str | None = None
        self.request_contact_sheet: str | None = None
        self.request_grid_video: str | None = None
        self.quit = False
        self._last_rows_id = None
        self._failed: set[str] = set()
        self.panel_errors: dict[str, str] = {}  # panel name -> its error this frame (shown inline)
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

    # -- dialogs (the desktop's file dialog, else a typed path prompt) ------------------------

    def prompt(self, title: str, default: str, action: Callable[[str], object]) -> None:
        """A typed path prompt (also what every dialog falls back to without a dialog tool)."""
        self.dialogs.prompt(title, default, action)

    def prepare(self) -> None:
        """Between frames: apply a changed UI scale (font and every size) before ImGui's new frame."""
        scale = self.ui_scale * self.content_scale
        if abs(scale - self._applied_scale) > 1e-6:
            apply_style(scale)
            self._applied_scale = scale

    # -- frame -------------------------------------------------------------------------------

    def frame(self) -> None:
        """Build this frame's UI (between new_frame and render)."""
        s = self.state
        self.hits = {}
        if id(s.results.result) != self._last_rows_id:  # a new query result: fresh strip caches
            self._last_rows_id = id(s.results.result)
            self.run_cache.clear()
        guarded(self, "Menu", menu.draw, s)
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
        panels = {"Viewport": viewport.draw, "Library": library.draw, "Key poses": keyposes.draw,
                  "Timeline": timeline.draw, "Query": results.draw, "Evaluation": evaluation.draw}
        for name, draw in panels.items():
            guarded(self, name, draw, s)
        self.dialogs.draw()
        if self.show_help:
            size = imgui.get_io().display_size
            imgui.set_next_window_pos(imgui.ImVec2(size.x / 2 - 200, size.y / 2 - 150), imgui.Cond_.appearing)
            _, self.show_help = imgui.begin("Keyboard", True, imgui.WindowFlags_.always_auto_resize)
            if imgui.begin_table("keys", 2, imgui.TableFlags_.sizing_fixed_fit):
                for keys, what in keyboard.SHORTCUTS:
                    imgui.table_next_row()
                    imgui.table_next_column()
                    imgui.text_colored(imgui.ImVec4(0.95, 0.85, 0.5, 1), keys)
                    imgui.table_next_column()
                    imgui.text(what)
                imgui.end_table()
            imgui.text_disabled("Escape or F1 closes this window.")
            imgui.end()
        guarded(self, "Keyboard", keyboard.handle, s)

    def draw_scene(self, framebuffer=None) -> None:
        """Draw the 3D views reserved this frame (after imgui.render, before its draw data)."""
        if self.scene is not None and self._views:
            try:
                self.scene.draw(self._views, framebuffer)
            except Exception as exc:  # noqa: BLE001 - a GL/shader problem: report it once, keep the panels
                if "scene" not in self._failed:
                    self._failed.add("scene")
                    traceback.print_exc()
                    self.state.messages.error(f"3D view: {exc.__class__.__name__}: {exc}")
