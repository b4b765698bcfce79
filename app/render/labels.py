"""Text on read-back images (pillow); headless outputs only, the browser labels with ImGui."""

from __future__ import annotations

from functools import lru_cache

from PIL import Image, ImageDraw, ImageFont


@lru_cache(maxsize=16)
def font(size: int = 14) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def gl_rect_to_box(rect, image_height: int) -> tuple[int, int, int, int]:
    """GL viewport (x, y-from-bottom, w, h) -> pillow box (left, top, right, bottom)."""
    x, y, w, h = rect
    return (x, image_height - y - h, x + w, image_height - y)


def text(draw: ImageDraw.ImageDraw, xy, s: str, *, size=14, fill=(30, 30, 35), anchor="la",
         box=False, bold=False) -> None:
    """Draw ``s`` at ``xy``; ``box`` puts a translucent white plate behind it for contrast."""
    f = font(size)
    if box:
        l, t, r, b = draw.textbbox(xy, s, font=f, anchor=anchor)
        draw.rounded_rectangle((l - 3, t - 2, r + 3, b + 2), radius=3, fill=(255, 255, 255, 200))
    draw.text(xy, s, font=f, fill=fill, anchor=anchor, stroke_width=1 if bold else 0, stroke_fill=fill)


def overlay(image: Image.Image) -> tuple[Image.Image, ImageDraw.ImageDraw]:
    """An RGBA layer the size of ``image`` to draw labels on (composite with :func:`flatten`)."""
    layer = Image.new("RGBA", image.size, (0, 0, 0, 0))
    return layer, ImageDraw.Draw(layer)


def flatten(image: Image.Image, layer: Image.Image) -> Image.Image:
    return Image.alpha_composite(image.convert("RGBA"), layer).convert("RGB")
