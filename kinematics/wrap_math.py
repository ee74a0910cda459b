"""Vector geometry for the wrap algorithms, on stacks of 3-vectors (..., 3),
after OpenSim's ``WrapMath``.

Every function also takes complex arrays and keeps their imaginary parts
exact to first order (no ``abs``, no conjugates; decisions and thresholds
look at real parts only), so that the wrap algorithms built on them are
differentiated by the complex step: f(x + i h v) = f(x) + i h f'(x) v +
O(h^2), so ``Im f / h`` is the directional derivative to rounding, for any
h small enough (:data:`COMPLEX_STEP`). See Martins, Sturdza and Alonso
(2003), "The complex-step derivative approximation", ACM TOMS 29(3).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "COMPLEX_STEP",
    "EPS",
    "atan2",
    "closest_point_on_line",
    "cross",
    "dot",
    "dsign",
    "intersect_lines",
    "intersect_segment_plane",
    "norm",
    "normalize_or_zero",
    "rotate",
]

# Step of the complex-step derivatives [m or rad]: far below rounding of the
# real parts (1e-16 of ~0.1 m), far above underflow.
COMPLEX_STEP = 1e-20
# SimTK::Eps: NormalizeOrZero leaves shorter vectors zero.
EPS = float(np.finfo(float).eps)
# WrapMath's LINE_EPSILON and SimmMacros' ROUNDOFF_ERROR.
_LINE_EPSILON = 1e-5
_ROUNDOFF = 2e-13


def dot(a, b):
    """Row-wise dot product (..., 3) x (..., 3) -> (...)."""
    return np.einsum("...i,...i->...", a, b)


def cross(a, b):
    """Row-wise cross product of (..., 3) stacks (broadcasting)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def norm(a):
    """Euclidean norm, complex-step safe: sqrt(a . a), not |a|."""
    return np.sqrt(dot(a, a))


def normalize_or_zero(a):
    """(a / |a|, |a|), with a zero vector where |a| < EPS (WrapMath::NormalizeOrZero)."""
    mag = norm(a)
    ok = np.real(mag) >= EPS
    if ok.all():
        return a / mag[..., None], mag
    return a * np.where(ok, 1.0 / np.where(ok, mag, 1.0), 0.0)[..., None], mag


def dsign(x):
    """OpenSim's DSIGN: +1 where the real part is >= 0, else -1."""
    return np.where(np.real(x) >= 0.0, 1, -1)


def atan2(y, x):
    """arctan2 of real parts, with the first-order imaginary part
    (x Im y - y Im x) / (x^2 + y^2) for complex arguments."""
    yr, xr = np.real(y), np.real(x)
    angle = np.arctan2(yr, xr)
    if not (np.iscomplexobj(y) or np.iscomplexobj(x)):
        return angle
    return angle + 1j * (xr * np.imag(y) - yr * np.imag(x)) / (xr * xr + yr * yr)


def rotate(v, axis, angle):
    """v rotated by `angle` [rad] about the unit `axis` (Rodrigues)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + cross(axis, v) * s + axis * (dot(axis, v)[..., None] * (1.0 - c))


def closest_point_on_line(point, line_point, line):
    """The point of the line through `line_point` along `line` (not
    necessarily unit; a zero `line` gives `line_point`) closest to `point`,
    and its parameter in units of |line| (WrapMath::GetClosestPointOnLineToPoint)."""
    unit, mag = normalize_or_zero(line)
    t = dot(point - line_point, unit)
    closest = line_point + t[..., None] * unit
    return closest, t / np.where(np.real(mag) > 0, mag, 1.0)


def intersect_lines(p1, p2, p3, p4):
    """Closest points of the lines p1p2 and p3p4 (WrapMath::IntersectLines).

    Returns (on12, s, on34, t, ok): on12 = p1 + s (p2 - p1), on34 = p3 + t (p4 -
    p3); where the lines are parallel (ok false) s and t are NaN."""
    v1, mag1 = normalize_or_zero(p2 - p1)
    v2, mag2 = normalize_or_zero(p4 - p3)
    c = cross(v1, v2)
    denom = dot(c, c)
    ok = np.abs(np.real(denom)) > _ROUNDOFF
    denom = np.where(ok, denom, np.nan)
    d = p3 - p1
    # det of the rows (d, v, c) = d . (v x c)
    t = dot(d, cross(v1, c)) / denom
    s = dot(d, cross(v2, c)) / denom
    on34 = p3 + t[..., None] * v2
    on12 = p1 + s[..., None] * v1
    return on12, s / mag1, on34, t / mag2, ok


def intersect_segment_plane(a, b, normal, d):
    """Where the segment ab meets the plane normal . x + d = 0, within
    WrapMath's 1e-5 tolerances (WrapMath::IntersectLineSegPlane).

    Returns (ok, point)."""
    v = b - a
    along = dot(v, normal)
    ok = np.abs(np.real(along)) >= _LINE_EPSILON
    t = (-d - dot(normal, a)) / np.where(ok, along, 1.0)
    ok &= (np.real(t) >= -_LINE_EPSILON) & (np.real(t) <= 1.0 + _LINE_EPSILON)
    return ok, a + t[..., None] * v
