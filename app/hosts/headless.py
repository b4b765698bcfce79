"""The headless host: the browser rendered through EGL into an offscreen framebuffer (tests,
screenshots without X, benchmarks); input through ImGui's ``io.add_*_event``."""

from __future__ import annotations

import moderngl
import numpy as np
from imgui_bundle import imgui, implot

from app.hosts.base import Host, setup_imgui
from app.render.context import OffscreenTarget, standalone_context


class HeadlessBrowser(Host):
    """The browser of ``size`` drawn offscreen.

    ``frame(dt)`` runs one UI frame; ``click(x, y)``, ``drag(...)``, ``key(k)`` simulate input over
    consecutive frames; ``image()`` reads the last frame back as ``(h, w, 3)`` uint8.
    """

    def __init__(self, state, size=(1280, 800), ctx: moderngl.Context | None = None, *, ui_scale: float = 1.0):

        ctx = ctx or standalone_context()
        setup_imgui(None)
        imgui.backends.opengl3_init("#version 330")
        super().__init__(ctx, state, ui_scale=ui_scale)
        self.size = size
        self.target = OffscreenTarget(ctx, size, samples=0)
        self.fbo = self.target.fbo
        self.frames = 0

    def frame(self, dt: float = 1 / 60) -> None:  # noqa: D102 - the shared frame, offscreen
        io = imgui.get_io()
        io.display_size = imgui.ImVec2(*self.size)
        io.delta_time = max(dt, 1e-4)
        self.render_frame(dt, lambda: None, self.fbo, self.size)
        self.frames += 1
        self.after_frame(self.image)

    def image(self) -> np.ndarray:
        return self.target.read()

    # input over consecutive frames (ImGui needs a frame between press and release)
    def move(self, x: float, y: float) -> None:
        imgui.get_io().add_mouse_pos_event(float(x), float(y))
        self.frame()

    def click(self, x: float, y: float) -> None:
        io = imgui.get_io()
        io.add_mouse_pos_event(float(x), float(y))
        self.frame()
        io.add_mouse_button_event(0, True)
        self.frame()
        io.add_mouse_button_event(0, False)
        self.frame()

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 6) -> None:
        io = imgui.get_io()
        io.add_mouse_pos_event(float(x0), float(y0))
        self.frame()
        io.add_mouse_button_event(0, True)
        self.frame()
        for t in np.linspace(0, 1, steps)[1:]:
            io.add_mouse_pos_event(float(x0 + (x1 - x0) * t), float(y0 + (y1 - y0) * t))
            self.frame()
        io.add_mouse_button_event(0, False)
        self.frame()

    def key(self, key, shift: bool = False, ctrl: bool = False) -> None:
        io = imgui.get_io()
        mods = [m for m, on in ((imgui.Key.mod_shift, shift), (imgui.Key.mod_ctrl, ctrl)) if on]
        for m in mods:
            io.add_key_event(m, True)
        io.add_key_event(key, True)
        self.frame()
        io.add_key_event(key, False)
        for m in mods:
            io.add_key_event(m, False)
        self.frame()

    def close(self) -> None:
        self.on_quit()
        imgui.backends.opengl3_shutdown()
        implot.destroy_context()
        imgui.destroy_context()
        self.target.release()


def run_headless(state, *, size=(1280, 800), script=None, screenshot: str | None = None, frames: int = 60,
                 ui_scale: float = 1.0) -> int:
    host = HeadlessBrowser(state, size, ui_scale=ui_scale)
    n = 0
    while True:
        host.frame(1 / 60)
        n += 1
        scripted = script is not None and script.step(host)
        if n >= frames and not scripted and host.may_end():
            break
    if screenshot:
        host.frame(1 / 60)
        host._save(host.image(), screenshot, "screenshot")
    host.close()
    return 0
