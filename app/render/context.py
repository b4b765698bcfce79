"""Headless GL: one standalone EGL context per process and multisampled offscreen targets."""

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
        _CONTEXT = moderngl.create_standalone_context(backend="egl", require=330)
    return _CONTEXT


class OffscreenTarget:
    """An MSAA framebuffer of ``size`` (width, height) plus a single-sample resolve target."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 4):
        self.ctx = ctx
        self.size = (int(size[0]), int(size[1]))
        samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.samples = samples
        self._color = ctx.renderbuffer(self.size, 4, samples=samples)
        self._depth = ctx.depth_renderbuffer(self.size, samples=samples)
        self.fbo = ctx.framebuffer([self._color], self._depth)
        if samples:
            self._resolved = ctx.renderbuffer(self.size, 4)
            self.resolve_fbo = ctx.framebuffer([self._resolved])
        else:
            self.resolve_fbo = self.fbo

    def use(self) -> moderngl.Framebuffer:
        self.fbo.use()
        return self.fbo

    def read(self) -> np.ndarray:
        """Resolve and read back: ``(height, width, 3)`` uint8, row 0 at the top."""
        if self.resolve_fbo is not self.fbo:
            self.ctx.copy_framebuffer(self.resolve_fbo, self.fbo)
        data = self.resolve_fbo.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def image(self) -> Image.Image:
        return Image.fromarray(self.read(), "RGB")

    def release(self) -> None:
        for obj in (self.fbo, self._color, self._depth):
            obj.release()
        if self.resolve_fbo is not self.fbo:
            self.resolve_fbo.release()
            self._resolved.release()


class TextureTarget:
    """A texture-backed framebuffer of ``size`` with depth, no MSAA: what ImGui can show (``glo`` is the
    texture id: thumbnails, filmstrips) and what the headless host draws the whole UI into (``read``)."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int]):
        self.size = (int(size[0]), int(size[1]))
        self.texture = ctx.texture(self.size, 4)
        self.depth = ctx.depth_renderbuffer(self.size)
        self.fbo = ctx.framebuffer([self.texture], self.depth)

    @property
    def glo(self) -> int:
        return self.texture.glo

    def use(self) -> moderngl.Framebuffer:
        self.fbo.use()
        return self.fbo

    def read(self) -> np.ndarray:
        """``(height, width, 3)`` uint8, row 0 at the top."""
        data = self.fbo.read(components=3, alignment=1)
        w, h = self.size
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def release(self) -> None:
        for o in (self.fbo, self.texture, self.depth):
            o.release()

