"""A straight path segment wrapped over a torus, as OpenSim 4.6's WrapTorus
does it.

The torus lies about the z axis of its frame, its tube (radius
``inner_radius``) around the centre circle of radius ``outer_radius`` in
the plane z = 0. OpenSim does not wrap over the torus itself
(``WrapTorus::wrapLine``):

1. It looks for the point of the segment's line nearest the centre circle,
   by a 1-D least-squares solve (MINPACK's lmdif, from each end of the
   segment in turn) of a residual meant as d/du of the squared distance from
   the line point at u to the circle; as written it is that derivative for a
   circle of twice the radius (the tube term counts twice), and it is
   transcribed so here. Of the two results (distance to the true circle
   decides) the nearer, or with a quadrant the one on the allowed side
   (none there: "no_wrap"); the nearest point c of the centre circle to it.
2. A cylinder of the tube's radius, 10 km long, along the circle's tangent
   at c, with quadrant "+x" of its own frame (whose x points from c to the
   torus axis: the path passes on the inside of the ring), wraps the
   segment (:func:`~.wrap_cylinder.cylinder_rows`, with OpenSim's tangency
   refinement when the path has several wraps).
3. The answer is "wrapped" whatever the cylinder did: when the cylinder does
   not wrap, OpenSim still says "wrapped" but gives no tangent points (NaN
   here, length 0), so the path-level choice never takes it (its added
   length is NaN) while its status still counts as OpenSim counts it.

Like the cylinder, everything is complex-step safe (decisions on real
parts; the root is polished by Newton steps in complex arithmetic), so the
derivatives come from :func:`~.wrap_segment.segment_wrap_from_rows`. OpenSim
keeps nothing between calls that this uses (the cylinder overwrites the
previous wrap it copies in), so this is a pure function.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.model import WrapTorus

from .wrap_cylinder import cylinder_rows
from .wrap_math import cross, dot, dsign, norm, normalize_or_zero
from .wrap_segment import STATUS_CODES, SegmentWrap, WrapRows, segment_wrap_from_rows

__all__ = ["TUBE_LENGTH", "torus_rows", "wrap_torus"]

# The length OpenSim gives the local cylinder (CYL_LENGTH) [m].
TUBE_LENGTH = 10000.0
NO_WRAP, WRAPPED = STATUS_CODES["no_wrap"], STATUS_CODES["wrapped"]

# lmdif's settings in WrapTorus::findClosestPoint: ftol, xtol (relative),
# at most 500 evaluations, initial step bound factor 0.2.
_FTOL = 1e-4
_XTOL = 1e-4
_MAX_EVALUATIONS = 500
_STEP_FACTOR = 0.2
# Newton steps that polish lmdif's answer to the root (and, in complex
# arithmetic, give its derivative exactly).
_POLISH_STEPS = 4


def wrap_torus(
    obj: WrapTorus, p, s, method: str = "hybrid", *, several_wraps: bool = False
) -> SegmentWrap:
    """How the segment p->s wraps over the torus `obj`.

    Args:
        obj: The torus (inner_radius: the tube's, outer_radius: the centre
            circle's [m]; quadrant).
        p, s: (3,) the segment's ends in the torus frame [m].
        method: Unused (OpenSim's torus has one method).
        several_wraps: Whether the path has more than one PathWrap (turns on
            the local cylinder's tangency refinement).

    Returns:
        "no_wrap" when no line point near the centre circle lies on the
        quadrant's side; else "wrapped", with the cylinder's tangent points,
        or NaN ones (and length 0) when the cylinder does not wrap.
    """
    del method

    def rows(p_rows, s_rows):
        n = p_rows.shape[0]
        return torus_rows(
            p_rows,
            s_rows,
            np.full(n, obj.inner_radius),
            np.full(n, obj.outer_radius),
            np.full(n, obj.wrap_axis),
            np.full(n, obj.wrap_sign),
            several_wraps,
        )

    out = segment_wrap_from_rows(rows, p, s)
    if out.status == "wrapped" and np.isnan(out.r1).any():
        # The cylinder did not wrap: OpenSim's "wrapped" without tangent points.
        return SegmentWrap.unwrapped("wrapped")
    return out


def torus_rows(p1, p2, inner, outer, wrap_axis, wrap_sign, several_wraps: bool) -> WrapRows:
    """:func:`wrap_torus` for n segments at once (complex-step safe).

    Args:
        p1, p2: (n, 3) segment ends in each torus frame [m].
        inner, outer: (n,) tube and centre-circle radii [m].
        wrap_axis, wrap_sign: (n,) quadrant axis and sign (sign 0: all).
        several_wraps: Whether the paths have several PathWraps.
    """
    with np.errstate(all="ignore"):
        return _rows(p1, p2, inner, outer, wrap_axis, wrap_sign, several_wraps)


def _rows(p1, p2, inner, outer, wrap_axis, wrap_sign, several_wraps) -> WrapRows:
    n = p1.shape[0]
    dtype = np.result_type(p1, p2, float)
    a1 = _line_point_near_circle(p1, p2, outer)
    a2 = _line_point_near_circle(p2, p1, outer)
    d1, d2 = np.real(_circle_distance(a1, outer)), np.real(_circle_distance(a2, outer))
    idx = np.arange(n)
    first_nearer = d1 < d2
    side1 = dsign(a1[idx, wrap_axis]) == wrap_sign
    side2 = dsign(a2[idx, wrap_axis]) == wrap_sign
    constrained = wrap_sign != 0
    use_first = np.where(constrained, np.where(side1 & side2, first_nearer, side1), first_nearer)
    found = ~constrained | side1 | side2
    a = np.where(use_first[:, None], a1, a2)
    # The centre-circle point c, and the cylinder frame: x from c towards the
    # torus axis, y = -z of the torus, z = x cross y (the circle's tangent);
    # rows of `rot` are those axes in the torus frame, c maps to the origin.
    radial = np.sqrt(a[:, 0] ** 2 + a[:, 1] ** 2)
    c = np.zeros((n, 3), dtype=dtype)
    c[:, 0] = a[:, 0] * outer / radial
    c[:, 1] = a[:, 1] * outer / radial
    x_axis, _ = normalize_or_zero(-c)
    y_axis = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (n, 3)).astype(dtype)
    z_axis = cross(x_axis, y_axis)
    rot = np.stack([x_axis, y_axis, z_axis], axis=1)  # (n, 3, 3)
    shift = -np.einsum("nij,nj->ni", rot, c)
    q1 = np.einsum("nij,nj->ni", rot, p1) + shift
    q2 = np.einsum("nij,nj->ni", rot, p2) + shift
    cyl = cylinder_rows(
        q1,
        q2,
        inner,
        np.full(n, TUBE_LENGTH),
        np.zeros(n, dtype=int),
        np.ones(n, dtype=int),
        several_wraps,
    )
    wraps = found & (cyl.status >= WRAPPED)
    back = lambda v: np.einsum("nji,nj->ni", rot, v - shift)  # noqa: E731
    nan = np.full(3, np.nan)
    keep = wraps[:, None]
    r1 = np.where(keep, back(cyl.r1), nan)
    r2 = np.where(keep, back(cyl.r2), nan)
    points = tuple(
        _back_points(cyl.surface_points(i), rot[i], shift[i]) if wraps[i] else np.zeros((0, 3))
        for i in range(n)
    )
    return WrapRows(
        status=np.where(found, WRAPPED, NO_WRAP),
        r1=r1,
        r2=r2,
        length=np.where(wraps, cyl.length, 0.0),
        points=points,
    )


def _back_points(points, rot, shift) -> np.ndarray:
    """Cylinder-frame points (k, 3) in the torus frame (real parts) [m]."""
    return (np.real(points) - np.real(shift)) @ np.real(rot)


def _circle_distance(x, radius):
    """Distance from points x (n, 3) to the circle of `radius` about z in
    z = 0, as OpenSim writes it [m]."""
    rho = np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2)
    return np.sqrt(dot(x, x) + radius**2 - 2.0 * radius * rho)


def _residual(u, start, n, radius):
    """OpenSim's calcCircleResids at u along the line start + u n (n unit),
    and its derivative d/du: 2 x.n - 4 R (x_xy . n_xy) / |x_xy|."""
    x = start + u[:, None] * n
    rho = np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2)
    along = x[:, 0] * n[:, 0] + x[:, 1] * n[:, 1]
    c4 = n[:, 0] ** 2 + n[:, 1] ** 2
    res = 2.0 * dot(x, n) - 4.0 * radius * along / rho
    slope = 2.0 - 4.0 * radius * (c4 * rho**2 - along**2) / rho**3
    return res, slope


def _line_point_near_circle(start, end, radius):
    """The point of the line from `start` towards `end` where OpenSim's
    circle residual vanishes, found as its lmdif does from u = 0 (a
    trust-region Gauss-Newton on the squared residual), then polished."""
    n = end - start
    n = n / norm(n)[:, None]
    start_r, n_r = np.real(start), np.real(n)
    radius_r = np.real(radius)
    u = _lmdif_1d(start_r, n_r, radius_r)
    u = u.astype(np.result_type(start, end, float))
    # Newton in the (possibly complex) arithmetic of the inputs: the real
    # part converges to the root lmdif approached, the imaginary part is
    # then exactly its complex step. Where lmdif stopped short of a root (a
    # local minimum of |residual|), the point is where the slope vanishes.
    res, slope = _residual(np.real(u), start_r, n_r, radius_r)
    at_root = np.abs(res) <= 1e-6 * (1.0 + np.abs(slope) * (1.0 + np.abs(np.real(u))))
    for _ in range(_POLISH_STEPS):
        res, slope = _residual(u, start, n, radius)
        step = res / slope
        if not at_root.all():
            step = np.where(at_root, step, slope / _slope_derivative(u, start, n, radius))
        u = u - np.where(np.isfinite(np.real(step)), step, 0.0)
    return start + u[:, None] * n


def _slope_derivative(u, start, n, radius, h: float = 1e-6):
    """d/du of the residual's slope by a central difference (only used for
    the rare stationary points of the residual that are not roots)."""
    _, up = _residual(u + h, start, n, radius)
    _, um = _residual(u - h, start, n, radius)
    return (up - um) / (2.0 * h)


def _lmdif_1d(start, n, radius) -> np.ndarray:
    """MINPACK lmdif's path for one residual of one unknown from u = 0, all
    rows at once: Gauss-Newton steps held within a trust region (initially
    0.2 / |slope|, halved on poor steps, doubled on good ones), until the
    squared residual or the step stops changing relatively by ftol, xtol."""
    m = start.shape[0]
    u = np.zeros(m)
    res, slope = _residual(u, start, n, radius)
    scale = np.abs(slope)
    scale = np.where(scale > 0, scale, 1.0)
    delta = np.full(m, _STEP_FACTOR)  # trust region on |scale * step|; x = 0 at the start
    live = np.isfinite(res) & (res != 0)
    evaluations = 1
    while live.any() and evaluations < _MAX_EVALUATIONS:
        scale = np.maximum(scale, np.abs(slope))
        gn = -res / np.where(slope != 0, slope, np.inf)
        step = np.where(np.abs(scale * gn) > delta, np.sign(gn) * delta / scale, gn)
        clipped = np.abs(scale * gn) > delta
        res_new, slope_new = _residual(u + step, start, n, radius)
        evaluations += 1
        fnorm2 = res * res
        actual = np.where(res_new**2 < fnorm2, 1.0 - res_new**2 / fnorm2, -1.0)
        predicted = 1.0 - (res + slope * step) ** 2 / fnorm2
        ratio = np.where(predicted != 0, actual / predicted, 0.0)
        pnorm = np.abs(scale * step)
        if evaluations == 2:
            delta = np.minimum(delta, pnorm)
        poor = ratio <= 0.25
        delta = np.where(
            poor,
            0.5 * np.minimum(delta, pnorm / 0.1),
            np.where(~clipped | (ratio >= 0.75), pnorm / 0.5, delta),
        )
        accept = live & (ratio >= 1e-4)
        u = np.where(accept, u + step, u)
        res = np.where(accept, res_new, res)
        slope = np.where(accept, slope_new, slope)
        done = (np.abs(actual) <= _FTOL) & (predicted <= _FTOL) & (ratio <= 2.0)
        done |= delta <= _XTOL * np.abs(scale * u)
        done |= res == 0
        live &= ~done
    return u
