"""Wrapping a path segment over a cylinder, as OpenSim 4.6's
``WrapCylinder::wrapLine`` does it (transcribed from its description of the
algorithm, in NumPy, for many segments at once).

The cylinder lies along z of its frame, centred on the origin. A segment
p->s:

1. does not wrap (``inside``) if p or s lies within the radius of the axis;
2. without a quadrant, wraps only if it passes within the radius of the axis
   between its ends (then ``mandatory``); with a quadrant (axis k, sign
   +-1), if either end is on the active side it wraps when it crosses the
   cylinder (``mandatory``) or when its ends lie on opposite sides and its
   point closest to the axis is on the inactive side (``wrapped``); with
   both ends on the inactive side it is forced around the active side
   (``wrapped`` although the segment misses the cylinder);
3. the tangent points r1, r2 are first found in the planes normal to the
   axis through p and s; of the four candidates the pair on the active side
   (or, without a quadrant, the pair whose radii are closest in direction);
4. each is then slid along the axis to the plane through p, s and an apex
   point (on the surface, above the axis point nearest the segment point
   that divides it in the ratio of p's and s's distances from the axis), if
   that moves it towards the other end's axial position;
5. the segment does not wrap if both tangent points lie beyond the ends of
   the cylinder (|z| > length/2);
6. the surface path is the helix from r1 to r2: angle theta about the axis
   (the long way round, 2 pi - theta, when the tangent points turn back on
   the path), length sqrt((R theta)^2 + dz^2);
7. when the path has several PathWraps (only then), r1 and r2 are slid
   further (by 1.5 times the distance to where the straight segment and the
   helix's first 2 mm chord would meet) until the segment and the helix
   meet at r1 and r2 within 0.1 degree of the same angle to the axis, at
   most 100 times.

OpenSim's cylinder keeps nothing from one call to the next (the previous
wrap it copies in is overwritten before use), so this is a pure function.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.model import WrapCylinder

from .wrap_math import (
    EPS,
    atan2,
    closest_point_on_line,
    cross,
    dot,
    dsign,
    intersect_lines,
    intersect_segment_plane,
    norm,
    normalize_or_zero,
)
from .wrap_segment import STATUS_CODES, SegmentWrap, WrapRows, segment_wrap_from_rows

__all__ = ["wrap_cylinder", "cylinder_rows", "SURFACE_STEP", "TANGENCY_THRESHOLD"]

# OpenSim draws the helix in steps of about 2 mm, and the tangency refinement
# looks at the first of those steps [m].
SURFACE_STEP = 0.002
# Refinement stops when the segment and the helix meet within this [rad]
# (0.1 degree), or after _MAX_ITERATIONS slides.
TANGENCY_THRESHOLD = np.radians(0.1)
_MAX_ITERATIONS = 100
# The axis (z) and the point OpenSim's cylinder uses on it [m].
_DN = np.array([0.0, 0.0, 1.0])
_P0 = np.array([0.0, 0.0, -1.0])

NO_WRAP, INSIDE, WRAPPED, MANDATORY = (
    STATUS_CODES[k] for k in ("no_wrap", "inside", "wrapped", "mandatory")
)


def wrap_cylinder(
    obj: WrapCylinder, p, s, method: str = "hybrid", *, several_wraps: bool = False
) -> SegmentWrap:
    """Wrap the segment p->s (3,) [m, cylinder frame] over cylinder `obj`.

    Args:
        obj: The cylinder (radius, length, quadrant).
        p, s: The segment's ends in the cylinder's frame [m].
        method: Unused (OpenSim's cylinder has one method).
        several_wraps: Whether the path has more than one PathWrap, which
            turns on OpenSim's tangency refinement.
    """
    del method

    def rows(p_rows, s_rows):
        n = p_rows.shape[0]
        return cylinder_rows(
            p_rows,
            s_rows,
            np.full(n, obj.radius),
            np.full(n, obj.length),
            np.full(n, obj.wrap_axis),
            np.full(n, obj.wrap_sign),
            several_wraps,
        )

    return segment_wrap_from_rows(rows, p, s)


def cylinder_rows(p1, p2, radius, length, wrap_axis, wrap_sign, several_wraps) -> WrapRows:
    """:func:`wrap_cylinder` for n segments at once (complex-step safe).

    Args:
        p1, p2: (n, 3) segment ends in each cylinder's frame [m].
        radius, length: (n,) cylinder dimensions [m].
        wrap_axis, wrap_sign: (n,) quadrant axis and sign (sign 0: all).
        several_wraps: Whether each path has several PathWraps (bool or (n,)).
    """
    with np.errstate(all="ignore"):
        return _rows(p1, p2, radius, length, wrap_axis, wrap_sign, several_wraps)


def _rows(p1, p2, radius, length, wrap_axis, wrap_sign, several_wraps) -> WrapRows:
    n = p1.shape[0]
    r2_ = radius**2
    status = np.full(n, WRAPPED)
    inside = (_dist2_to_axis(p1) < r2_) | (_dist2_to_axis(p2) < r2_)
    status[inside] = INSIDE
    half = 0.5 * length
    cyl_start = np.zeros((n, 3))
    cyl_end = np.zeros((n, 3))
    cyl_start[:, 2], cyl_end[:, 2] = -half, half
    near12, t12, near00, _, _ = intersect_lines(p1, p2, cyl_start, cyl_end)
    t12r = np.real(t12)
    crosses = (np.real(dot(near12 - near00, near12 - near00)) < r2_) & (t12r > 0.0) & (t12r < 1.0)
    constrained = wrap_sign != 0
    status[~inside & ~constrained] = np.where(crosses, MANDATORY, NO_WRAP)[~inside & ~constrained]
    # Most segments are settled here; the rest of the work is for the others.
    live = np.flatnonzero(~inside & (constrained | crosses))
    several = np.broadcast_to(several_wraps, (n,))
    part = _tangent_rows(
        p1[live],
        p2[live],
        radius[live],
        half[live],
        wrap_axis[live],
        wrap_sign[live],
        several[live],
        status[live],
        near12[live],
        crosses[live],
    )
    status[live] = part[0]
    dtype = np.result_type(p1, p2, float)
    r1 = np.full((n, 3), np.nan, dtype=dtype)
    r2 = np.full((n, 3), np.nan, dtype=dtype)
    arc = np.zeros(n, dtype=dtype)
    turn = np.zeros(n, dtype=dtype)
    shift = np.zeros((n, 3), dtype=dtype)
    r1[live], r2[live], arc[live], turn[live], shift[live] = part[1:]
    return WrapRows(
        status=status,
        r1=r1,
        r2=r2,
        length=arc,
        screw_axis=np.broadcast_to(_DN, (n, 3)),
        screw_angle=turn,
        screw_shift=shift,
    )


def _tangent_rows(p1, p2, radius, half, wrap_axis, wrap_sign, several, status, near12, crosses):
    """Steps 2 (with a quadrant) to 7 for segments not settled by step 1 or 2:
    their statuses, tangent points, arcs [m], screw angles [rad] and shifts
    [m] (NaN and 0 where they turn out not to wrap)."""
    n = p1.shape[0]
    dtype = np.result_type(p1, p2, float)
    r = radius[:, None]
    idx = np.arange(n)
    status = status.copy()
    done = np.zeros(n, dtype=bool)

    def finish(mask, code):
        status[mask & ~done] = code
        done[mask] = True

    dn = np.broadcast_to(_DN, (n, 3))
    p0 = np.broadcast_to(_P0, (n, 3))
    constrained = wrap_sign != 0

    # Axis points closest to the ends, and each end's two tangent points in
    # the plane normal to the axis.
    p11, _ = closest_point_on_line(p1, p0, dn)
    p22, _ = closest_point_on_line(p2, p0, dn)
    r1a, r1b, p11_dist = _planar_tangents(p1, p11, r, dn)
    r2a, r2b, p22_dist = _planar_tangents(p2, p22, r, dn)

    side = lambda v: dsign(v[idx, wrap_axis])  # noqa: E731
    sign1, sign2 = side(p1), side(p2)
    r1 = np.zeros((n, 3), dtype=dtype)
    r2 = np.zeros((n, 3), dtype=dtype)
    far_side = np.zeros(n, dtype=bool)
    long_wrap = np.zeros(n, dtype=bool)

    # -- with a quadrant
    c = constrained.copy()
    either_active = (sign1 == wrap_sign) | (sign2 == wrap_sign)
    status[c & either_active & crosses] = MANDATORY
    maybe = c & either_active & ~crosses
    wrapped_across = (sign1 != sign2) & (side(near12) != wrap_sign)
    finish(maybe & ~wrapped_across, NO_WRAP)
    c &= ~done
    r1am, r1bm, r2am, r2bm = r1a - p11, r1b - p11, r2a - p22, r2b - p22
    alpha = _angle(r1am, r2bm)
    beta = _angle(r1bm, r2am)
    a_gt_b = alpha > beta
    s1a, s1b, s2a, s2b = (side(v) == wrap_sign for v in (r1a, r1b, r2a, r2b))
    # Which pair (a-b: r1a with r2b; b-a: r1b with r2a) and whether the path
    # goes round the far side, as OpenSim decides from the active side.
    use_ab = np.where(
        s1a & s1b,
        ~s2a,
        np.where(s1a & ~s1b, True, np.where(~s1a & s1b, False, np.where(s2a, False, s2b | a_gt_b))),
    )
    far = np.where(use_ab, a_gt_b, ~a_gt_b)
    far = np.where(~s1a & ~s1b & ~s2a & ~s2b, True, far)
    r1 = np.where((c & use_ab)[:, None], r1a, np.where(c[:, None], r1b, r1))
    r2 = np.where((c & use_ab)[:, None], r2b, np.where(c[:, None], r2a, r2))
    far_side |= c & far
    sum_musc = (r1 - p1) + (r2 - p2)
    sum_r = (r1 - p11) + (r2 - p22)
    long_wrap |= c & (np.real(dot(sum_r, sum_musc)) < 0.0)

    # -- without a quadrant: the pair of candidates whose radii agree most
    u = ~constrained
    units = [normalize_or_zero(v)[0] for v in (r1am, r1bm, r2am, r2bm)]
    d1, d2, d3, d4 = (np.real(dot(units[i], units[j])) for i, j in ((0, 2), (0, 3), (1, 2), (1, 3)))
    pick = np.where(
        (d1 > d2) & (d1 > d3) & (d1 > d4),
        0,
        np.where((d2 > d3) & (d2 > d4), 1, np.where(d3 > d4, 2, 3)),
    )
    first = np.where((pick <= 1)[:, None], r1a, r1b)
    second = np.where((pick % 2 == 0)[:, None], r2a, r2b)
    r1 = np.where(u[:, None], first, r1)
    r2 = np.where(u[:, None], second, r2)

    # -- slide r1, r2 along the axis to the plane through p1, p2 and the apex
    t = (p11_dist / (p11_dist + p22_dist))[:, None]
    mpt = p1 + t * (p2 - p1)
    axispt, _ = closest_point_on_line(mpt, p0, dn)
    l1, _ = normalize_or_zero(p1 - axispt)
    l2, _ = normalize_or_zero(p2 - axispt)
    normal, _ = normalize_or_zero(cross(l1, l2))
    vert1, _ = normalize_or_zero(cross(dn, normal))
    vert2, _ = normalize_or_zero(cross(normal, dn))
    apex1 = axispt + r * vert1
    apex2 = axispt + r * vert2
    closer1 = np.real(dot(mpt - apex1, mpt - apex1)) < np.real(dot(mpt - apex2, mpt - apex2))
    apex = np.where((closer1 != far_side)[:, None], apex1, apex2)
    uu, _ = normalize_or_zero(p1 - apex)
    vv, _ = normalize_or_zero(p2 - apex)
    plane, _ = normalize_or_zero(cross(uu, vv))
    d = -dot(p1, plane)
    r1 = _slide(r1, p11, p22, plane, d, dn)
    r2 = _slide(r2, p22, p11, plane, d, dn)

    z1, z2 = np.real(r1[:, 2]), np.real(r2[:, 2])
    beyond = ((z1 < -half) | (z1 > half)) & ((z2 < -half) | (z2 > half))
    finish(beyond, NO_WRAP)

    wrap = ~done
    r1, r2, angle, axial = _helix(p1, p2, r1, r2, long_wrap, wrap, radius, several)
    arc = np.sqrt((radius * angle) ** 2 + axial**2)
    keep = wrap[:, None]
    return (
        status,
        np.where(keep, r1, np.nan),
        np.where(keep, r2, np.nan),
        np.where(wrap, arc, 0.0),
        np.where(wrap, np.where(long_wrap, -angle, angle), 0.0),
        np.where(keep, dn * axial[:, None], 0.0),
    )


def _dist2_to_axis(p):
    """Squared distance from the z axis (real part) [m^2]."""
    return np.real(p[:, 0] ** 2 + p[:, 1] ** 2)


def _angle(a, b):
    """Angle between a and b [rad] of the real parts, NaN beyond acos's domain
    as in C (it only decides between candidates)."""
    a, b = np.real(a), np.real(b)
    return np.arccos(dot(a, b) / (norm(a) * norm(b)))


def _planar_tangents(p, axis_point, r, dn):
    """The two tangent points from p to the circle of radius r about the axis
    in p's plane normal to the axis, and p's distance from the axis."""
    vv, dist_p = normalize_or_zero(p - axis_point)
    sin_theta = r[:, 0] / dist_p
    along = r[:, 0] * sin_theta
    pp = axis_point + along[:, None] * vv
    across = np.sqrt(r[:, 0] ** 2 - along**2)[:, None]
    uu = cross(dn, vv)
    return pp + across * uu, pp - across * uu, dist_p


def _slide(r, own_axis_point, other_axis_point, plane, d, dn):
    """r moved along the axis to the plane (normal . x + d = 0), if the plane
    is met within 10 m and the move brings r's axial position closer to the
    other end's (OpenSim measures that on the line from its own axis point
    along the other axis point taken as a direction, which is the axis)."""
    ok, on_plane = intersect_segment_plane(r - 10.0 * dn, r + 10.0 * dn, plane, d)
    along, _ = closest_point_on_line(on_plane, own_axis_point, other_axis_point)
    gap = other_axis_point - own_axis_point
    moved = along - other_axis_point
    ok &= np.real(dot(moved, moved)) < np.real(dot(gap, gap))
    return np.where(ok[:, None], on_plane, r)


def _helix(p1, p2, r1, r2, long_wrap, rows, radius, several_wraps):
    """The helix from r1 to r2 (the long way round where `long_wrap`): its
    angle about the axis [rad] and axial rise [m], after OpenSim's tangency
    refinement when the path has several wraps (r1, r2 updated).

    The refinement only slides r1 and r2 along the axis (see
    :func:`_slide_to_tangency`), so the angle stays and the loop works on
    their axial coordinates."""
    angle, axial = _helix_angle(r1, r2, long_wrap)
    rows = rows & np.broadcast_to(several_wraps, rows.shape)
    if not rows.any():
        return r1, r2, angle, axial
    # The rows still sliding, compacted as they finish.
    k = np.flatnonzero(rows)
    z1, z2 = r1[k, 2].copy(), r2[k, 2].copy()
    x1, y1, x2, y2 = r1[k, 0], r1[k, 1], r2[k, 0], r2[k, 1]
    pa, pb = p1[k], p2[k]
    turn = np.where(long_wrap, -angle, angle)[k]  # signed angle the helix turns r1 by
    flat = ((radius * angle) ** 2)[k]
    iterations = 0
    r1, r2 = r1.copy(), r2.copy()
    while k.size:
        axial = z2 - z1
        steps = np.maximum((np.real(np.sqrt(flat + axial**2)) / SURFACE_STEP).astype(int), 1)
        live = steps >= 2
        if iterations < _MAX_ITERATIONS:
            t = 1.0 / steps
            # The helix points at t and at 1 - t, the latter from the r1 just slid.
            c, s = np.cos(turn * t), np.sin(turn * t)
            w1 = (x1 * c - y1 * s, x1 * s + y1 * c, z1 + t * axial)
            new1, moved1 = _slide_to_tangency(pa, x1, y1, z1, w1)
            c, s = np.cos(turn * (1.0 - t)), np.sin(turn * (1.0 - t))
            w2 = (x1 * c - y1 * s, x1 * s + y1 * c, new1 + (1.0 - t) * axial)
            new2, moved2 = _slide_to_tangency(pb, x2, y2, z2, w2)
            z1, z2 = np.where(live, new1, z1), np.where(live, new2, z2)
            live &= moved1 | moved2
        else:
            live[:] = False
        done = ~live
        if done.any():
            r1[k[done], 2], r2[k[done], 2] = z1[done], z2[done]
            k = k[live]
            z1, z2, x1, y1, x2, y2 = (a[live] for a in (z1, z2, x1, y1, x2, y2))
            pa, pb, turn, flat = pa[live], pb[live], turn[live], flat[live]
        iterations += 1
    return r1, r2, angle, r2[:, 2] - r1[:, 2]


def _helix_angle(r1, r2, long_wrap):
    """Angle from r1 to r2 about the axis [rad] (2 pi minus it for a long
    wrap) and the axial distance r1 -> r2 [m]."""
    n = r1.shape[0]
    dn = np.broadcast_to(_DN, (n, 3))
    p0 = np.broadcast_to(_P0, (n, 3))
    a1, _ = closest_point_on_line(r1, p0, dn)
    a2, _ = closest_point_on_line(r2, p0, dn)
    axial = dot(a2 - a1, dn)
    uu, vv = r1 - a1, r2 - a2
    angle = atan2(dot(cross(uu, vv), dn), dot(uu, vv))
    return np.where(long_wrap, 2.0 * np.pi - angle, angle), axial


def _slide_to_tangency(p, rx, ry, rz, w):
    """OpenSim's _adjust_tangent_point for a tangent point r = (rx, ry, rz):
    if the segment p->r and the helix chord r->w meet the axis at angles more
    than TANGENCY_THRESHOLD apart, move r 1.5 times towards the point of its
    axial line closest to the line p-w (where OpenSim's IntersectLines puts
    it). That only changes r's axial coordinate: returns (new rz, moved)."""
    wx, wy, wz = w
    alpha = np.arccos(_unit_z(rx - p[:, 0], ry - p[:, 1], rz - p[:, 2]))
    omega = np.arccos(_unit_z(wx - rx, wy - ry, wz - rz))
    moved = np.abs(alpha - omega) > TANGENCY_THRESHOLD
    ux, uy, uz = wx - p[:, 0], wy - p[:, 1], wz - p[:, 2]
    along = ((rx - p[:, 0]) * ux + (ry - p[:, 1]) * uy) / (ux * ux + uy * uy)
    meet = p[:, 2] + along * uz
    return np.where(moved, rz + 1.5 * (meet - rz), rz), moved


def _unit_z(x, y, z):
    """Real part of the z component of (x, y, z) normalized (0 if shorter than EPS)."""
    x, y, z = np.real(x), np.real(y), np.real(z)
    mag = np.sqrt(x * x + y * y + z * z)
    return np.where(mag >= EPS, z / np.where(mag >= EPS, mag, 1.0), 0.0)
