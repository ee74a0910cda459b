"""A straight path segment wrapped over an ellipsoid, as OpenSim 4.6's
WrapEllipsoid does it.

OpenSim's algorithm (``WrapEllipsoid::wrapLine``), in coordinates scaled by
``3 / (a + b + c)`` so that the ellipsoid is of size ~1:

1. The segment wraps only if both end points are outside the ellipsoid
   (``(x/a)^2 + ... - 1 >= -1e-4``, else "inside"), they are not in the
   same direction from the centre, and the segment crosses the surface
   twice between them; it is then always "mandatory".
2. A surface point ``c1`` fixes the wrapping plane through p, s and c1:
   ``midpoint``: the closest surface point to the middle of the chord inside
   the ellipsoid; ``axial`` (Frans): the closest point, within the principal
   section, to the chord's crossing of the principal plane most normal to
   the segment; ``hybrid``: axial when the segment is nearly parallel to an
   axis, else the "fan" (the mean direction from 298 chord points to their
   closest surface points), blended in between. Closest points are Eberly's
   Newton iteration, stopped where OpenSim stops it. With a quadrant, a c1
   on the wrong side is mirrored (and, for the fan, pulled towards the
   section that divides the sides).
3. The tangent points are the points of the plane's section from which the
   lines to p and to s are tangent. OpenSim iterates towards them from c1
   (a damped Gauss-Newton); here they are the intersections of the section
   with the polar planes of p and s, in closed form, taking the one
   OpenSim's iteration reaches (often the nearer one, not always: the
   iteration is run to see; where it fails to converge, OpenSim's end
   point, not a tangent point, is what it uses).
4. The length from r1 to r2 is a polyline on the section: rays from the
   point where the plane crosses the axis most normal to it, at equal
   angles, ``int(|r1 - r2| / 1 mm)`` segments (at most 499), the chord when
   ``|r1 - r2| < 1 mm``. When that axis point lies outside the ellipsoid the
   rays miss it and OpenSim's length is NaN; so is this one. With a
   quadrant, a path whose first or last piece turns back towards its end
   point goes round the far side instead.

Everything is written on :class:`~.dual.Dual` numbers, so the derivatives of
the wrapped segment's length ``|p - r1| + arc + |r2 - s|`` with respect to p
and s come from the same formulas; they hold where the discrete choices do
not change. The length jumps where:

- ``|r1 - r2|`` crosses a multiple of 1 mm (the polyline gains a segment;
  the jump is the change of its error, ~5e-8 m for radii of ~2 cm);
- c1 is mirrored or not, or the path goes round the far side or not;
- a point whose closest surface point is sought (the chord's middle, a fan
  sample) crosses a principal plane inside the ellipsoid: its closest point
  flips side. For the single c1 of the midpoint method that moves the
  plane (millimetres); for one of the fan's 298 samples only the mean,
  but near such a crossing the length bends within micrometres.

OpenSim keeps the previous call's result in the PathWrap, but this
algorithm overwrites every value it takes from it (the tangent points are
rescaled by a factor that copying resets to NaN; c1 is always recomputed),
so the result depends on p and s only and is computed here without state.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.model import WrapEllipsoid

from . import dual
from .dual import Dual
from .wrap_segment import SegmentWrap

__all__ = ["ELLIPSOID_METHODS", "wrap_ellipsoid", "wrap_ellipsoid_batch"]

ELLIPSOID_METHODS = ("hybrid", "midpoint", "axial")

# OpenSim's constants (WrapEllipsoid.cpp, SimmMacros.h).
_SURFACE_TOLERANCE = 1e-4  # (x/a)^2 + ... - 1 below -this: inside; within +-this: on it
_COLLINEAR_TOLERANCE = 1e-4  # of cos(p, s) - 1, directions seen from the centre
_MU_BLEND_MIN = 0.7073  # |segment direction . axis| below: the fan alone
_MU_BLEND_MAX = 0.9  # above: the axial (Frans) point alone
_SV_BOUNDARY_BLEND = 0.3  # the axial point fades out near the ends of the chord
_FAN_SAMPLES = 300  # the fan samples the chord at i / 300, i = 1..298
_SEGMENT_LENGTH = 0.001  # polyline step [m]
_MAX_SEGMENTS = 499
_ROUNDOFF = 2e-13  # EQUAL_WITHIN_ERROR: a coordinate this close to 0 is on a principal plane
# Newton on the closest-point polynomial: OpenSim stops at |f| < 1e-9, after
# at most 64 evaluations. That is kept (not polished to the root): for a
# point inside the ellipsoid near a principal plane the polynomial has two
# close roots, Newton creeps towards them, and OpenSim's closest point
# stops well off the surface; the wrapping plane follows it.
_NEWTON_STOP = 1e-9
_NEWTON_STEPS = 64
# The fan's 298 closest points are polished to their roots, though: each
# truncation makes the length jump (by ~1e-8 m) where its step count
# changes, and their mean moves OpenSim's plane by less than 1e-6 m.
# Newton from OpenSim's stop converges slowly between close roots.
_POLISH_STEPS = 60
# Segments processed together (bounds the fan's arrays: K x chunk x 298 x 3).
_CHUNK = 64


def wrap_ellipsoid(obj: WrapEllipsoid, p, s, method: str = "hybrid") -> SegmentWrap:
    """How the segment p->s wraps over the ellipsoid `obj`.

    Args:
        obj: The ellipsoid (dimensions: semi-axes along the wrap frame's x,
            y, z [m]; quadrant).
        p, s: (3,) the segment's end points in the wrap frame [m].
        method: The PathWrap's "hybrid", "midpoint" or "axial".

    Returns:
        The wrap in the wrap frame, "mandatory" when it wraps (the only code
        OpenSim's ellipsoid returns for a wrap), else "no_wrap" or "inside"
        (an end point inside the ellipsoid).
    """
    return wrap_ellipsoid_batch(obj, np.reshape(p, (1, 3)), np.reshape(s, (1, 3)), method)[0]


def wrap_ellipsoid_batch(
    obj: WrapEllipsoid, p, s, method: str = "hybrid"
) -> tuple[SegmentWrap, ...]:
    """:func:`wrap_ellipsoid` for n segments at once: `p`, `s` (n, 3) [m];
    one result per segment (the work is vectorized over the segments)."""
    radii = np.asarray(obj.dimensions, dtype=float).reshape(3)
    p = np.asarray(p, dtype=float).reshape(-1, 3)
    s = np.asarray(s, dtype=float).reshape(-1, 3)
    if method not in ELLIPSOID_METHODS:
        raise ValueError(f"wrap method {method!r}: expected one of {ELLIPSOID_METHODS}")
    if np.any(radii <= 0):
        raise ValueError(f"ellipsoid {obj.name!r}: dimensions {radii} must all be > 0 [m]")
    out: list[SegmentWrap] = []
    for k in range(0, p.shape[0], _CHUNK):
        out.extend(_wrap_chunk(radii, obj.quadrant, p[k : k + _CHUNK], s[k : k + _CHUNK], method))
    return tuple(out)


def _wrap_chunk(radii, quadrant, p, s, method) -> list[SegmentWrap]:
    factor = 3.0 / radii.sum()
    a = radii * factor
    P, S = p * factor, s * factor
    pe = ((P / a) ** 2).sum(-1) - 1.0
    se = ((S / a) ** 2).sum(-1) - 1.0
    inside = (pe < -_SURFACE_TOLERANCE) | (se < -_SURFACE_TOLERANCE)
    crosses = ~inside & _crosses(P, S, a)
    results: list[SegmentWrap] = [
        SegmentWrap.unwrapped("inside" if inside[j] else "no_wrap") for j in range(p.shape[0])
    ]
    w = np.flatnonzero(crosses)
    if w.size:
        # Branches computed for all segments and then discarded (rays past a
        # segment's own polyline, the axis special cases) may hold NaN.
        with np.errstate(invalid="ignore", divide="ignore"):
            wraps = _wrap_crossing(radii, a, factor, quadrant, P[w], S[w], pe[w], se[w], method)
        for j, r in zip(w, wraps, strict=True):
            results[j] = r
    return results


def _unit_or_zero(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n >= np.finfo(float).eps, v / np.where(n > 0, n, 1.0), 0.0)


def _line_crossings(P, S, a):
    """Parameters l1 >= l2 of the line S + l (P - S) where it crosses the
    ellipsoid (NaN where it misses); arrays or Duals."""
    d = P - S
    f1, f2 = d / a, S / a
    qa = (f1 * f1).sum(-1)
    qb = (f1 * f2).sum(-1) * 2.0
    qc = (f2 * f2).sum(-1) - 1.0
    root = dual.sqrt(qb * qb - qa * qc * 4.0)
    return (root - qb) / (qa * 2.0), (-root - qb) / (qa * 2.0)


def _crosses(P, S, a) -> np.ndarray:
    """Whether OpenSim wraps the (scaled) segment: end points not in the same
    direction from the centre, and both crossings strictly between them."""
    cos_ps = (_unit_or_zero(P) * _unit_or_zero(S)).sum(-1) - 1.0
    with np.errstate(invalid="ignore"):
        l1, l2 = _line_crossings(P, S, a)
        between = (0.0 < l1) & (l1 < 1.0) & (0.0 < l2) & (l2 < 1.0)
    return (np.abs(cos_ps) >= _COLLINEAR_TOLERANCE) & between


# ---- closest surface points -------------------------------------------------------------


def _newton_closest(c, a2: np.ndarray, t, polish: bool):
    """The t at which OpenSim takes the closest point: Newton from `t` on
    Eberly's polynomial f(t) = prod P_i^2 - sum_i c_i prod_{j!=i} P_j^2,
    P_i = t + a_i^2, c_i = a_i^2 u_i^2, each point stopping once
    |f| < 1e-9, at most 64 evaluations (then the last t evaluated); with
    `polish` (arrays only), Newton goes on to the root. c: (m, d), t: (m,),
    arrays or Duals (then the iterations carry the derivatives); a2: (d,)."""
    live = np.arange(t.shape[0])
    for it in range(_NEWTON_STEPS):
        f, fp = _closest_polynomial(t[live], c[live], a2)
        moving = np.abs(_values(f)) >= _NEWTON_STOP
        live, f, fp = live[moving], f[moving], fp[moving]
        if live.size == 0 or it == _NEWTON_STEPS - 1:
            break
        t = _replace(t, live, t[live] - f / fp)
    live = np.arange(t.shape[0]) if polish else live[:0]
    for _ in range(_POLISH_STEPS):
        if live.size == 0:
            break
        f, fp = _closest_polynomial(t[live], c[live], a2)
        step = np.where(fp != 0, f / np.where(fp != 0, fp, 1.0), 0.0)
        t[live] -= step
        live = live[np.abs(step) > 4.0 * np.finfo(float).eps * (1.0 + np.abs(t[live]))]
    return t


def _values(x) -> np.ndarray:
    return x.value if isinstance(x, Dual) else x


def _replace(t, rows: np.ndarray, new):
    """A copy of `t` (array or Dual) with `rows` set to `new`."""
    if isinstance(t, Dual):
        return t.put(rows, new)
    t = t.copy()
    t[rows] = new
    return t


def _closest_polynomial(t, c, a2):
    """f(t) and f'(t) of :func:`_newton_closest`, for d = 2 or 3 (arrays
    or Duals)."""
    if a2.size == 2:
        p, q = t + a2[0], t + a2[1]
        cp, cq = c[:, 0], c[:, 1]
        pq = p * q
        f = pq * pq - cp * q * q - cq * p * p
        fp = (pq * (p + q) - cp * q - cq * p) * 2.0
        return f, fp
    p, q, r = t + a2[0], t + a2[1], t + a2[2]
    cp, cq, cr = c[:, 0], c[:, 1], c[:, 2]
    pq, pr, qr = p * q, p * r, q * r
    pqr = pq * r
    f = pqr * pqr - cp * qr * qr - cq * pr * pr - cr * pq * pq
    fp = (pqr * (qr + pr + pq) - cp * qr * (q + r) - cq * pr * (p + r) - cr * pq * (p + q)) * 2.0
    return f, fp


def _closest_general(a: np.ndarray, q: Dual, polish: bool = False) -> Dual:
    """The closest point on the ellipsoid (or ellipse) with semi-axes `a`
    (d,) to points `q` (m, d), by Eberly's method as OpenSim: Newton on
    t from 0 inside, from max(a) |q| outside; x_i = a_i^2 u_i / (t + a_i^2).

    OpenSim's truncated Newton is followed in Dual arithmetic (its t is
    not quite a root, so the derivatives are those of its iterations);
    polished roots get theirs from the implicit function theorem."""
    u = q.value
    a2 = a * a
    inside = ((u / a) ** 2).sum(-1) < 1.0
    c = (q * q) * a2
    if polish:
        t0 = np.where(inside, 0.0, a.max() * np.sqrt((u * u).sum(-1)))
        t = _newton_closest(c.value, a2, t0, polish)
        f, slope = _closest_polynomial(t, c, a2)
        td = Dual(t, -f.grad / slope.value)
    else:
        t0 = dual.where(inside, 0.0, dual.norm(q) * a.max())
        td = _newton_closest(c, a2, t0, polish)
    return q * a2 / (td[..., None] + a2)


def _closest_ellipse(
    a: float, b: float, u: Dual, v: Dual, polish: bool = False
) -> tuple[Dual, Dual]:
    """Closest point (x, y) on the ellipse (x/a)^2 + (y/b)^2 = 1 to (u, v),
    with OpenSim's special cases for points on an axis (closestPointToEllipse)."""
    uv, vv = u.value, v.value
    near_u = np.abs(uv) <= _ROUNDOFF
    near_v = np.abs(vv) <= _ROUNDOFF
    gen_x, gen_y = _split(_closest_general(np.array([a, b]), dual.stack([u, v]), polish))
    x, y = gen_x, gen_y
    # On the v axis (u ~ 0): the nearer vertex, or for a flat ellipse the
    # off-axis solution y = b^2 v / (b^2 - a^2) (x taken positive, as OpenSim).
    if near_u.any():
        vertex = (a >= b) | (np.abs(vv) >= b - a * a / b)
        yb = v * (b * b / (b * b - a * a)) if a != b else v
        xb = dual.sqrt(dual.absolute(1.0 - (yb / b) * (yb / b))) * a
        ox = dual.where(vertex, u, xb)
        oy = dual.where(vertex, np.where(vv >= 0, b, -b), yb)
        x, y = dual.where(near_u, ox, x), dual.where(near_u, oy, y)
    if near_v.any():
        vertex = (b >= a) | (np.abs(uv) >= a - b * b / a)
        xa = u * (a * a / (a * a - b * b)) if a != b else u
        ya = dual.sqrt(dual.absolute(1.0 - (xa / a) * (xa / a))) * b
        ox = dual.where(vertex, np.where(uv >= 0, a, -a), xa)
        oy = dual.where(vertex, v, ya)
        x, y = dual.where(near_v & ~near_u, ox, x), dual.where(near_v & ~near_u, oy, y)
    both = near_u & near_v
    if both.any():
        if a < b:
            x = dual.where(both, np.where(uv < 0, -a, a), x)
            y = dual.where(both, v, y)
        else:
            x = dual.where(both, u, x)
            y = dual.where(both, np.where(vv < 0, -b, b), y)
    return x, y


def _split(q: Dual) -> tuple[Dual, Dual]:
    return q[..., 0], q[..., 1]


# The principal section used when a point lies on principal plane i: the
# other two axes in OpenSim's order, (b, c), (c, a), (a, b).
_SECTION_AXES = ((1, 2), (2, 0), (0, 1))


def _closest_in_section(a: np.ndarray, q: Dual, axis: int, polish: bool = False) -> Dual:
    """Closest point to `q` (m, 3) within the principal section x_axis = q_axis."""
    j, k = _SECTION_AXES[axis]
    xj, xk = _closest_ellipse(float(a[j]), float(a[k]), q[..., j], q[..., k], polish)
    comps = [None, None, None]
    comps[axis], comps[j], comps[k] = q[..., axis], xj, xk
    return dual.stack(comps)


def _closest(a: np.ndarray, radii: np.ndarray, q: Dual, axis=None, polish: bool = False) -> Dual:
    """OpenSim's findClosestPoint on the (scaled) ellipsoid `a` for points
    `q` (..., 3): within principal section `axis` ((...,) ints) when given,
    else within the section of a principal plane the point lies on (the
    narrowest, judged on the model's `radii`), else the general solution."""
    shape = q.shape[:-1]
    flat = Dual(q.value.reshape(-1, 3), q.grad.reshape(q.grad.shape[0], -1, 3))
    if axis is None:
        on_plane = np.abs(flat.value) <= _ROUNDOFF
        width = np.where(on_plane, radii.sum() - radii, np.inf)
        axis = np.where(on_plane.any(-1), np.argmin(width, axis=-1), -1)
    else:
        axis = np.broadcast_to(axis, shape).reshape(-1)
    general = axis < 0
    if general.all():
        out = _closest_general(a, flat, polish)
    else:
        out = Dual(np.zeros_like(flat.value), np.zeros_like(flat.grad))
        if general.any():
            out = out.put(general, _closest_general(a, flat[general], polish))
    for i in range(3):
        sel = axis == i
        if sel.any():
            out = out.put(sel, _closest_in_section(a, flat[sel], i, polish))
    return Dual(out.value.reshape(*shape, 3), out.grad.reshape(out.grad.shape[0], *shape, 3))


# ---- the wrapping plane -------------------------------------------------------------


def _plane_point(a, radii, P, S, method, quadrant):
    """OpenSim's surface point c1 that, with p and s, fixes the wrapping
    plane, and the points the tangent-point iteration starts from."""
    d = P - S
    l1, l2 = _line_crossings(P, S, a)
    ri1 = S + d * l1[:, None]  # crossing nearer p
    ri2 = S + d * l2[:, None]
    chord = ri2 - ri1
    mid = ri1 + chord * 0.5
    mu = dual.absolute(dual.normalize(d))
    best = np.argmax(mu.value, axis=-1)  # axis most parallel to the segment
    t_best = -ri1.take(best) / chord.take(best)
    sv_axial = ri1 + chord * t_best[:, None]
    c1_axial = _closest(a, radii, sv_axial, best)
    mu_best = mu.take(best)
    n = P.shape[0]
    fan_weight = Dual(np.full(n, -np.inf), np.zeros((P.grad.shape[0], n)))
    start1, start2 = None, None
    if method == "midpoint":
        c1 = _closest(a, radii, mid)
    elif method == "axial":
        c1 = c1_axial
        inner = (t_best.value > 0.0) & (t_best.value < 1.0)
        start1 = dual.where(inner[:, None], c1, ri1).value
        start2 = dual.where(inner[:, None], c1, ri2).value
    else:
        c1, fan_weight = _hybrid(a, radii, ri1, chord, mid, t_best, mu_best, c1_axial, fan_weight)
    if start1 is None:
        start1 = start2 = c1.value
    if quadrant != "all":
        axis, sign = quadrant
        flip = np.where(c1.value[:, axis] >= 0.0, 1, -1) != sign
        if flip.any():
            mirrored = c1 * np.where(np.arange(3) == axis, -1.0, 1.0)
            c1 = dual.where(flip[:, None], mirrored, c1)
            start1 = np.where(flip[:, None], c1.value, start1)
            start2 = np.where(flip[:, None], c1.value, start2)
            # The fan's point moves towards the dividing plane by its weight.
            pull = flip & (fan_weight.value > 0.0)
            if pull.any():
                cp = c1[pull]
                ca = cp[:, axis]
                pulled = ca - fan_weight[pull] * ca
                comps = [cp[:, i] if i != axis else pulled for i in range(3)]
                c1 = c1.put(pull, _closest(a, radii, dual.stack(comps)))
    return c1, start1, start2


def _hybrid(a, radii, ri1, chord, mid, t_best, mu_best, c1_axial, fan_weight):
    """c1 of the hybrid method: the axial point when the segment is nearly
    parallel to a principal axis, the fan's point when not, a blend between;
    also the fan's weight."""
    strong = mu_best.value > _MU_BLEND_MIN
    tb = t_best.value
    # The axial point fades out when it lies near or beyond the chord's ends.
    fade = dual.where(
        (tb < 0.0) | (tb > 1.0),
        0.0,
        dual.where(
            tb < _SV_BOUNDARY_BLEND,
            t_best / _SV_BOUNDARY_BLEND,
            dual.where(tb > 1.0 - _SV_BOUNDARY_BLEND, (1.0 - t_best) / _SV_BOUNDARY_BLEND, 1.0),
        ),
    )
    faded = _MU_BLEND_MIN + fade * (mu_best - _MU_BLEND_MIN)
    mu_best = dual.where(strong & (fade.value < 1.0), faded, mu_best)
    c1 = c1_axial
    fan = mu_best.value < _MU_BLEND_MAX
    if fan.any():
        f = np.flatnonzero(fan)
        c_fan = _fan_point(a, radii, ri1[f], chord[f], mid[f])
        mb = mu_best[f]
        alone = mb.value <= _MU_BLEND_MIN
        tt = (mb - _MU_BLEND_MIN) / (_MU_BLEND_MAX - _MU_BLEND_MIN)
        blend = c1_axial[f] * tt[:, None] + c_fan * (1.0 - tt)[:, None]
        c_blend = _closest(a, radii, blend)
        c1 = c1.put(f, dual.where(alone[:, None], c_fan, c_blend))
        fan_weight = fan_weight.put(f, dual.where(alone, 1.0, 1.0 - tt))
    return c1, fan_weight


def _fan_point(a, radii, ri1, chord, mid) -> Dual:
    """The fan's c1: from the chord's middle, one unit along the mean
    direction from chord points at i/300 (i = 1..298) to their closest
    surface points, projected onto the surface."""
    frac = np.arange(1, _FAN_SAMPLES - 1) / _FAN_SAMPLES
    q = ri1[:, None, :] + chord[:, None, :] * frac[None, :, None]
    blades = dual.normalize(_closest(a, radii, q, polish=True) - q)
    mean = dual.normalize(blades.sum(-2))
    return _closest(a, radii, mid + mean)


# ---- tangent points --------------------------------------------------------------------


def _tangent_points(a, X: Dual, on_surface, start, vs: Dual, vs4: Dual) -> Dual:
    """The point of the section by the plane vs.x + vs4 = 0 where the line
    from X (m, 3) touches the ellipsoid, of the two the one OpenSim's
    iteration from `start` reaches; X itself where X is on the surface.

    Tangent points from X lie on its polar plane (X / a^2) . x = 1, so they
    are where the line of the two planes crosses the ellipsoid. Which one
    OpenSim's iteration reaches is no simple function of its start (often
    the nearer one, but not for a mirrored c1 nor for long thin ellipsoids),
    so the iteration is run; where it fails to converge its end point is
    taken, as OpenSim does (then with the derivatives of a fixed point)."""
    a2 = a * a
    g = X / a2
    line = dual.cross(vs, g)
    nn, ng, gg = dual.dot(vs, vs), dual.dot(vs, g), dual.dot(g, g)
    det = nn * gg - ng * ng
    alpha = (-vs4 * gg - ng) / det
    beta = (nn + vs4 * ng) / det
    x0 = vs * alpha[:, None] + g * beta[:, None]
    qa = dual.dot(line / a2, line)
    qb = dual.dot(x0 / a2, line) * 2.0
    qc = dual.dot(x0 / a2, x0) - 1.0
    root = dual.sqrt(qb * qb - qa * qc * 4.0)
    plus = x0 + line * ((root - qb) / (qa * 2.0))[:, None]
    minus = x0 + line * ((-root - qb) / (qa * 2.0))[:, None]
    target = start.copy()
    failed = np.zeros(start.shape[0], dtype=bool)
    rows = ~on_surface
    if rows.any():
        roots = np.stack([plus.value, minus.value], axis=1)[rows]
        end, converged = _iterate_tangent(
            a, X.value[rows], start[rows], vs.value[rows], vs4.value[rows], roots
        )
        target[rows] = end
        failed[rows] = ~converged
    nearer_plus = ((plus.value - target) ** 2).sum(-1) <= ((minus.value - target) ** 2).sum(-1)
    r = dual.where(nearer_plus[:, None], plus, minus)
    r = dual.where(failed[:, None], target, r)
    return dual.where(on_surface[:, None], X, r)


# OpenSim's tangent-point iteration (WrapEllipsoid::calcTangentPoint): a
# damped Gauss-Newton (Levenberg-Marquardt) on the unknowns (r, d) with the
# residuals on-plane, on-surface, tangent plane n.x + d = 0 through r and
# through X (n = 2 r / a^2); a sixteenth of the step, then doubled while the
# sum of squares falls. Which of the two tangent points it reaches is not a
# simple function of the start, so it is run to decide.
_LM_TOLERANCE = 1e-8  # sum of squared residuals
_LM_ITERATIONS = 50
_LM_INNER = 1000
_LM_DAMPING = 0.01
_LM_STEP = 1.0 / 16.0
# A row within this fraction of the two tangent points' distance from one of
# them, with a sum of squares below _LM_SETTLED_SSQ, has settled there.
_LM_SETTLED = 0.01
_LM_DOUBLINGS = 10
_LM_SETTLED_SSQ = 1e-6


def _lm_residuals(z, X, vs, vs4, a2):
    r, d = z[:, :3], z[:, 3]
    n = 2.0 * r / a2
    return np.stack(
        [
            (vs * r).sum(-1) + vs4,
            (r * r / a2).sum(-1) - 1.0,
            (n * r).sum(-1) + d,
            (n * X).sum(-1) + d,
        ],
        axis=-1,
    )


def _iterate_tangent(a, X, start, vs, vs4, roots=None) -> tuple[np.ndarray, np.ndarray]:
    """Where OpenSim's iteration from `start` (m, 3) ends (scaled), and
    whether it converged. Rows that are done (or skip a loop) take steps of
    zero. Given the two tangent points `roots` (m, 2, 3), a row stops once
    it has settled next to one of them (it only decides which)."""
    a2 = a * a
    m = start.shape[0]
    z = np.zeros((m, 4))  # the unknowns (r, d)
    z[:, :3] = start
    z[:, 3] = -(2.0 * start / a2 * start).sum(-1)
    e = _lm_residuals(z, X, vs, vs4, a2)
    ssq = (e * e).sum(-1)
    ssq_old = ssq.copy()
    damping = np.full(m, _LM_DAMPING)
    xu = _unit_or_zero(X)
    diag_idx = np.arange(4)
    jac = np.zeros((m, 4, 4))  # jac[:, unknown, residual]
    jac[:, :3, 0] = vs
    jac[:, :3, 3] = 2.0 * X / a2
    jac[:, 3, 2:] = 1.0
    settled = np.zeros(m, dtype=bool)
    for _ in range(_LM_ITERATIONS):
        if roots is not None:
            gap = np.linalg.norm(roots[:, 0] - roots[:, 1], axis=-1)
            near = np.linalg.norm(z[:, None, :3] - roots, axis=-1).min(axis=-1)
            settled |= (near < _LM_SETTLED * gap) & (ssq < _LM_SETTLED_SSQ)
        act = (ssq > _LM_TOLERANCE) & ~settled
        if not act.any():
            break
        r = z[:, :3]
        jac[:, :3, 1] = 2.0 * r / a2
        jac[:, :3, 2] = 4.0 * r / a2
        # Smaller steps while r lies nearly on the line from X to the centre.
        pcos = (_unit_or_zero(X - r) * xu).sum(-1)
        shrink = np.where(pcos > 0.1, 1.0 - pcos**100, 1.0) * _LM_STEP
        v = -np.einsum("mij,mj->mi", jac, e)[..., None]
        jtj = np.einsum("mik,mjk->mij", jac, jac)
        diag = jtj[:, diag_idx, diag_idx].copy()
        # Raise the damping until a step lowers the sum of squares (steps add up).
        todo = act.copy()
        step = np.zeros((m, 4))
        for _ in range(_LM_INNER):
            jtj[:, diag_idx, diag_idx] = diag * (1.0 + damping[:, None])
            trial = np.linalg.solve(jtj, v)[..., 0] * shrink[:, None]
            step = np.where(todo[:, None], trial, step)
            z, e, ssq, ssq_old = _lm_move(z, step, todo, e, ssq, ssq_old, X, vs, vs4, a2)
            damping = np.where(todo, damping * 4.0, damping)
            todo &= ssq >= ssq_old
            if not todo.any():
                break
        damping = np.where(act, damping / 8.0, damping)
        # Then double the step while that lowers it further, and undo the
        # last: the moves 1, 2, 4, ... times the step put the iterate at
        # 1, 3, 7, ... steps; evaluated _LM_DOUBLINGS at a time, the rows kept
        # at the last before the sum of squares rose.
        todo = act & (ssq <= ssq_old)
        prev = ssq.copy()
        reached = np.zeros(m)
        for block in range(_LM_INNER // _LM_DOUBLINGS):
            if not todo.any():
                break
            k = np.arange(1, _LM_DOUBLINGS + 1) + block * _LM_DOUBLINGS
            steps = 2.0**k - 1.0  # (K,)
            rows = np.flatnonzero(todo)
            trial = z[rows, None, :] + step[rows, None, :] * steps[None, :, None]
            flat = trial.reshape(-1, 4)
            X_t, vs_t, vs4_t = (np.repeat(v[rows], steps.size, axis=0) for v in (X, vs, vs4))
            e_t = _lm_residuals(flat, X_t, vs_t, vs4_t, a2)
            ssq_t = np.concatenate(
                [prev[rows, None], (e_t * e_t).sum(-1).reshape(-1, steps.size)], 1
            )
            rose = ssq_t[:, 1:] > ssq_t[:, :-1]
            first = np.where(rose.any(1), rose.argmax(1), steps.size)  # doublings kept
            reached[rows] = np.where(first > 0, steps[np.maximum(first - 1, 0)], reached[rows])
            prev[rows] = ssq_t[np.arange(rows.size), first]
            todo[rows] = first == steps.size
        z = z + step * reached[:, None]
        e = _lm_residuals(z, X, vs, vs4, a2)
        ssq = np.where(act, (e * e).sum(-1), ssq)
        ssq_old = ssq.copy()
    return z[:, :3], (ssq <= _LM_TOLERANCE) | settled


def _lm_move(z, step, rows, e, ssq, ssq_old, X, vs, vs4, a2):
    """One trial move of the unknowns on `rows`: new z, residuals, sums of
    squares (new and before)."""
    z = np.where(rows[:, None], z + step, z)
    e_new = _lm_residuals(z, X, vs, vs4, a2)
    e = np.where(rows[:, None], e_new, e)
    ssq_old = np.where(rows, ssq, ssq_old)
    ssq = np.where(rows, (e * e).sum(-1), ssq)
    return z, e, ssq, ssq_old


# ---- the length over the surface --------------------------------------------------------


def _surface_path(a, factor, r1: Dual, r2: Dual, vs: Dual, vs4: Dual, far: np.ndarray):
    """OpenSim's polyline from r1 to r2 on the section (scaled): its length
    (Dual (m,)), its points (m, kmax + 1, 3) and point counts (m,)."""
    chord = r1 - r2
    chord_m = np.linalg.norm(chord.value, axis=-1) / factor  # [m]
    short = chord_m < _SEGMENT_LENGTH
    nseg = np.where(short, 1, np.minimum((chord_m / _SEGMENT_LENGTH).astype(int), _MAX_SEGMENTS))
    nseg = np.maximum(nseg, 1)
    # Rays start where the plane crosses the axis most normal to it.
    imax = np.argmax(np.abs(vs.value), axis=-1)
    reach = -vs4 / vs.take(imax)
    a0 = dual.stack([dual.where(imax == i, reach, 0.0) for i in range(3)])
    ar1 = dual.normalize(r1 - a0)
    ar2 = dual.normalize(r2 - a0)
    phi0 = dual.arccos(dual.dot(ar1, ar2))
    vsz = dual.normalize(dual.cross(ar1, ar2))
    vsy = dual.cross(vsz, ar1)
    sweep = dual.where(far, phi0 - 2.0 * np.pi, phi0)
    dphi = sweep / nseg.astype(float)
    kmax = int(nseg.max())
    k = np.arange(1, kmax, dtype=float)  # interior points
    if kmax > 1:
        phi = dphi[:, None] * k[None, :]
        rays = (
            ar1[:, None, :] * dual.cos(phi)[..., None] + vsy[:, None, :] * dual.sin(phi)[..., None]
        )
        fr = rays / a
        fa = a0 / a
        qa = dual.dot(fr, fr)
        qb = dual.dot(fr, fa[:, None, :]) * 2.0
        qc = dual.dot(fa, fa) - 1.0
        mu3 = (dual.sqrt(qb * qb - qa * qc[:, None] * 4.0) - qb) / (qa * 2.0)
        interior = a0[:, None, :] + rays * mu3[..., None]
        pts = dual.concat([r1[:, None, :], interior, r2[:, None, :]], axis=-2)
    else:
        pts = dual.concat([r1[:, None, :], r2[:, None, :]], axis=-2)
    # Past a segment's own count, its points collapse onto r2 (zero pieces).
    idx = np.arange(kmax + 1)
    pts = dual.where((idx[None, :] >= nseg[:, None])[..., None], r2[:, None, :], pts)
    arc = dual.norm(pts[:, 1:, :] - pts[:, :-1, :]).sum(-1)
    arc = dual.where(short, dual.norm(chord), arc)
    return arc, pts, nseg


def _wrap_crossing(radii, a, factor, quadrant, Pv, Sv, pe, se, method) -> list[SegmentWrap]:
    """The wrap of segments that cross the ellipsoid (scaled end points)."""
    P, S = dual.variables(Pv, Sv)
    c1, start1, start2 = _plane_point(a, radii, P, S, method, quadrant)
    vs = dual.normalize(dual.cross(P - S, P - c1))
    vs4 = -dual.dot(vs, c1)
    r1 = _tangent_points(a, P, np.abs(pe) < _SURFACE_TOLERANCE, start1, vs, vs4)
    r2 = _tangent_points(a, S, np.abs(se) < _SURFACE_TOLERANCE, start2, vs, vs4)
    far = np.zeros(P.shape[0], dtype=bool)
    arc, pts, nseg = _surface_path(a, factor, r1, r2, vs, vs4, far)
    if quadrant != "all":
        far = _wrong_way(P.value, S.value, r1.value, r2.value, pts.value, nseg)
        if far.any():
            arc_f, pts_f, nseg_f = _surface_path(
                a, factor, r1[far], r2[far], vs[far], vs4[far], far[far]
            )
            arc = arc.put(far, arc_f)
            pts_list = _point_lists(pts.value, nseg)
            for j, pts_j in zip(
                np.flatnonzero(far), _point_lists(pts_f.value, nseg_f), strict=True
            ):
                pts_list[j] = pts_j
        else:
            pts_list = _point_lists(pts.value, nseg)
    else:
        pts_list = _point_lists(pts.value, nseg)
    total = dual.norm(P - r1) + arc + dual.norm(r2 - S)
    out = []
    for j in range(P.shape[0]):
        out.append(
            SegmentWrap(
                "mandatory",
                r1.value[j] / factor,
                r2.value[j] / factor,
                float(arc.value[j] / factor),
                pts_list[j] / factor,
                total.grad[0:3, j].copy(),
                total.grad[3:6, j].copy(),
            )
        )
    return out


def _point_lists(pts: np.ndarray, nseg: np.ndarray) -> list[np.ndarray]:
    return [pts[j, : nseg[j] + 1].copy() for j in range(pts.shape[0])]


def _wrong_way(P, S, r1, r2, pts, nseg) -> np.ndarray:
    """With a quadrant, whether the path's first or last piece turns back
    towards its end point (then OpenSim goes round the far side)."""
    m = P.shape[0]
    j = np.arange(m)
    w1 = pts[j, 1]
    w2 = pts[j, np.maximum(nseg - 1, 0)]
    back1 = ((P - r1) * (w1 - r1)).sum(-1) > 0.0
    back2 = ((S - r2) * (w2 - r2)).sum(-1) > 0.0
    return (nseg >= 2) & (back1 | back2)
