"""Wrapping a path segment over a sphere, as OpenSim 4.6's
``WrapSphere::wrapLine`` does it (transcribed from its description of the
algorithm, in NumPy, for many segments at once).

The sphere is centred on its frame's origin. A segment p->s:

1. does not wrap (``inside``) if p or s lies inside the sphere;
2. does not wrap unless it crosses the sphere (both intersections of its
   line with the sphere between p and s);
3. wraps in the plane through p, s and the centre: from each end, the two
   tangent points in that plane; of the four pairs, the one whose radii are
   closest in direction (a great-circle arc of less than half a turn);
   the status is ``wrapped`` (another segment of the path may still wrap
   with less added length);
4. with a quadrant (axis k, sign +-1): if either end is on the active side,
   ``mandatory`` when the line's point closest to the centre lies within the
   sphere and less than 1 m (OpenSim compares that distance with 1, in
   metres) from p towards s, else ``wrapped`` only when the ends are on
   opposite sides and that closest point is on the inactive side, else no
   wrap; if an end is on the inactive side, the tangent points are instead
   those facing the centre, swapped to the other pair when the path would
   bend away from the active side, and the arc goes round the far side when
   the tangent points turn back on the path;
5. the arc length is radius * angle between the tangent radii.

Two places differ from OpenSim on purpose or keep its numbers:

- Far-side arcs: OpenSim sets the angle to -(2 pi - angle), so such a wrap
  has a NEGATIVE length; kept, for parity (the path length is then shorter
  than the straight line through the tangent points).
- A segment whose line passes within 1e-5 (relative) of the centre has no
  plane through p, s and the centre: OpenSim then reuses the tangent points
  of the previous call (a result that depends on the history of calls);
  here the plane is the one holding the segment and the frame axis least
  aligned with it, so results depend on the pose only.
- The surface points OpenSim draws turn by the angle in degrees where it
  means radians (display only); here they follow the arc.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.model import WrapSphere

from .wrap_math import cross, dot, dsign, norm, normalize_or_zero
from .wrap_segment import STATUS_CODES, SegmentWrap, WrapRows, segment_wrap_from_rows

__all__ = ["wrap_sphere", "sphere_rows"]

NO_WRAP, INSIDE, WRAPPED, MANDATORY = (
    STATUS_CODES[k] for k in ("no_wrap", "inside", "wrapped", "mandatory")
)
# Below this |(p - s)/|p - s| x s/|s||, OpenSim finds no wrapping plane.
_DEGENERATE_PLANE = 1e-5


def wrap_sphere(obj: WrapSphere, p, s, method: str = "hybrid") -> SegmentWrap:
    """Wrap the segment p->s (3,) [m, sphere frame] over sphere `obj`
    (`method` is unused: OpenSim's sphere has one method)."""
    del method

    def rows(p_rows, s_rows):
        n = p_rows.shape[0]
        return sphere_rows(
            p_rows,
            s_rows,
            np.full(n, obj.radius),
            np.full(n, obj.wrap_axis),
            np.full(n, obj.wrap_sign),
        )

    return segment_wrap_from_rows(rows, p, s)


def sphere_rows(p1, p2, radius, wrap_axis, wrap_sign) -> WrapRows:
    """:func:`wrap_sphere` for n segments at once (complex-step safe).

    Args:
        p1, p2: (n, 3) segment ends in each sphere's frame [m].
        radius: (n,) [m].
        wrap_axis, wrap_sign: (n,) quadrant axis and sign (sign 0: all).
    """
    with np.errstate(all="ignore"):
        return _rows(p1, p2, radius, wrap_axis, wrap_sign)


def _rows(p1, p2, radius, wrap_axis, wrap_sign) -> WrapRows:
    n = p1.shape[0]
    idx = np.arange(n)
    status = np.full(n, WRAPPED)
    done = np.zeros(n, dtype=bool)

    def finish(mask, code):
        status[mask & ~done] = code
        done[mask] = True

    d1, d2 = norm(p1), norm(p2)
    finish((np.real(d1) < radius) | (np.real(d2) < radius), INSIDE)
    # Where the line p1 + l (p2 - p1)... OpenSim parametrizes from p2:
    # x = p2 + l (p1 - p2); both roots must lie strictly between the ends.
    ri = p1 - p2
    a = dot(ri, ri)
    b = 2.0 * dot(p2, ri)
    c = dot(p2, p2) - radius**2
    disc = np.real(b * b - 4.0 * a * c)
    root = np.sqrt(np.maximum(disc, 0.0))
    l1 = (-np.real(b) + root) / (2.0 * np.real(a))
    l2 = (-np.real(b) - root) / (2.0 * np.real(a))
    between = (0.0 < l1) & (l1 < 1.0) & (0.0 < l2) & (l2 < 1.0)
    finish((disc < 0.0) | ~between | (l1 < l2), NO_WRAP)

    line, _ = normalize_or_zero(ri)  # from p2 towards p1
    toward2, _ = normalize_or_zero(p2)
    hp2 = cross(line, toward2)
    degenerate = np.real(norm(hp2)) < _DEGENERATE_PLANE
    plane = np.where(degenerate[:, None], cross(line, _least_aligned_axis(line)), hp2)
    normal, _ = normalize_or_zero(plane)
    r1a, r1b, r1am, r1bm = _tangents(p1, d1, normal, radius)
    r2a, r2b, r2am, r2bm = _tangents(p2, d2, normal, radius)

    j1, j2, j3, j4 = (
        np.real(dot(u, v)) for u, v in ((r1am, r2am), (r1am, r2bm), (r1bm, r2am), (r1bm, r2bm))
    )
    first_a = ((j1 > j2) & (j1 > j3) & (j1 > j4)) | ((j2 > j3) & (j2 > j4))
    second_a = (j1 > j2) & (j1 > j3) & (j1 > j4) | ~((j2 > j3) & (j2 > j4)) & (j3 > j4)
    r1, r11 = _pick(first_a, r1a, r1b)
    r2, r22 = _pick(second_a, r2a, r2b)

    constrained = wrap_sign != 0
    side = lambda v: dsign(v[idx, wrap_axis])  # noqa: E731
    sign1, sign2 = side(p1), side(p2)
    c = constrained & ~done
    either_active = (sign1 == wrap_sign) | (sign2 == wrap_sign)
    # The line's point closest to the centre, and how far it lies from p1
    # towards p2 [m].
    tt = dot(p1, line)
    mm = p1 - tt[:, None] * line
    hits = (np.real(dot(mm, mm)) < radius**2) & (np.real(tt) > 0.0) & (np.real(tt) < 1.0)
    status[c & either_active & hits & ~done] = MANDATORY
    across = (sign1 != sign2) & (side(mm) != wrap_sign)
    finish(c & either_active & ~hits & ~across, NO_WRAP)

    far_side = np.zeros(n, dtype=bool)
    k = c & ~done & ((sign1 != wrap_sign) | (sign2 != wrap_sign))
    wrapaxis = np.zeros((n, 3))
    wrapaxis[idx, wrap_axis] = wrap_sign
    inward, _ = normalize_or_zero(-p1 - p2)
    r1k, r11k = _pick(np.real(dot(r1am, inward)) > np.real(dot(r1bm, inward)), r1a, r1b)
    r2k, r22k = _pick(np.real(dot(r2am, inward)) > np.real(dot(r2bm, inward)), r2a, r2b)
    bend, _ = normalize_or_zero((r1k - p1) + (r2k - p2))
    flip = (np.real(dot(bend, wrapaxis)) < 0.0)[:, None]
    r1k, r2k = np.where(flip, r11k, r1k), np.where(flip, r22k, r2k)
    sum_musc = (r1k - p1) + (r2k - p2)
    far_side |= k & (np.real(dot(r1k + r2k, sum_musc)) < 0.0)
    r1 = np.where(k[:, None], r1k, r1)
    r2 = np.where(k[:, None], r2k, r2)

    wrap = ~done
    r1n, _ = normalize_or_zero(r1)
    r2n, _ = normalize_or_zero(r2)
    angle = _arccos(dot(r1n, r2n))
    angle = np.where(far_side, -(2.0 * np.pi - angle), angle)
    axis, _ = normalize_or_zero(cross(r1n, r2n))
    nan = np.full(3, np.nan)
    keep = wrap[:, None]
    return WrapRows(
        status=status,
        r1=np.where(keep, r1, nan),
        r2=np.where(keep, r2, nan),
        length=np.where(wrap, radius * angle, 0.0),
        screw_axis=np.where(keep, axis, 0.0),
        screw_angle=np.where(wrap, angle, 0.0),
        screw_shift=np.zeros((n, 3)),
    )


def _tangents(p, dist, normal, radius):
    """The two tangent points from p to the sphere's great circle in the
    plane of unit `normal` through the centre, and their unit radii."""
    y, _ = normalize_or_zero(-p)
    z = cross(normal, y)
    half = np.arcsin(radius / dist)  # the angle at p between centre and tangent
    reach = (dist * np.cos(half))[:, None]
    cos, sin = np.cos(half)[:, None], np.sin(half)[:, None]
    ra = p + (cos * y - sin * z) * reach
    rb = p + (cos * y + sin * z) * reach
    return ra, rb, normalize_or_zero(ra)[0], normalize_or_zero(rb)[0]


def _pick(take_a, a, b):
    """(a where take_a else b, the other one)."""
    m = take_a[:, None]
    return np.where(m, a, b), np.where(m, b, a)


def _least_aligned_axis(v):
    """Per row, the unit frame axis least aligned with v."""
    k = np.argmin(np.abs(np.real(v)), axis=1)
    return np.eye(3)[k]


def _arccos(x):
    """arccos, complex-step safe, with the real part clipped to [-1, 1] so
    rounding never yields NaN for parallel radii."""
    if not np.iscomplexobj(x):
        return np.arccos(np.clip(x, -1.0, 1.0))
    xr = np.clip(np.real(x), -1.0, 1.0)
    return np.arccos(xr) - 1j * np.imag(x) / np.sqrt(np.maximum(1.0 - xr * xr, 1e-300))
