"""What both hosts share: ImGui set-up, the frame sequence, screenshots, contact sheets, autosave, drops."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import moderngl
from imgui_bundle import imgui, implot
from PIL import Image

from app.panels.layout import BrowserUI
from app.scene import BrowserScene
from app.panels.style import apply_style, load_font

AUTOSAVE_EVERY_S = 1.0
#: A run told to end after a number of frames (``--frames``, ``--screenshot``) first waits up to this
#: long for the motions still loading (the grid's tiles): a headless screenshot of a fresh result was
#: eight "loading..." tiles of nine.
SETTLE_S = 10.0
#: How long one :meth:`Host.may_end` call blocks for the loads (a window still redraws at 20 Hz).
WAIT_SLICE_S = 0.05
#: How long a quit waits for a cancelled index build to end (the files being read, or a write under way).
STOP_INDEX_S = 30.0


def setup_imgui(ini: str | None) -> None:
    imgui.create_context()
    implot.create_context()
    io = imgui.get_io()
    io.config_flags |= imgui.ConfigFlags_.docking_enable
    io.set_ini_filename(ini or "")
    # A Python exception inside a panel leaves Begin/End unbalanced: let ImGui recover, not assert.
    io.config_error_recovery = True
    io.config_error_recovery_enable_assert = False
    load_font()
    apply_style(1.0)


def make_scene(ctx, state) -> BrowserScene | None:
    """The 3D scene, or None (panels only, with the reason shown) when the renderer cannot start."""
    try:
        return BrowserScene(ctx)
    except Exception as exc:  # noqa: BLE001 - any GL failure: the panels still work
        state.messages.error(f"3D view unavailable: {exc.__class__.__name__}: {exc}")
        return None


class Host:
    """One UI over ``state`` drawn on ``ctx``; subclasses supply the backend's new-frame call, the
    target framebuffer and how to read the screen back."""

    def __init__(self, ctx: moderngl.Context, state, *, ui_scale: float = 1.0):
        self.ctx = ctx
        self.state = state
        self.scene = make_scene(ctx, state)
        self.ui = BrowserUI(state, self.scene)
        self.ui.ui_scale = float(ui_scale)
        self.pending_screenshot: str | None = None
        self.drop_callback: Callable | None = None  # the GLFW host's registered drop callback
        self._last_autosave = 0.0
        self._ending_since: float | None = None  # when a frame-counted run could first have ended
        self._announced: set[str] = set()  # slow outputs whose "rendering..." frame has been drawn

    # -- the frame, the same in both hosts ------------------------------------------------------

    def render_frame(self, dt: float, backend_new_frame: Callable[[], None], target, size, *, sync: bool = False):
        """Update the state, build the UI, draw the scene and the UI into ``target`` of ``size``.

        Returns (t_start, t_ui_built, t_scene_drawn) from ``time.perf_counter``; with ``sync`` the GL
        work of each phase is finished before its time is taken (benchmarks)."""
        t0 = time.perf_counter()
        self.state.update(dt)
        self.ui.prepare()
        imgui.backends.opengl3_new_frame()
        backend_new_frame()
        imgui.new_frame()
        self.ui.frame()
        imgui.render()
        t_ui = time.perf_counter()
        target.use()
        self.ctx.viewport = viewport = (0, 0, int(size[0]), int(size[1]))
        self.ctx.clear(*self.ui.clear_color())
        self.ui.draw_scene(target)
        if sync:
            self.ctx.finish()
        t_scene = time.perf_counter()
        target.use()
        self.ctx.viewport = viewport
        imgui.backends.opengl3_render_draw_data(imgui.get_draw_data())
        if sync:
            self.ctx.finish()
        return t0, t_ui, t_scene

    def may_end(self) -> bool:
        """Whether a run that has drawn its frames may end now: no motion is loading any more, no query
        is computing on a thread (``query.run_soon``) and no delta sweep is running in the background
        (``evaluation.BACKGROUND_SWEEP_FRAMES``: a headless screenshot of a large library's Evaluation
        panel showed "sweeping over delta..."), or it has
        waited ``SETTLE_S`` (it never hangs on a load). While motions load it blocks up to
        ``WAIT_SLICE_S`` for them instead of returning at once: a headless host then drew frames flat
        out while it waited, holding the interpreter lock, and the loader thread starved (a CMU walk
        grid's 07_02 loaded in 2.6 s instead of 0.4 s, 09_12 in 2.4 s instead of 0.3 s; the whole run
        7.4 s on an empty cache)."""
        now = time.monotonic()
        if self._ending_since is None:
            self._ending_since = now
        if now - self._ending_since > SETTLE_S:
            return True
        if not self.state.library.motions.wait_idle(WAIT_SLICE_S):
            return False
        job = self.state.query_job  # a query on a thread (query.run_soon): it lands at the next update
        if job is not None:
            job.done.wait(WAIT_SLICE_S)
            return False
        evaluation = self.state.evaluation
        if evaluation.sweeping:
            evaluation.wait(WAIT_SLICE_S)
        return not evaluation.sweeping

    def on_quit(self) -> None:
        """What both hosts do as they close: the autosave of the query as it is now, even when the
        last periodic autosave was under ``AUTOSAVE_EVERY_S`` ago (forced while key poses are
        marked), then a running index build cancelled (up to ``STOP_INDEX_S``; the folder is already
        remembered, so the next start opens it again)."""
        self.state.autosave(force=bool(self.state.session.key_poses))
        self.state.library.stop(STOP_INDEX_S)

    def drop(self, paths) -> None:
        """Paths dropped on the window: through the GLFW callback when there is one (the same code a
        real drop runs), else straight to the state."""
        if self.drop_callback is not None:
            self.drop_callback(None, list(paths))
        else:
            self.state.drop(list(paths))

    def after_frame(self, read_screen) -> None:
        ui, s = self.ui, self.state
        if self.pending_screenshot:
            path, self.pending_screenshot = self.pending_screenshot, None
            self._save(read_screen(), path, "screenshot")
        if ui.request_screenshot:
            path, ui.request_screenshot = ui.request_screenshot, None
            self._save(read_screen(), path, "screenshot")
        self._slow_output("request_contact_sheet", self._contact_sheet,
                          lambda: f"rendering the contact sheet of {min(len(s.results.rows), SHEET_LIMIT)} results...")
        self._slow_output("request_grid_video", self._grid_video,
                          lambda: f"rendering the grid video ({len(s.results.grid_rows())} results, 4 s)...")
        now = time.monotonic()
        if now - self._last_autosave > AUTOSAVE_EVERY_S:
            self._last_autosave = now
            s.autosave()

    def _slow_output(self, request: str, make: Callable[[str], None], notice: Callable[[], str]) -> None:
        """A slow output asked for by ``ui.<request>`` (its path): one frame first says it is coming
        (the dialog that asked is gone by then), the next frame makes it."""
        path = getattr(self.ui, request)
        if not path:
            return
        if request not in self._announced:
            self.state.messages.info(notice())
            self._announced.add(request)
            return
        self._announced.discard(request)
        setattr(self.ui, request, None)
        make(path)

    def _contact_sheet(self, path: str) -> None:
        from app.render.sheet import browser_contact_sheet

        s = self.state
        try:
            if self.scene is None:
                raise RuntimeError("no 3D view")
            img, shown = browser_contact_sheet(self.ctx, self.scene, s, limit=SHEET_LIMIT)
        except Exception as exc:  # noqa: BLE001 - reported, never a crash
            s.messages.error(f"contact sheet: {exc}")
            return
        note = f" ({shown} of {len(s.results.rows)} results: the first {shown})" if shown < len(s.results.rows) else \
            f" ({shown} results)"
        self._save(img, path, "contact sheet", note)

    def _grid_video(self, path: str) -> None:
        from app.render.sheet import browser_grid_frames
        from app.render.video import save_animation

        s = self.state
        try:
            if self.scene is None:
                raise RuntimeError("no 3D view")
            p = Path(path).expanduser()
            p.parent.mkdir(parents=True, exist_ok=True)
            frames = browser_grid_frames(self.ctx, self.scene, s)
            save_animation(frames, p, 15)
        except Exception as exc:  # noqa: BLE001 - reported (no ffmpeg, full disk...), never a crash
            s.messages.error(f"grid video not saved: {exc}")
            return
        shown = s.results.grid_rows()
        s.messages.info(f"grid video saved to {p.resolve()} ({len(frames)} frames, results {shown[0] + 1}-"
                        f"{shown[-1] + 1})")

    def _save(self, img, path: str, what: str, note: str = "") -> None:
        try:
            p = Path(path).expanduser()
            p.parent.mkdir(parents=True, exist_ok=True)
            (img if isinstance(img, Image.Image) else Image.fromarray(img)).save(p)
            self.state.messages.info(f"{what} saved to {p.resolve()}{note}")
        except Exception as exc:  # noqa: BLE001 - a bad path or full disk is a message
            self.state.messages.error(f"{path}: {what} not saved: {exc}")


SHEET_LIMIT = 48
