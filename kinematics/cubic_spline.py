"""Interpolating cubic splines with not-a-knot ends (the third derivative is
continuous at the second and the second-to-last knots), evaluated as
piecewise cubics and extended beyond the ends by the end pieces.

The same interpolant as SciPy's ``CubicSpline`` with its default ends, in
NumPy only: the solve path samples its time series with it, and importing
``scipy.interpolate`` would be most of a fast start (benchmarks/startup.md).

The knots' slopes ``s`` solve the tridiagonal system of the continuous
second derivative at the inner knots,
``h[i] s[i-1] + 2 (h[i-1] + h[i]) s[i] + h[i-1] s[i+1] =
3 (h[i] m[i-1] + h[i-1] m[i])`` (``h`` the intervals, ``m`` the chords'
slopes), closed at each end by the not-a-knot condition written so that the
system stays tridiagonal. Two knots give the chord, three the parabola.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mrsolve.models.functions import solve_tridiagonal

__all__ = ["CubicPieces", "cubic_spline"]


@dataclass(frozen=True, eq=False)
class CubicPieces:
    """A piecewise cubic: on ``[x[i], x[i+1]]``,
    ``y = c[0, i] + c[1, i] d + c[2, i] d^2 + c[3, i] d^3`` with ``d = t - x[i]``.

    Attributes:
        x: (n,) knots, increasing.
        c: (4, n - 1, ...) coefficients.
    """

    x: np.ndarray
    c: np.ndarray

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Values at `t`; shape ``t.shape + y.shape[1:]``."""
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.x, t, side="right") - 1, 0, self.x.size - 2)
        d = (t - self.x[i]).reshape(t.shape + (1,) * (self.c.ndim - 2))
        c = self.c[:, i]
        return c[0] + d * (c[1] + d * (c[2] + d * c[3]))


def cubic_spline(x: np.ndarray, y: np.ndarray) -> CubicPieces:
    """The not-a-knot cubic spline through ``(x[i], y[i, ...])``.

    Args:
        x: (n,) strictly increasing knots, n >= 2.
        y: (n, ...) values.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = x.size
    if x.ndim != 1 or n < 2 or y.shape[0] != n:
        raise ValueError(f"{x.size} knots (at least 2) but values of shape {y.shape}")
    h = np.diff(x)
    if not np.all(h > 0):
        raise ValueError("spline knots must strictly increase")
    flat = y.reshape(n, -1)
    hh = h[:, None]
    m = np.diff(flat, axis=0) / hh
    if n == 2:
        s = np.vstack([m, m])
    elif n == 3:
        # The parabola through the three points.
        curvature = (m[1] - m[0]) / (x[2] - x[0])
        s = np.vstack([m[0] - curvature * h[0], m[0] + curvature * h[0], m[1] + curvature * h[1]])
    else:
        s = _slopes(h, m)
    c2 = (3 * m - 2 * s[:-1] - s[1:]) / hh
    c3 = (s[:-1] + s[1:] - 2 * m) / hh**2
    c = np.stack([flat[:-1], s[:-1], c2, c3])
    return CubicPieces(x, c.reshape((4, n - 1) + y.shape[1:]))


def _slopes(h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Knot slopes (n, k) of the not-a-knot spline, n >= 4."""
    n = h.size + 1
    sub, diag, sup = np.zeros(n), np.zeros(n), np.zeros(n)
    rhs = np.zeros((n, m.shape[1]))
    diag[1:-1] = 2 * (h[:-1] + h[1:])
    sub[1:-1] = h[1:]
    sup[1:-1] = h[:-1]
    rhs[1:-1] = 3 * (h[1:, None] * m[:-1] + h[:-1, None] * m[1:])
    # Not-a-knot: the first two pieces are one cubic (and the last two).
    span = h[0] + h[1]
    diag[0], sup[0] = h[1], span
    rhs[0] = ((h[0] + 2 * span) * h[1] * m[0] + h[0] ** 2 * m[1]) / span
    span = h[-1] + h[-2]
    diag[-1], sub[-1] = h[-2], span
    rhs[-1] = (h[-1] ** 2 * m[-2] + (2 * span + h[-1]) * h[-2] * m[-1]) / span
    return solve_tridiagonal(sub, diag, sup, rhs)
