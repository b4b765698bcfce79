"""The GLFW host: a real window with imgui-bundle's own GLFW/OpenGL3 backends (no PyOpenGL), the scene
drawn with moderngl on the window's context, files and folders dropped on it handled by
:meth:`BrowserState.drop`, the UI scaled by the monitor's content scale (HiDPI) times ``--ui-scale``."""

from __future__ import annotations

import ctypes
import sys
import time

import imgui_bundle  # noqa: F401  - before glfw: points the glfw package at imgui-bundle's libglfw
import moderngl
import numpy as np
from imgui_bundle import imgui, implot

from app.hosts.base import Host, setup_imgui
from app.state import cache_dir


def _idle(host) -> bool:
    """True when a frame would look like the last one: no playback, no indexing, no motion loading.
    A background query or delta sweep does not count: the window then redraws at 4 Hz, leaving the
    interpreter to its thread, and shows its result within a quarter second of it landing."""
    s, ui = host.state, host.ui
    grid_playing = ui.view_mode == "grid" and s.results.grid_clock.playing and bool(s.results.rows)
    return not (s.playback.clock.playing or grid_playing or s.library.indexing or s.library.motions.busy()
                or ui.dialogs.busy or imgui.get_io().want_text_input)


def run_window(state, *, size=(1280, 800), script=None, screenshot: str | None = None, frames: int | None = None,
               vsync: bool = True, stats: dict | None = None, ui_scale: float = 1.0) -> int:
    """Open the window and run until closed (or, scripted, until the script and ``frames`` are done)."""
    import glfw

    if not glfw.init():
        print("mocapsphere-browser: cannot initialise GLFW (is there a display? try xvfb-run)", file=sys.stderr)
        return 2
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    window = glfw.create_window(size[0], size[1], "MocapSphere browser", None, None)
    if not window:
        glfw.terminate()
        print("mocapsphere-browser: cannot open a window", file=sys.stderr)
        return 2
    glfw.make_context_current(window)
    glfw.swap_interval(1 if vsync else 0)
    ctx = moderngl.create_context()
    setup_imgui(str(cache_dir() / "browser-layout.ini"))
    handle = ctypes.cast(window, ctypes.c_void_p).value
    assert handle is not None  # create_window raised otherwise
    imgui.backends.glfw_init_for_opengl(handle, True)
    imgui.backends.opengl3_init("#version 330")
    host = Host(ctx, state, ui_scale=ui_scale)
    host.ui.content_scale = float(max(glfw.get_window_content_scale(window)))

    def on_drop(_window, paths):  # GLFW's drop callback: folders, motion files, query files
        state.drop(list(paths))

    glfw.set_drop_callback(window, on_drop)  # type: ignore[arg-type]  # pyGLFW calls it (window, paths); its stub says (window, int, str)
    host.drop_callback = on_drop

    def on_content_scale(_window, xs, ys):  # moved to a monitor of another density
        host.ui.content_scale = float(max(xs, ys))

    glfw.set_window_content_scale_callback(window, on_content_scale)

    def read_screen():
        w, h = glfw.get_framebuffer_size(window)
        data = ctx.screen.read(viewport=(0, 0, w, h), components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    last = time.perf_counter()
    n = 0
    times, phases = [], []
    # phase timings need a GL sync after each phase; that stall costs a little, so it is optional
    sync = stats is not None and stats.get("sync_phases", True)
    try:
        while not glfw.window_should_close(window) and not host.ui.quit:
            if script is None and frames is None and _idle(host):
                glfw.wait_events_timeout(0.25)  # nothing moves: sleep until input (or a quarter second)
            else:
                glfw.poll_events()
            now = time.perf_counter()
            dt, last = now - last, now
            t0, t_ui, t_scene = host.render_frame(dt, imgui.backends.glfw_new_frame, ctx.screen,
                                           glfw.get_framebuffer_size(window), sync=sync)
            if sync:
                phases.append((t_ui - t0, t_scene - t_ui, time.perf_counter() - t_scene))
            n += 1
            scripted = script is not None and script.step(host)
            done = frames is not None and n >= frames and not scripted and host.may_end()
            if done and screenshot:
                host.pending_screenshot = screenshot
            host.after_frame(read_screen)
            glfw.swap_buffers(window)
            times.append(time.perf_counter() - now)
            if done:
                break
    finally:
        host.on_quit()
        if stats is not None:
            stats["frame_times"] = times
            stats["phases"] = phases  # (ui build, scene GL, imgui GL) seconds per frame
        imgui.save_ini_settings_to_disk(str(cache_dir() / "browser-layout.ini"))
        imgui.backends.opengl3_shutdown()
        imgui.backends.glfw_shutdown()
        implot.destroy_context()
        imgui.destroy_context()
        glfw.destroy_window(window)
        glfw.terminate()
    return 0
