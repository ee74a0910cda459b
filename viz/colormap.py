"""The activation colormap of the scene and its legend.

Activations are colored with **viridis** (van der Walt and Smith's
perceptually uniform map, matplotlib's default) from 0 (dark purple) to 1
(yellow), interpolated linearly between the 17 samples below (matplotlib's
viridis at 0, 1/16, ..., 1). Values outside [0, 1] are clipped. Muscles that
are not part of the solution are drawn :data:`GREY`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "VIRIDIS",
    "GREY",
    "GRF_COLOR",
    "BONE_COLOR",
    "WRAP_COLOR",
    "WRAP_OPACITY",
    "colormap",
    "css_gradient",
    "hex_color",
    "is_high_end",
]

#: viridis at 17 evenly spaced values in [0, 1], RGB in [0, 1].
VIRIDIS = np.array(
    [
        (0.2670, 0.0049, 0.3294),
        (0.2823, 0.0950, 0.4173),
        (0.2788, 0.1755, 0.4834),
        (0.2590, 0.2515, 0.5247),
        (0.2297, 0.3224, 0.5457),
        (0.1994, 0.3876, 0.5546),
        (0.1727, 0.4488, 0.5579),
        (0.1490, 0.5081, 0.5573),
        (0.1276, 0.5669, 0.5506),
        (0.1206, 0.6258, 0.5335),
        (0.1579, 0.6838, 0.5017),
        (0.2461, 0.7389, 0.4520),
        (0.3692, 0.7889, 0.3829),
        (0.5160, 0.8312, 0.2943),
        (0.6785, 0.8637, 0.1895),
        (0.8456, 0.8873, 0.0997),
        (0.9932, 0.9062, 0.1439),
    ]
)
VIRIDIS.setflags(write=False)

#: Muscles without a solution (not among the solved muscles).
GREY = (0.55, 0.55, 0.55)
#: Ground reaction force arrows (a red that viridis never takes).
GRF_COLOR = (0.86, 0.08, 0.12)
#: Bone meshes.
BONE_COLOR = (0.93, 0.90, 0.83)
#: Wrap surfaces: a pale, unsaturated steel blue (neither bone, nor grey
#: muscle, nor any viridis or force color), drawn translucent with this
#: opacity so the muscle tubes on and behind them stay visible.
WRAP_COLOR = (0.62, 0.72, 0.82)
WRAP_OPACITY = 0.3


def colormap(values) -> np.ndarray:
    """RGB in [0, 1] of `values` (any shape) under viridis over [0, 1];
    the result has shape ``values.shape + (3,)``."""
    v = np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(VIRIDIS))
    flat = v.ravel()
    rgb = np.column_stack([np.interp(flat, knots, VIRIDIS[:, k]) for k in range(3)])
    return rgb.reshape(*v.shape, 3)


def hex_color(rgb) -> str:
    """``#rrggbb`` of an RGB triple in [0, 1]."""
    r, g, b = (int(round(255 * float(np.clip(c, 0.0, 1.0)))) for c in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def css_gradient(direction: str = "to right") -> str:
    """A CSS ``linear-gradient`` drawing the colormap from 0 to 1."""
    stops = ", ".join(
        f"{hex_color(c)} {100 * k / (len(VIRIDIS) - 1):.2f}%" for k, c in enumerate(VIRIDIS)
    )
    return f"linear-gradient({direction}, {stops})"


def is_high_end(rgb: np.ndarray) -> np.ndarray:
    """Whether pixels (..., 3) [0-255] show the colormap's high end (viridis
    above about 0.8: yellow-green to yellow), under any white lighting.

    The test is on hue and saturation, which white lights leave unchanged:
    hue between 45 and 95 degrees, saturation at least 0.55, value at least
    0.35. Bones (unsaturated), the background, the grey muscles, the red force
    arrows and the colormap below about 0.75 (purple, blue, teal, green) fail
    it."""
    c = np.asarray(rgb, dtype=float)[..., :3] / 255.0
    mx, mn = c.max(axis=-1), c.min(axis=-1)
    delta = mx - mn
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    safe = np.where(delta > 0, delta, 1.0)
    hue = np.where(
        mx == r,
        (60.0 * (g - b) / safe) % 360.0,
        np.where(mx == g, 60.0 * (b - r) / safe + 120.0, 60.0 * (r - g) / safe + 240.0),
    )
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return (delta > 0) & (hue >= 45.0) & (hue <= 95.0) & (sat >= 0.55) & (mx >= 0.35)
