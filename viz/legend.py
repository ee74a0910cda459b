"""The scene's legend as a PNG image (drawn with Pillow, which Meshcat
requires), shown on a plane in the live viewer; the HTML page draws the same
legend as an overlay instead (:mod:`mrsolve.viz.html`)."""

from __future__ import annotations

import io

import numpy as np

from .colormap import GREY, GRF_COLOR, WRAP_COLOR, colormap

__all__ = ["legend_png", "LEGEND_SIZE"]

#: (width, height) of the image [px].
LEGEND_SIZE = (640, 250)


def legend_png(
    solved: int, total: int, newtons_per_metre: float, radius_mm: float, wraps: int = 0
) -> bytes:
    """The legend: the activation colormap from 0 to 1 with ticks, the grey
    of muscles not in the solution, the force arrows' color and scale, and
    (when the scene has `wraps` wrap surfaces) how to hide those."""
    from PIL import Image, ImageDraw, ImageFont

    w, h = LEGEND_SIZE
    img = Image.new("RGBA", (w, h), (255, 255, 255, 225))
    draw = ImageDraw.Draw(img)
    try:
        font = ImageFont.load_default(size=24)
        small = ImageFont.load_default(size=20)
    except TypeError:  # Pillow < 10.1: one bitmap size
        font = small = ImageFont.load_default()
    ink = (17, 17, 17, 255)
    draw.text((20, 12), "muscle activation (viridis)", fill=ink, font=font)
    x0, x1, y0, y1 = 20, w - 40, 50, 82
    ramp = (255 * colormap(np.linspace(0.0, 1.0, x1 - x0))).astype(np.uint8)
    bar = np.broadcast_to(ramp[None], (y1 - y0, x1 - x0, 3))
    img.paste(Image.fromarray(np.ascontiguousarray(bar), "RGB"), (x0, y0))
    draw.rectangle((x0 - 1, y0 - 1, x1, y1), outline=ink, width=1)
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        x = x0 + v * (x1 - x0 - 1)
        draw.line((x, y1, x, y1 + 6), fill=ink, width=2)
        label = f"{v:g}"
        tw = draw.textlength(label, font=small)
        draw.text((x - tw / 2, y1 + 8), label, fill=ink, font=small)

    def swatch(y: int, rgb, text: str) -> None:
        c = tuple(int(255 * v) for v in rgb) + (255,)
        draw.rectangle((20, y + 6, 60, y + 18), fill=c, outline=ink)
        draw.text((72, y), text, fill=ink, font=small)

    swatch(128, GREY, f"not in the solution ({total - solved} of {total} muscles)")
    swatch(160, GRF_COLOR, f"ground reaction force, 1 m per {newtons_per_metre:g} N")
    draw.text((20, 194), f"tube radius {radius_mm:g} mm x (1 + F_T / F_M0)", fill=ink, font=small)
    if wraps:
        swatch(222, WRAP_COLOR, f"{wraps} wrap surfaces: controls, mrsolve > wrap_surfaces")
    out = io.BytesIO()
    img.save(out, format="PNG")
    return out.getvalue()
