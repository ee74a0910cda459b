"""Muscle paths with wrap objects, as OpenSim 4.6's
``GeometryPath::applyWrapObjects`` builds them, for many frames at once.

For one muscle, starting from its active path points:

1. PathWraps are applied in their listed order. Each first removes its own
   tangent points from the path; an inactive wrap object then does nothing.
2. Its ``range`` (1-based; below 1: first / last point) is mapped onto the
   active points: the first and last active point within it. If there is
   none, wrapping stops there for this path.
3. Every segment between them is a candidate, except one whose ends are both
   tangent points of the same wrap. The first ``mandatory`` candidate is
   taken; otherwise, of the ``wrapped`` ones, the one that adds the least
   length (the first of equals).
4. Its two tangent points are inserted into the path, fixed on the wrap
   object's body; the arc between them counts with its surface length.
5. With several PathWraps this is repeated, each wrap seeing the others'
   current tangent points, until the path length changes by less than
   :data:`CONVERGENCE` between passes (at least two passes, at most
   :data:`MAX_PASSES`). After the first pass, if the first wrap did not wrap
   and the second had a point inside its surface (the status of the last
   candidate each looked at, as OpenSim records it), the two swap order and
   the first's tangent points are removed.

OpenSim measures lengths with each point's location in ground as it was
first read after the pose changed (``Point::getLocationInGround`` caches it
for the pose; ``PathWrapPoint::setLocation`` does not clear that cache).
With several PathWraps a wrap's tangent points are therefore measured where
they were when first read (by a length change of a candidate that wraps, or
by the length at the end of a pass), even after a later pass has moved them;
the wrap algorithms themselves see the points' current locations. This is
reproduced (:meth:`_Rows.ground`): it changes the lengths of such paths by
millimetres. OpenSim also keeps each PathWrap's previous result between
calls; the cylinder and sphere do not use it, so these paths depend on the
pose only (for one call on a fresh pose, as OpenSim's length after a change
of pose).

Derivatives are complex steps (:mod:`~mrsolve.kinematics.wrap_math`) through
this whole procedure: each frame is evaluated once per direction, moving one
path point along one ground axis or one wrap object's frame along one
linear or angular ground axis, so the gradient of the length includes how
every tangent point moves, through every pass. Wrap types whose algorithm
is not complex-step safe (those answering only through the single-segment
interface) contribute their segment gradients ``dlength_dp``/``dlength_ds``
instead, their tangent points moving with the wrap body: exact for a path
with one wrap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from mrsolve.models.model import Muscle, WrapCylinder, WrapObject, WrapSphere

from .wrap_cylinder import cylinder_rows
from .wrap_math import COMPLEX_STEP, norm
from .wrap_segment import STATUS_CODES, WrapRows, segment_caller
from .wrap_sphere import sphere_rows

__all__ = ["CONVERGENCE", "MAX_PASSES", "MuscleWrapping", "WrapStates", "wrap_muscle"]

# applyWrapObjects: stop the passes when the length changes less than this [m].
CONVERGENCE = 0.0005
MAX_PASSES = 8
NO_WRAP, INSIDE, WRAPPED, MANDATORY = (
    STATUS_CODES[k] for k in ("no_wrap", "inside", "wrapped", "mandatory")
)


def _tangent(k: int, which: int) -> int:
    """Path element of wrap k's first (which=1) or second tangent point;
    path points are elements >= 0."""
    return -(2 * k + which)


def _wrap_of(element: int) -> int:
    return (-element - 1) // 2


@dataclass(frozen=True, eq=False)
class WrapStates:
    """Per frame, what each of a muscle's PathWraps did.

    Attributes:
        wraps: (n, K) whether wrap k has tangent points in the final path.
        segment: (n, K) index of the path element (in the final path) just
            before wrap k's first tangent point, -1 without a wrap.
        turn: (n, K, 3) the wrap's rotation vector (screw axis times angle,
            ground axes [rad]); its sign tells which side the path passes.
    """

    wraps: np.ndarray
    segment: np.ndarray
    turn: np.ndarray


@dataclass(frozen=True, eq=False)
class MuscleWrapping:
    """One muscle's wrapped path over n frames.

    Attributes:
        length: (n,) l_MT [m].
        point_gradient: (n, N, 3) dl/dx of every path point, ground [-]
            (zero for inactive points); None without derivatives.
        wrap_gradient: (n, K, 6) dl/d(twist) of every wrap object's frame:
            force [-] then moment [m] about the wrap frame's origin, ground
            axes; None without derivatives.
        states: What each wrap did.
        paths: Per frame, the path polyline in ground, surface points of
            every wrap included (n arrays (k, 3) [m]); None unless asked.
    """

    length: np.ndarray
    point_gradient: np.ndarray | None
    wrap_gradient: np.ndarray | None
    states: WrapStates
    paths: list[np.ndarray] | None = None


@dataclass
class _Rows:
    """The frames (times directions) of one muscle, as complex or real arrays."""

    x: np.ndarray  # (R, N, 3) path points in ground [m]
    rot: np.ndarray  # (R, K, 3, 3) wrap frames in ground
    org: np.ndarray  # (R, K, 3) their origins [m]
    t1: np.ndarray  # (R, K, 3) tangent points, wrap frames [m]
    t2: np.ndarray
    arc: np.ndarray  # (R, K) arc lengths [m]
    turn: np.ndarray  # (R, K, 3) rotation vectors of the arcs, wrap frames [rad]
    seen: np.ndarray  # (R, K, 2, 3) tangent points in ground as first read [m]
    was_read: np.ndarray  # (R, K, 2) whether they were
    source: list = field(default_factory=list)  # per wrap: (R,) (WrapRows, row) for drawing
    last_status: np.ndarray | None = None  # (R, K) per order slot, OpenSim's result[]

    def position(self, rows: np.ndarray, element: int) -> np.ndarray:
        """Where `element` is now, in ground [m] (what the wrap algorithms see)."""
        if element >= 0:
            return self.x[rows, element]
        k = _wrap_of(element)
        t = self.t1 if element == _tangent(k, 1) else self.t2
        return np.einsum("rij,rj->ri", self.rot[rows, k], t[rows, k]) + self.org[rows, k]

    def ground(self, rows: np.ndarray, element: int) -> np.ndarray:
        """Where OpenSim's lengths take `element` to be [m]: a tangent point
        where it was when first read for this pose (and it is read now)."""
        if element >= 0:
            return self.x[rows, element]
        k, which = _wrap_of(element), 0 if element == _tangent(_wrap_of(element), 1) else 1
        new = ~self.was_read[rows, k, which]
        self.seen[rows[new], k, which] = self.position(rows[new], element)
        self.was_read[rows, k, which] = True
        return self.seen[rows, k, which]


@dataclass
class _Group:
    """Rows that share a path structure and a wrap order."""

    structure: tuple[int, ...]
    order: tuple[int, ...]
    rows: np.ndarray


def wrap_muscle(
    muscle: Muscle,
    objects: list[WrapObject],
    x: np.ndarray,
    active: np.ndarray,
    wrap_rot: np.ndarray,
    wrap_org: np.ndarray,
    *,
    derivatives: bool,
    paths: bool = False,
    source: str = "",
) -> MuscleWrapping:
    """The wrapped path of one muscle over n frames.

    Args:
        muscle: The muscle (its PathWraps).
        objects: The wrap object of each PathWrap.
        x: (n, N, 3) its path points in ground [m] (all, active or not).
        active: (n, N) which points take part.
        wrap_rot, wrap_org: (n, K, 3, 3), (n, K, 3) the wrap frames in ground.
        derivatives: Compute the gradients (complex steps).
        paths: Also return the path polylines with surface points.
        source: The model file, for errors.
    """
    n, npts, _ = x.shape
    nk = len(objects)
    ndir = 3 * npts + 6 * nk if derivatives else 1
    rows = _rows(x, wrap_rot, wrap_org, derivatives)
    frame_of = np.repeat(np.arange(n), ndir)
    kernels = [
        _kernel(obj, w.method, nk > 1, source) for obj, w in zip(objects, muscle.wraps, strict=True)
    ]
    groups = _initial_groups(active[frame_of], nk)
    length, groups = _apply(muscle, objects, kernels, rows, groups, paths)
    lengths = np.real(length.reshape(n, ndir)[:, 0])
    point_grad = wrap_grad = None
    if derivatives:
        grad = np.imag(length.reshape(n, ndir)) / COMPLEX_STEP
        point_grad = grad[:, : 3 * npts].reshape(n, npts, 3)
        wrap_grad = grad[:, 3 * npts :].reshape(n, nk, 6)
    first = np.arange(n) * ndir
    final = {int(r): g for g in groups for r in g.rows}
    states = _states(rows, [final[int(r)] for r in first], first, nk)
    drawn = [_polyline(rows, final[int(r)], int(r)) for r in first] if paths else None
    return MuscleWrapping(lengths, point_grad, wrap_grad, states, drawn)


def _rows(x, wrap_rot, wrap_org, derivatives: bool) -> _Rows:
    """Rows of the computation: one per frame, or with derivatives one per
    (frame, direction) with that direction's complex step applied."""
    n, npts, _ = x.shape
    nk = wrap_rot.shape[1]
    if not derivatives:
        x_r, rot_r, org_r = x.astype(float), wrap_rot.astype(float), wrap_org.astype(float)
    else:
        ndir = 3 * npts + 6 * nk
        h = 1j * COMPLEX_STEP
        x_r = np.repeat(x[:, None], ndir, axis=1).astype(complex)
        rot_r = np.repeat(wrap_rot[:, None], ndir, axis=1).astype(complex)
        org_r = np.repeat(wrap_org[:, None], ndir, axis=1).astype(complex)
        for j in range(npts):
            for a in range(3):
                x_r[:, 3 * j + a, j, a] += h
        eye = np.eye(3)
        for k in range(nk):
            base = 3 * npts + 6 * k
            for a in range(3):
                org_r[:, base + a, k, a] += h
                # Turning about ground axis a: R -> (I + h [e_a]x) R.
                skew = np.cross(eye[a], eye)  # rows: e_a x e_i, i.e. [e_a]x^T
                rot_r[:, base + 3 + a, k] += h * np.einsum("ij,njk->nik", -skew, wrap_rot[:, k])
        x_r = x_r.reshape(n * ndir, npts, 3)
        rot_r = rot_r.reshape(n * ndir, nk, 3, 3)
        org_r = org_r.reshape(n * ndir, nk, 3)
    nrows = x_r.shape[0]
    dtype = x_r.dtype
    return _Rows(
        x_r,
        rot_r,
        org_r,
        np.full((nrows, nk, 3), np.nan, dtype=dtype),
        np.full((nrows, nk, 3), np.nan, dtype=dtype),
        np.zeros((nrows, nk), dtype=dtype),
        np.zeros((nrows, nk, 3)),
        np.full((nrows, nk, 2, 3), np.nan, dtype=dtype),
        np.zeros((nrows, nk, 2), dtype=bool),
        [np.full(nrows, None, dtype=object) for _ in range(nk)],
        np.zeros((nrows, nk), dtype=int),
    )


def _initial_groups(active: np.ndarray, nk: int) -> list[_Group]:
    patterns, inverse = np.unique(active, axis=0, return_inverse=True)
    inverse = np.reshape(inverse, -1)
    order = tuple(range(nk))
    return [
        _Group(tuple(int(j) for j in np.flatnonzero(p)), order, np.flatnonzero(inverse == g))
        for g, p in enumerate(patterns)
    ]


def _apply(muscle, objects, kernels, rows: _Rows, groups: list[_Group], keep_source):
    """Run applyWrapObjects on every group; returns the final length of every
    row [m] and the final groups."""
    nk = len(objects)
    nrows = rows.x.shape[0]
    length = np.zeros(nrows, dtype=rows.x.dtype)
    last = np.full(nrows, np.inf)
    finished: list[_Group] = []
    passes = 1 if nk < 2 else MAX_PASSES
    npts = rows.x.shape[1]
    ranges = [_point_range(w.range, npts) for w in muscle.wraps]
    for kk in range(passes):
        for i in range(nk):
            next_groups = []
            for g in groups:
                next_groups += _wrap_group(
                    g, i, objects, kernels, ranges, rows, finished, keep_source
                )
            groups = next_groups
        still = []
        for g in groups:
            length[g.rows] = _path_length(rows, g, objects)
            converged = np.abs(np.real(length[g.rows]) - last[g.rows]) < CONVERGENCE
            last[g.rows] = np.real(length[g.rows])
            if kk == passes - 1 or converged.all():
                finished.append(g)
                continue
            if converged.any():
                finished.append(_Group(g.structure, g.order, g.rows[converged]))
                g = _Group(g.structure, g.order, g.rows[~converged])
            if kk == 0:
                still += _maybe_swap(g, rows)
            else:
                still.append(g)
        groups = still
        if not groups:
            break
    for g in finished:
        length[g.rows] = _path_length(rows, g, objects)
    return length, finished


def _point_range(rng: tuple[int, int], npts: int) -> tuple[int, int]:
    first, last = rng
    return (0 if first < 1 else first - 1), (npts - 1 if last < 1 else last - 1)


def _wrap_group(g, i, objects, kernels, ranges, rows, finished, keep_source):
    """Apply the order-slot-i wrap to group g; returns the resulting groups
    (rows whose wrapping stopped go to `finished`)."""
    k = g.order[i]
    structure = list(g.structure)
    if _tangent(k, 1) in structure:
        at = structure.index(_tangent(k, 1))
        del structure[at : at + 2]
    structure = tuple(structure)
    rows.last_status[g.rows, i] = NO_WRAP
    if not objects[k].active:
        return [_Group(structure, g.order, g.rows)]
    lo, hi = ranges[k]
    points = [e for e in structure if e >= 0 and lo <= e <= hi]
    if not points:
        # OpenSim returns from applyWrapObjects: this path wraps no further.
        finished.append(_Group(structure, g.order, g.rows))
        return []
    start, end = structure.index(points[0]), structure.index(points[-1])
    candidates = [a for a in range(start, end) if not _same_object(objects, *structure[a : a + 2])]
    if not candidates:
        return [_Group(structure, g.order, g.rows)]
    r = g.rows
    nr, nc = r.size, len(candidates)
    p = np.concatenate([rows.position(r, structure[a]) for a in candidates])
    s = np.concatenate([rows.position(r, structure[a + 1]) for a in candidates])
    rot = np.tile(rows.rot[r, k], (nc, 1, 1))
    org = np.tile(rows.org[r, k], (nc, 1))
    pw = np.einsum("rji,rj->ri", rot, p - org)
    sw = np.einsum("rji,rj->ri", rot, s - org)
    out = kernels[k](pw, sw, objects[k])
    status = out.status.reshape(nc, nr)
    mandatory = status == MANDATORY
    any_mandatory = mandatory.any(axis=0)
    first_mandatory = np.argmax(mandatory, axis=0)
    # OpenSim measures the length change of a candidate that wraps, until a
    # mandatory one ends the search; that reads its ends' ground locations.
    measured = (status == WRAPPED) & (np.cumsum(mandatory, axis=0) == 0)
    cost = np.full((nc, nr), np.inf)
    r1g = np.einsum("rij,rj->ri", rot, out.r1) + org
    r2g = np.einsum("rij,rj->ri", rot, out.r2) + org
    for c, a in enumerate(candidates):
        m = measured[c]
        if not m.any():
            continue
        rr = r[m]
        at = c * nr + np.flatnonzero(m)
        pg, sg = rows.ground(rr, structure[a]), rows.ground(rr, structure[a + 1])
        change = norm(pg - r1g[at]) + out.length[at] + norm(sg - r2g[at]) - norm(pg - sg)
        cost[c, m] = np.where(np.isnan(np.real(change)), np.inf, np.real(change))
    shortest = np.argmin(cost, axis=0)
    wrapped = np.isfinite(cost.min(axis=0))
    best = np.where(any_mandatory, first_mandatory, np.where(wrapped, shortest, -1))
    rows.last_status[r, i] = np.where(any_mandatory, MANDATORY, status[-1])
    out_groups = []
    for b in np.unique(best):
        sel = best == b
        rr = r[sel]
        if b < 0:
            out_groups.append(_Group(structure, g.order, rr))
            continue
        flat = b * nr + np.flatnonzero(sel)
        rows.t1[rr, k] = out.r1[flat]
        rows.t2[rr, k] = out.r2[flat]
        rows.arc[rr, k] = out.length[flat]
        rows.turn[rr, k] = _turn(out, flat)
        if keep_source:
            rows.source[k][rr] = [(out, int(f)) for f in flat]
        a = candidates[b] + 1
        new = structure[:a] + (_tangent(k, 1), _tangent(k, 2)) + structure[a:]
        out_groups.append(_Group(new, g.order, rr))
    return out_groups


def _same_object(objects, a: int, b: int) -> bool:
    """Whether path elements a, b are tangent points on one wrap object (as
    OpenSim compares them: by object, so two PathWraps over one object
    count as one)."""
    return a < 0 and b < 0 and objects[_wrap_of(a)] is objects[_wrap_of(b)]


def _path_length(rows: _Rows, g: _Group, objects):
    """Straight segments plus the arcs of the wraps [m], per row of g. Between
    tangent points on one object OpenSim adds the second point's arc (a first
    tangent point carries none)."""
    total = 0.0
    s = g.structure
    for a, b in zip(s[:-1], s[1:], strict=True):
        if _same_object(objects, a, b):
            if b == _tangent(_wrap_of(b), 2):
                total = total + rows.arc[g.rows, _wrap_of(b)]
        else:
            total = total + norm(rows.ground(g.rows, b) - rows.ground(g.rows, a))
    return total


def _maybe_swap(g: _Group, rows: _Rows) -> list[_Group]:
    """After the first pass: rows whose first wrap did not wrap and whose
    second had a point inside swap the two (and drop wrap 0's points)."""
    swap = (rows.last_status[g.rows, 0] == NO_WRAP) & (rows.last_status[g.rows, 1] == INSIDE)
    if not swap.any():
        return [g]
    order = (1, 0, *g.order[2:])
    structure = list(g.structure)
    if _tangent(0, 1) in structure:
        at = structure.index(_tangent(0, 1))
        del structure[at : at + 2]
    out = [_Group(tuple(structure), order, g.rows[swap])]
    if (~swap).any():
        out.append(_Group(g.structure, g.order, g.rows[~swap]))
    return out


def _turn(out: WrapRows, flat: np.ndarray) -> np.ndarray:
    """Rotation vectors (wrap frame) of the arcs of rows `flat`: the screw's
    axis times angle, or r1 x r2 for types that give no screw."""
    if out.screw_axis is not None:
        return np.real(out.screw_axis[flat]) * np.real(out.screw_angle[flat])[:, None]
    return np.cross(np.real(out.r1[flat]), np.real(out.r2[flat]))


def _states(rows: _Rows, groups: list[_Group], first: np.ndarray, nk: int) -> WrapStates:
    n = first.size
    wraps = np.zeros((n, nk), dtype=bool)
    segment = np.full((n, nk), -1)
    turn = np.zeros((n, nk, 3))
    for t, (r, g) in enumerate(zip(first, groups, strict=True)):
        for k in range(nk):
            if _tangent(k, 1) in g.structure:
                wraps[t, k] = True
                segment[t, k] = g.structure.index(_tangent(k, 1)) - 1
                turn[t, k] = np.real(rows.rot[r, k]) @ rows.turn[r, k]
    return WrapStates(wraps, segment, turn)


def _polyline(rows: _Rows, g: _Group, r: int) -> np.ndarray:
    """Row r's path in ground [m]: its points, each wrap's arc drawn."""
    out = []
    for e in g.structure:
        if e >= 0:
            out.append(np.real(rows.x[r, e])[None])
        elif e == _tangent(_wrap_of(e), 1):
            k = _wrap_of(e)
            wrap_rows, i = rows.source[k][r]
            pts = wrap_rows.surface_points(i)
            out.append(pts @ np.real(rows.rot[r, k]).T + np.real(rows.org[r, k]))
    return np.concatenate(out)


def _kernel(obj: WrapObject, method: str, several_wraps: bool, source: str) -> Callable:
    """The vectorized wrap algorithm of `obj`'s type, as f(p, s, obj) ->
    WrapRows for (R, 3) ends in its frame."""
    if isinstance(obj, WrapCylinder):

        def cylinder(p, s, o):
            n = p.shape[0]
            return cylinder_rows(
                p,
                s,
                np.full(n, o.radius),
                np.full(n, o.length),
                np.full(n, o.wrap_axis),
                np.full(n, o.wrap_sign),
                several_wraps,
            )

        return cylinder
    if isinstance(obj, WrapSphere):

        def sphere(p, s, o):
            n = p.shape[0]
            return sphere_rows(
                p, s, np.full(n, o.radius), np.full(n, o.wrap_axis), np.full(n, o.wrap_sign)
            )

        return sphere
    call = segment_caller(obj, method, several_wraps, source)
    return lambda p, s, o: _segment_rows(call, p, s)


def _segment_rows(call, p, s) -> WrapRows:
    """WrapRows from a single-segment function, called once per distinct
    (real) segment. Its tangent points move with the wrap body; the arc's
    imaginary part makes the wrapped segment's length change by
    dlength_dp . dp + dlength_ds . ds, the complex step of the segment
    gradients."""
    pr, sr = np.real(p), np.real(s)
    keys, inverse = np.unique(np.concatenate([pr, sr], axis=1), axis=0, return_inverse=True)
    inverse = np.reshape(inverse, -1)
    results = [call(key[:3], key[3:]) for key in keys]
    n = p.shape[0]
    status = np.array([STATUS_CODES[results[u].status] for u in inverse])
    r1 = np.array([results[u].r1 for u in inverse]).reshape(n, 3)
    r2 = np.array([results[u].r2 for u in inverse]).reshape(n, 3)
    arc = np.array([results[u].length for u in inverse], dtype=float)
    if np.iscomplexobj(p) or np.iscomplexobj(s):
        gp = np.array([results[u].dlength_dp for u in inverse]).reshape(n, 3)
        gs = np.array([results[u].dlength_ds for u in inverse]).reshape(n, 3)
        with np.errstate(invalid="ignore"):
            straight = np.imag(norm(p - r1) + norm(r2 - s))
            wanted = np.sum(gp * np.imag(p), axis=1) + np.sum(gs * np.imag(s), axis=1)
        wraps = status >= WRAPPED
        arc = arc + 1j * np.where(wraps, wanted - straight, 0.0)
    return WrapRows(status, r1, r2, arc, points=tuple(results[u].surface_points for u in inverse))
