"""Headless GL: one standalone EGL context per process and the one offscreen target class."""

from __future__ import annotations

import moderngl
import numpy as np
from PIL import Image

_CONTEXT: moderngl.Context | None = None


def standalone_context() -> moderngl.Context:
    """The process's headless EGL context (OpenGL 3.3 core or later), created on first use.

    EGL only: never create a GLX (window) context after this in the same process.
    """
    global _CONTEXT
    if _CONTEXT is None:
        # moderngl's stub types `backend` as a dict; its documented value here is the string "egl".
        _CONTEXT = moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    return _CONTEXT


class OffscreenTarget:
    """The one offscreen framebuffer of ``size`` (width, height): what ``render_views`` and the contact sheet
    draw into (``samples`` > 1: multisampled, resolved on ``read``), what ImGui shows (``glo`` is the
    resolved texture's id: thumbnails, filmstrips) and what the headless host draws the whole UI into.

    ``fbo`` is the framebuffer to draw into; ``samples=0`` draws straight into the texture."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 4):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.samples = samples
        self.texture = ctx.texture(self.size, 4)
        self._owned: list = [self.texture]
        if samples:
            color = ctx.renderbuffer(self.size, 4, samples=samples)
            depth = ctx.depth_renderbuffer(self.size, samples=samples)
            self.fbo = ctx.framebuffer([color], depth)
            self.resolve_fbo = ctx.framebuffer([self.texture])
            self._owned += [color, depth, self.fbo, self.resolve_fbo]
        else:
            depth = ctx.depth_renderbuffer(self.size)
            self.fbo = self.resolve_fbo = ctx.framebuffer([self.texture], depth)
            self._owned += [depth, self.fbo]

    @property
    def glo(self) -> int:
        """The resolved texture's GL id (call :meth:`resolve` first when multisampled)."""
        return self.texture.glo

    def use(self) -> moderngl.Framebuffer:
        self.fbo.use()
        return self.fbo

    def resolve(self) -> None:
        if self.resolve_fbo is not self.fbo:
            self.ctx.copy_framebuffer(self.resolve_fbo, self.fbo)

    def read(self) -> np.ndarray:
        """Resolve and read back: ``(height, width, 3)`` uint8, row 0 at the top."""
        self.resolve()
        data = self.resolve_fbo.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def image(self) -> Image.Image:
        return Image.fromarray(self.read(), "RGB")

    def release(self) -> None:
        for obj in reversed(self._owned):
            obj.release()
        self._owned = []
