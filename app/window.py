"""The retrieval browser's window: ``mocapsphere-browser [DATA_DIR]`` and ``python -m app``.

Two hosts for the same UI (:class:`app.panels.layout.BrowserUI` over :class:`app.state.BrowserState`):

* :func:`run_window`: a GLFW window with imgui-bundle's own GLFW/OpenGL3 backends (no PyOpenGL), the
  scene drawn with moderngl on the window's context. The ImGui layout is kept in the per-user cache.
* :class:`HeadlessBrowser`: an EGL context and an offscreen framebuffer, display size and time set by
  hand, input through ``io.add_mouse_pos_event`` and friends: for tests, screenshots and benchmarks.

Scripted mode (both hosts): ``--script actions.json`` (a list of actions, see ``BrowserState.dispatch``,
plus ``{"frames": n}`` to let n frames pass, ``{"view": "grid"}``, ``{"screenshot": path}``), then
``--screenshot out.png`` after ``--frames N`` frames, then exit.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import imgui_bundle  # noqa: F401  - before glfw: points the glfw package at imgui-bundle's libglfw
import moderngl
import numpy as np
from imgui_bundle import imgui, implot
from PIL import Image

from app.panels.layout import BrowserUI
from app.panels.scene import BrowserScene
from app.state import BrowserState, cache_dir

AUTOSAVE_EVERY_S = 1.0


def _setup_imgui(ini: str | None) -> None:
    imgui.create_context()
    implot.create_context()
    io = imgui.get_io()
    io.config_flags |= imgui.ConfigFlags_.docking_enable
    io.set_ini_filename(ini or "")
    # A Python exception inside a panel leaves Begin/End unbalanced: let ImGui recover, not assert.
    io.config_error_recovery = True
    io.config_error_recovery_enable_assert = False
    imgui.style_colors_dark()
    st = imgui.get_style()
    st.window_rounding = 3.0
    # opaque panels: the scene's full clear never tints them, and llvmpipe blends less
    bg = st.color_(imgui.Col_.window_bg)
    st.set_color_(imgui.Col_.window_bg, imgui.ImVec4(bg.x, bg.y, bg.z, 1.0))
    st.frame_rounding = 2.0


class Script:
    """Scripted actions, applied one per frame so the UI draws in between (as a user would see)."""

    def __init__(self, actions: list[dict]):
        self.actions = list(actions)
        self.wait = 0

    def step(self, host) -> bool:
        """Apply the next action; False when none are left."""
        if self.wait > 0:
            self.wait -= 1
            return True
        if not self.actions:
            return False
        a = self.actions.pop(0)
        key = next(iter(a))
        if key == "frames":
            self.wait = int(a[key])
        elif key == "view":
            host.ui.view_mode = str(a[key])
        elif key == "screenshot":
            host.pending_screenshot = str(a[key])
        elif key == "contact_sheet":
            host.ui.request_contact_sheet = str(a[key])
        else:
            host.state.dispatch(a)
        return True


def load_script(path: str | Path) -> list[dict]:
    data = json.loads(Path(path).read_text())
    if not isinstance(data, list) or not all(isinstance(a, dict) and a for a in data):
        raise ValueError(f"{path}: a script is a JSON list of one-key objects")
    return data


class _Host:
    """What both hosts share: state, UI, scene, screenshots, contact sheets, autosave."""

    ctx: moderngl.Context
    state: BrowserState
    ui: BrowserUI
    pending_screenshot: str | None = None

    def _after_frame(self, read_screen) -> None:
        ui, s = self.ui, self.state
        for attr in ("pending_screenshot",):
            path = getattr(self, attr)
            if path:
                setattr(self, attr, None)
                self._save(read_screen(), path, "screenshot")
        if ui.request_screenshot:
            path, ui.request_screenshot = ui.request_screenshot, None
            self._save(read_screen(), path, "screenshot")
        if ui.request_contact_sheet:
            path, ui.request_contact_sheet = ui.request_contact_sheet, None
            try:
                if self.ui.scene is None:
                    raise RuntimeError("no 3D view")
                img = contact_sheet(self.ctx, self.ui.scene, s)
                self._save(img, path, "contact sheet")
            except Exception as exc:
                s.error(f"contact sheet: {exc}")
        now = time.monotonic()
        if now - getattr(self, "_last_autosave", 0.0) > AUTOSAVE_EVERY_S:
            self._last_autosave = now
            s.autosave()

    def _save(self, img, path: str, what: str) -> None:
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            (img if isinstance(img, Image.Image) else Image.fromarray(img)).save(path)
            self.state.info(f"{what} saved to {path}")
        except Exception as exc:
            self.state.error(f"{path}: {what} not saved: {exc}")


def make_scene(ctx, state) -> BrowserScene | None:
    """The 3D scene, or None (panels only, with the reason shown) when the renderer cannot start."""
    try:
        return BrowserScene(ctx)
    except Exception as exc:
        state.error(f"3D view unavailable: {exc.__class__.__name__}: {exc}")
        return None


def contact_sheet(ctx, scene: BrowserScene, state, cols: int = 4, tile=(300, 240), limit: int = 24) -> Image.Image:
    """All results (up to ``limit``) as labelled tiles: each the pose at its matched segment's middle."""
    from app.render.camera import OrbitCamera
    from app.render.context import OffscreenTarget
    from app.render.labels import flatten, gl_rect_to_box, overlay, text
    from app.render.scene import View

    rows = state.rows[:limit]
    if not rows:
        raise ValueError("no results to put on a contact sheet")
    n_rows = -(-len(rows) // cols)
    W, H = cols * tile[0], n_rows * tile[1]
    target = OffscreenTarget(ctx, (W, H))
    views, labels = [], []
    for i, row in enumerate(rows):
        r, c = divmod(i, cols)
        rect = (c * tile[0], H - (r + 1) * tile[1], tile[0] - 2, tile[1] - 2)
        m = state.motions.load_now(state.entry_abs(row.entry))
        tr = scene.track(m, color_index=0 if row.match == "similar" else 1)
        a, b = row.segment
        f = min((a + b) // 2, tr.frames - 1)
        cam = OrbitCamera()
        tr.segment = (min(a, tr.frames - 1), min(b, tr.frames - 1))
        scene.frame_tile(cam, tr, f, rect)
        views.append(View(rect, cam, [tr.figure(f, highlight=False)]))
        labels.append((rect, f"{i + 1}. {Path(row.file).stem}  {row.match.replace('_', ' ')}  {row.score:.2f}",
                       f"frames {a}-{b}"))
    scene.renderer.draw(views, target.use())
    img = target.image()
    target.release()
    layer, draw = overlay(img)
    for rect, t1, t2 in labels:
        l, t, r, b = gl_rect_to_box(rect, H)
        text(draw, (l + 6, t + 6), t1, box=True)
        text(draw, (l + 6, b - 20), t2, size=12, box=True)
    return flatten(img, layer)


# ---------------------------------------------------------------------------------------------
# headless host (EGL): tests, screenshots without X, benchmarks


class HeadlessBrowser(_Host):
    """The browser rendered into an offscreen framebuffer of ``size`` through EGL.

    ``frame(dt)`` runs one UI frame; ``click(x, y)``, ``drag(...)``, ``key(k)`` simulate input over
    consecutive frames; ``image()`` reads the last frame back as ``(h, w, 3)`` uint8.
    """

    def __init__(self, state: BrowserState, size=(1280, 800), ctx: moderngl.Context | None = None):
        from app.render.context import standalone_context

        self.ctx = ctx or standalone_context()
        self.size = size
        self.state = state
        _setup_imgui(None)
        imgui.backends.opengl3_init("#version 330")
        self.scene = make_scene(self.ctx, state)
        self.ui = BrowserUI(state, self.scene)
        self._color = self.ctx.texture(size, 4)
        self._depth = self.ctx.depth_renderbuffer(size)
        self.fbo = self.ctx.framebuffer([self._color], self._depth)
        self.frames = 0

    def frame(self, dt: float = 1 / 60) -> None:
        io = imgui.get_io()
        io.display_size = imgui.ImVec2(*self.size)
        io.delta_time = max(dt, 1e-4)
        self.state.update(dt)
        imgui.backends.opengl3_new_frame()
        imgui.new_frame()
        self.ui.frame()
        imgui.render()
        self.fbo.use()
        self.fbo.clear(*self.ui.clear_color())
        self.ui.draw_scene(self.fbo)
        self.fbo.use()
        self.fbo.viewport = (0, 0, *self.size)
        imgui.backends.opengl3_render_draw_data(imgui.get_draw_data())
        self.frames += 1
        self._after_frame(self.image)

    def image(self) -> np.ndarray:
        data = self.fbo.read(components=3, alignment=1)
        return np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], 3)[::-1].copy()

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

    def key(self, key, shift: bool = False) -> None:
        io = imgui.get_io()
        if shift:
            io.add_key_event(imgui.Key.mod_shift, True)
        io.add_key_event(key, True)
        self.frame()
        io.add_key_event(key, False)
        if shift:
            io.add_key_event(imgui.Key.mod_shift, False)
        self.frame()

    def close(self) -> None:
        imgui.backends.opengl3_shutdown()
        implot.destroy_context()
        imgui.destroy_context()
        for o in (self.fbo, self._color, self._depth):
            o.release()


# ---------------------------------------------------------------------------------------------
# the real window (GLFW)


def _idle(host) -> bool:
    """True when a frame would look like the last one: no playback, no background work."""
    s, ui = host.state, host.ui
    grid_playing = ui.view_mode == "grid" and s.grid_clock.playing and bool(s.rows)
    return not (s.clock.playing or grid_playing or s.indexing or s.motions.busy()
                or imgui.get_io().want_text_input)


def run_window(state: BrowserState, *, size=(1280, 800), script: Script | None = None,
               screenshot: str | None = None, frames: int | None = None, vsync: bool = True,
               stats: dict | None = None) -> int:
    """Open the window and run until closed (or, scripted, until the script and ``frames`` are done)."""
    import ctypes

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
    _setup_imgui(str(cache_dir() / "browser-layout.ini"))
    imgui.backends.glfw_init_for_opengl(ctypes.cast(window, ctypes.c_void_p).value, True)
    imgui.backends.opengl3_init("#version 330")

    host = _Host()
    host.ctx, host.state = ctx, state
    host.ui = BrowserUI(state, make_scene(ctx, state))
    host.pending_screenshot = None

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
            state.update(dt)
            imgui.backends.opengl3_new_frame()
            imgui.backends.glfw_new_frame()
            imgui.new_frame()
            host.ui.frame()
            imgui.render()
            t_ui = time.perf_counter()
            w, h = glfw.get_framebuffer_size(window)
            ctx.screen.use()
            ctx.screen.viewport = (0, 0, w, h)
            ctx.clear(*host.ui.clear_color())
            host.ui.draw_scene(ctx.screen)
            if sync:
                ctx.finish()
            t_scene = time.perf_counter()
            ctx.screen.use()
            ctx.screen.viewport = (0, 0, w, h)
            imgui.backends.opengl3_render_draw_data(imgui.get_draw_data())
            if sync:
                ctx.finish()
                phases.append((t_ui - now, t_scene - t_ui, time.perf_counter() - t_scene))
            n += 1
            scripted = script is not None and script.step(host)
            done = frames is not None and n >= frames and not scripted
            if done and screenshot:
                host.pending_screenshot = screenshot
            host._after_frame(read_screen)
            glfw.swap_buffers(window)
            times.append(time.perf_counter() - now)
            if done:
                break
    finally:
        state.autosave(force=bool(state.key_poses))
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


def run_headless(state: BrowserState, *, size=(1280, 800), script: Script | None = None,
                 screenshot: str | None = None, frames: int = 60) -> int:
    host = HeadlessBrowser(state, size)
    n = 0
    while True:
        host.frame(1 / 60)
        n += 1
        scripted = script is not None and script.step(host)
        if n >= frames and not scripted:
            break
    if screenshot:
        host.frame(1 / 60)
        host._save(host.image(), screenshot, "screenshot")
    host.close()
    return 0


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mocapsphere-browser",
                                description="Retrieval browser: mark key poses on a clip, tune delta, "
                                            "watch the retrieved motions side by side.")
    p.add_argument("data_dir", nargs="?", help="folder of motion files (labels.csv beside it is read); "
                                               "default: the folder opened last, on a first start the bundled CMU sample")
    p.add_argument("--query", help="load this query JSON after indexing (and run it)")
    p.add_argument("--script", help="JSON list of scripted actions (tests, screenshots)")
    p.add_argument("--screenshot", help="save a screenshot to this PNG at the end, then exit")
    p.add_argument("--frames", type=int, help="run this many frames (after the script), then exit")
    p.add_argument("--size", default="1280x800", help="window size WxH (default 1280x800)")
    p.add_argument("--headless", action="store_true", help="render offscreen through EGL (no display)")
    p.add_argument("--no-vsync", action="store_true", help="do not wait for vsync (benchmarks)")
    p.add_argument("--no-restore", action="store_true", help="do not restore the autosaved query")
    p.add_argument("--workers", type=int, help="indexing processes (default: all cores)")
    p.add_argument("--fps", type=float, help="frame rate of every file, overriding the files' (remembered per library)")
    p.add_argument("--fps-table", help="CSV file,fps of per-file rates (remembered per library)")
    p.add_argument("--skeletons", help="JSON or TOML role table for further skeletons (remembered per library)")
    p.add_argument("--asf", help="ASF skeleton for .amc files (remembered per library)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        size = tuple(int(v) for v in args.size.lower().split("x"))
        assert len(size) == 2
    except Exception:
        print(f"mocapsphere-browser: --size must be WxH, not {args.size!r}", file=sys.stderr)
        return 2
    state = BrowserState(workers=args.workers)
    if args.no_restore:
        state._restored = True
    actions = []
    if args.script:
        try:
            actions = load_script(args.script)
        except Exception as exc:
            print(f"mocapsphere-browser: {exc}", file=sys.stderr)
            return 2
    from app.startup import options_from_args, startup_library

    folder, options, why = startup_library(args.data_dir, options_from_args(args))
    if folder is not None:
        state.info(f"opening {folder}: {why}")
        state.open_library(folder, options=options)
        if args.script:
            actions.insert(0, {"wait_index": None})
    if args.query:
        actions += [{"wait_index": None}, {"load_query": args.query}]
    script = Script(actions) if actions else None
    frames = args.frames if args.frames is not None else (30 if (args.screenshot or args.script) else None)
    if args.headless:
        return run_headless(state, size=size, script=script, screenshot=args.screenshot, frames=frames or 60)
    return run_window(state, size=size, script=script, screenshot=args.screenshot, frames=frames,
                      vsync=not args.no_vsync)


if __name__ == "__main__":
    sys.exit(main())
