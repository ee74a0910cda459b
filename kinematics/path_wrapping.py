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
this whole procedure: each frame is evaluated once per given direction (the
caller's: how the path points and wrap frames move per unit of one
coordinate), so the derivative of the length includes how every tangent
point moves, through every pass. Wrap types whose algorithm is not
complex-step safe (those answering only through the single-segment
interface) contribute their segment gradients ``dlength_dp``/``dlength_ds``
instead, their tangent points moving with the wrap body: exact for a path
with one wrap.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
from mrsolve.models.model import Muscle, WrapCylinder, WrapEllipsoid, WrapObject, WrapSphere

from .wrap_cylinder import cylinder_rows
from .wrap_ellipsoid import wrap_ellipsoid_batch
from .wrap_math import COMPLEX_STEP, norm, rotate
from .wrap_segment import DRAW_STEP, STATUS_CODES, WrapRows, segment_caller
from .wrap_sphere import sphere_rows

__all__ = [
    "CONVERGENCE",
    "MAX_PASSES",
    "Directions",
    "MuscleWrapping",
    "WrapJob",
    "WrapStates",
    "wrap_muscle",
    "wrap_muscles",
]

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
        segment: (n, K) index of the last path point (of the muscle's
            points) before wrap k's tangent points, -1 without a wrap.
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
        derivative: (n, D) dl along each of the D given directions [m per
            unit], or None without directions.
        states: What each wrap did.
        paths: Per frame, the path polyline in ground, surface points of
            every wrap included (n arrays (k, 3) [m]); None unless asked.
        elements: With `paths`, per frame the final path as OpenSim holds
            it: (elements, where, measured): the elements (>= 0: a path
            point's index; -(2k + 1), -(2k + 2): wrap k's tangent points),
            their locations in ground now and where OpenSim's length
            measures them (a tangent point's first reading, see the module
            docstring) [m].
    """

    length: np.ndarray
    derivative: np.ndarray | None
    states: WrapStates
    paths: list[np.ndarray] | None = None
    elements: list[tuple[tuple[int, ...], np.ndarray, np.ndarray]] | None = None


@dataclass(frozen=True, eq=False)
class Directions:
    """D directions of motion per frame, along which to differentiate.

    Attributes:
        x: (n, D, N, 3) velocity of every path point, ground [m per unit].
        rot: (n, D, K, 3, 3) rate of every wrap frame's rotation matrix.
        org: (n, D, K, 3) velocity of every wrap frame's origin [m per unit].
    """

    x: np.ndarray
    rot: np.ndarray
    org: np.ndarray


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
    screw: np.ndarray | None = None  # (R, K, 7) axis, angle, shift of each arc, for drawing
    points: np.ndarray | None = None  # (R, K) surface points of types without a screw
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


@dataclass(frozen=True, eq=False)
class WrapJob:
    """One muscle's path over n frames, to wrap.

    Attributes:
        muscle: The muscle (its PathWraps).
        objects: The wrap object of each PathWrap.
        x: (n, N, 3) its path points in ground [m] (all, active or not).
        active: (n, N) which points take part.
        wrap_rot, wrap_org: (n, K, 3, 3), (n, K, 3) the wrap frames in ground.
        directions: Differentiate along these (complex steps), or None.
    """

    muscle: Muscle
    objects: list[WrapObject]
    x: np.ndarray
    active: np.ndarray
    wrap_rot: np.ndarray
    wrap_org: np.ndarray
    directions: Directions | None = None


def wrap_muscle(
    muscle: Muscle,
    objects: list[WrapObject],
    x: np.ndarray,
    active: np.ndarray,
    wrap_rot: np.ndarray,
    wrap_org: np.ndarray,
    *,
    directions: Directions | None = None,
    paths: bool = False,
    source: str = "",
) -> MuscleWrapping:
    """The wrapped path of one muscle over n frames (see :class:`WrapJob`
    for the arguments; `paths`: also return the polylines with surface
    points; `source`: the model file, for errors)."""
    job = WrapJob(muscle, objects, x, active, wrap_rot, wrap_org, directions)
    return wrap_muscles([job], paths=paths, source=source)[0]


def wrap_muscles(
    jobs: list[WrapJob], *, paths: bool = False, source: str = ""
) -> list[MuscleWrapping]:
    """:func:`wrap_muscle` for several muscles at once: each step of the
    procedure calls each wrap algorithm once for every muscle's candidates."""
    state = [_Path(job, paths) for job in jobs]
    for kk in range(MAX_PASSES):
        for i in range(max((p.nk for p in state), default=0)):
            requests = []
            for p in state:
                if i < p.nk and kk < p.passes:
                    groups, p.groups = p.groups, []
                    for g in groups:
                        requests += p.prepare(g, i)
            for req, out in zip(requests, _run(requests, source), strict=True):
                req.path.groups += req.path.select(req, out)
        for p in state:
            if kk < p.passes:
                p.end_pass(kk)
        if not any(p.groups for p in state):
            break
    return [p.result() for p in state]


@dataclass(frozen=True, eq=False)
class _Request:
    """The candidate segments of one group for one wrap, in its frame."""

    path: _Path
    group: _Group
    slot: int
    structure: tuple[int, ...]
    candidates: list[int]
    p: np.ndarray  # (C * R, 3) [m]
    s: np.ndarray

    @property
    def k(self) -> int:
        return self.group.order[self.slot]

    @property
    def obj(self) -> WrapObject:
        return self.path.objects[self.k]


class _Path:
    """One muscle's rows and groups through the procedure."""

    def __init__(self, job: WrapJob, draw: bool):
        n = job.x.shape[0]
        self.n, self.nk = n, len(job.objects)
        self.muscle, self.objects = job.muscle, job.objects
        self.per_frame = max(job.directions.x.shape[1], 1) if job.directions is not None else 1
        self.has_directions = job.directions is not None and job.directions.x.shape[1] > 0
        self.rows = _rows(job.x, job.wrap_rot, job.wrap_org, job.directions)
        frame_of = np.repeat(np.arange(n), self.per_frame)
        self.groups = _initial_groups(job.active[frame_of], self.nk)
        self.finished: list[_Group] = []
        nrows = frame_of.size
        self.length = np.zeros(nrows, dtype=self.rows.x.dtype)
        self.last = np.full(nrows, np.inf)
        self.passes = 1 if self.nk < 2 else MAX_PASSES
        npts = job.x.shape[1]
        self.ranges = [_point_range(w.range, npts) for w in job.muscle.wraps]
        self.draw = draw

    def prepare(self, g: _Group, i: int) -> list[_Request]:
        """Remove the slot-i wrap's tangent points from group g and, if it
        may wrap, the request for its candidates (else g moves on as is)."""
        rows, k = self.rows, g.order[i]
        structure = list(g.structure)
        if _tangent(k, 1) in structure:
            at = structure.index(_tangent(k, 1))
            del structure[at : at + 2]
        structure = tuple(structure)
        rows.last_status[g.rows, i] = NO_WRAP
        moved_on = _Group(structure, g.order, g.rows)
        if not self.objects[k].active:
            self.groups.append(moved_on)
            return []
        lo, hi = self.ranges[k]
        points = [e for e in structure if e >= 0 and lo <= e <= hi]
        if not points:
            # OpenSim returns from applyWrapObjects: this path wraps no further.
            self.finished.append(moved_on)
            return []
        start, end = structure.index(points[0]), structure.index(points[-1])
        candidates = [
            a for a in range(start, end) if not _same_object(self.objects, *structure[a : a + 2])
        ]
        if not candidates:
            self.groups.append(moved_on)
            return []
        r = g.rows
        p = np.concatenate([rows.position(r, structure[a]) for a in candidates])
        s = np.concatenate([rows.position(r, structure[a + 1]) for a in candidates])
        nc = len(candidates)
        rot = np.tile(rows.rot[r, k], (nc, 1, 1))
        org = np.tile(rows.org[r, k], (nc, 1))
        pw = np.einsum("rji,rj->ri", rot, p - org)
        sw = np.einsum("rji,rj->ri", rot, s - org)
        return [_Request(self, g, i, structure, candidates, pw, sw)]

    def select(self, req: _Request, out: WrapRows) -> list[_Group]:
        """OpenSim's choice among the candidates of `req` (the first
        mandatory, else the wrapped one adding least length), per row; the
        resulting groups."""
        rows, g, k = self.rows, req.group, req.k
        structure, candidates = req.structure, req.candidates
        if not np.iscomplexobj(rows.x):
            # Batched with other muscles' complex steps: this one has none.
            out = _real(out)
        r = g.rows
        nr, nc = r.size, len(candidates)
        status = out.status.reshape(nc, nr)
        mandatory = status == MANDATORY
        any_mandatory = mandatory.any(axis=0)
        first_mandatory = np.argmax(mandatory, axis=0)
        # OpenSim measures the length change of a candidate that wraps, until
        # a mandatory one ends the search; that reads its ends' ground locations.
        measured = (status == WRAPPED) & (np.cumsum(mandatory, axis=0) == 0)
        cost = np.full((nc, nr), np.inf)
        rot = np.tile(rows.rot[r, k], (nc, 1, 1))
        org = np.tile(rows.org[r, k], (nc, 1))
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
        rows.last_status[r, req.slot] = np.where(any_mandatory, MANDATORY, status[-1])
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
            if self.draw:
                _keep_drawing(rows, rr, k, out, flat)
            a = candidates[b] + 1
            new = structure[:a] + (_tangent(k, 1), _tangent(k, 2)) + structure[a:]
            out_groups.append(_Group(new, g.order, rr))
        return out_groups

    def end_pass(self, kk: int) -> None:
        """Lengths at the end of pass kk; converged rows finish; after the
        first pass, OpenSim's order swap."""
        still = []
        for g in self.groups:
            self.length[g.rows] = _path_length(self.rows, g, self.objects)
            converged = np.abs(np.real(self.length[g.rows]) - self.last[g.rows]) < CONVERGENCE
            self.last[g.rows] = np.real(self.length[g.rows])
            if kk == self.passes - 1 or converged.all():
                self.finished.append(g)
                continue
            if converged.any():
                self.finished.append(_Group(g.structure, g.order, g.rows[converged]))
                g = _Group(g.structure, g.order, g.rows[~converged])
            still += _maybe_swap(g, self.rows) if kk == 0 else [g]
        self.groups = still

    def result(self) -> MuscleWrapping:
        groups = self.finished + self.groups
        for g in groups:
            self.length[g.rows] = _path_length(self.rows, g, self.objects)
        length = self.length.reshape(self.n, self.per_frame)
        derivative = np.imag(length) / COMPLEX_STEP if self.has_directions else None
        states = _states(self.rows, groups, self.per_frame, self.n, self.nk)
        drawn = elements = None
        if self.draw:
            drawn = _polylines(self.rows, groups, self.per_frame, self.n)
            elements = _elements(self.rows, groups, self.per_frame, self.n)
        return MuscleWrapping(np.real(length[:, 0]), derivative, states, drawn, elements)


def _run(requests: list[_Request], source: str) -> list[WrapRows]:
    """Every request's wrap results: one call per vectorized wrap type for
    all of them, the single-segment functions of the others per request."""
    out: list[WrapRows | None] = [None] * len(requests)
    for kind, run in ((WrapCylinder, _cylinders), (WrapSphere, _spheres)):
        batch = [k for k, q in enumerate(requests) if type(q.obj) is kind]
        if not batch:
            continue
        sizes = [requests[k].p.shape[0] for k in batch]
        rows = run([requests[k] for k in batch])
        for k, part in zip(batch, _split(rows, sizes), strict=True):
            out[k] = part
    for k, q in enumerate(requests):
        if out[k] is None:
            several = q.path.nk > 1
            method = q.path.muscle.wraps[q.k].method
            if type(q.obj) is WrapEllipsoid:
                # One vectorized call for all of the request's segments.
                batch = partial(wrap_ellipsoid_batch, q.obj, method=method)
                out[k] = _segment_rows(None, q.p, q.s, batch)
            else:
                out[k] = _segment_rows(segment_caller(q.obj, method, several, source), q.p, q.s)
    return out


def _per_row(requests: list[_Request], value) -> np.ndarray:
    return np.concatenate([np.full(q.p.shape[0], value(q)) for q in requests])


def _cylinders(requests: list[_Request]) -> WrapRows:
    return cylinder_rows(
        np.concatenate([q.p for q in requests]),
        np.concatenate([q.s for q in requests]),
        _per_row(requests, lambda q: q.obj.radius),
        _per_row(requests, lambda q: q.obj.length),
        _per_row(requests, lambda q: q.obj.wrap_axis),
        _per_row(requests, lambda q: q.obj.wrap_sign),
        _per_row(requests, lambda q: q.path.nk > 1),
    )


def _spheres(requests: list[_Request]) -> WrapRows:
    return sphere_rows(
        np.concatenate([q.p for q in requests]),
        np.concatenate([q.s for q in requests]),
        _per_row(requests, lambda q: q.obj.radius),
        _per_row(requests, lambda q: q.obj.wrap_axis),
        _per_row(requests, lambda q: q.obj.wrap_sign),
    )


def _real(rows: WrapRows) -> WrapRows:
    def real(a):
        return None if a is None else np.real(a)

    return WrapRows(
        rows.status,
        real(rows.r1),
        real(rows.r2),
        real(rows.length),
        real(rows.screw_axis),
        real(rows.screw_angle),
        real(rows.screw_shift),
        rows.points,
    )


def _split(rows: WrapRows, sizes: list[int]) -> list[WrapRows]:
    """`rows` cut into consecutive parts of the given sizes."""
    out, at = [], 0
    for n in sizes:
        sl = slice(at, at + n)
        at += n

        def cut(a, sl=sl):
            return None if a is None else a[sl]

        out.append(
            WrapRows(
                rows.status[sl],
                rows.r1[sl],
                rows.r2[sl],
                rows.length[sl],
                cut(rows.screw_axis),
                cut(rows.screw_angle),
                cut(rows.screw_shift),
                cut(rows.points),
            )
        )
    return out


def _rows(x, wrap_rot, wrap_org, directions: Directions | None) -> _Rows:
    """Rows of the computation: one per frame, or one per (frame, direction)
    with that direction's complex step applied."""
    n, npts, _ = x.shape
    nk = wrap_rot.shape[1]
    if directions is None or directions.x.shape[1] == 0:
        x_r, rot_r, org_r = x.astype(float), wrap_rot.astype(float), wrap_org.astype(float)
    else:
        h = 1j * COMPLEX_STEP
        ndir = directions.x.shape[1]
        x_r = (x[:, None] + h * directions.x).reshape(n * ndir, npts, 3)
        rot_r = (wrap_rot[:, None] + h * directions.rot).reshape(n * ndir, nk, 3, 3)
        org_r = (wrap_org[:, None] + h * directions.org).reshape(n * ndir, nk, 3)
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
        last_status=np.zeros((nrows, nk), dtype=int),
    )


def _initial_groups(active: np.ndarray, nk: int) -> list[_Group]:
    patterns, inverse = np.unique(active, axis=0, return_inverse=True)
    inverse = np.reshape(inverse, -1)
    order = tuple(range(nk))
    return [
        _Group(tuple(int(j) for j in np.flatnonzero(p)), order, np.flatnonzero(inverse == g))
        for g, p in enumerate(patterns)
    ]


def _point_range(rng: tuple[int, int], npts: int) -> tuple[int, int]:
    first, last = rng
    return (0 if first < 1 else first - 1), (npts - 1 if last < 1 else last - 1)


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


def _states(rows: _Rows, groups: list[_Group], per_frame: int, n: int, nk: int) -> WrapStates:
    """What each wrap did at each of the n frames (from each frame's first row)."""
    wraps = np.zeros((n, nk), dtype=bool)
    segment = np.full((n, nk), -1)
    turn = np.zeros((n, nk, 3))
    for g in groups:
        first = g.rows[g.rows % per_frame == 0]
        t = first // per_frame
        for k in range(nk):
            if _tangent(k, 1) in g.structure:
                at = g.structure.index(_tangent(k, 1))
                wraps[t, k] = True
                segment[t, k] = max(e for e in g.structure[:at] if e >= 0)
                turn[t, k] = np.einsum(
                    "rij,rj->ri", np.real(rows.rot[first, k]), rows.turn[first, k]
                )
    return WrapStates(wraps, segment, turn)


def _keep_drawing(rows: _Rows, rr: np.ndarray, k: int, out: WrapRows, flat: np.ndarray) -> None:
    """Remember how to draw the arcs of wrap k at rows rr (results `flat`)."""
    if out.points is not None:
        if rows.points is None:
            rows.points = np.empty(rows.arc.shape, dtype=object)
        rows.points[rr, k] = [out.points[f] for f in flat]
        return
    if rows.screw is None:
        rows.screw = np.zeros((*rows.arc.shape, 7))
    rows.screw[rr, k, :3] = np.real(out.screw_axis[flat])
    rows.screw[rr, k, 3] = np.real(out.screw_angle[flat])
    rows.screw[rr, k, 4:] = np.real(out.screw_shift[flat])


def _polylines(rows: _Rows, groups: list[_Group], per_frame: int, n: int) -> list[np.ndarray]:
    """Each frame's path in ground [m]: its points, each wrap's arc drawn
    with points about DRAW_STEP apart (from the frame's first row)."""
    out: list[np.ndarray | None] = [None] * n
    for g in groups:
        first = g.rows[g.rows % per_frame == 0]
        pieces = []
        for e in g.structure:
            if e >= 0:
                pieces.append([np.real(p)[None] for p in rows.x[first, e]])
            elif e == _tangent(_wrap_of(e), 1):
                pieces.append(_arcs(rows, first, _wrap_of(e)))
        for i, r in enumerate(first):
            out[r // per_frame] = np.concatenate([piece[i] for piece in pieces])
    return out


def _elements(rows: _Rows, groups: list[_Group], per_frame: int, n: int) -> list:
    """Each frame's final path: elements, current and measured ground locations."""
    out: list = [None] * n
    for g in groups:
        first = g.rows[g.rows % per_frame == 0]
        now = np.stack([np.real(rows.position(first, e)) for e in g.structure], axis=1)
        seen = np.stack([np.real(rows.ground(first, e)) for e in g.structure], axis=1)
        for i, r in enumerate(first):
            out[r // per_frame] = (g.structure, now[i], seen[i])
    return out


def _arcs(rows: _Rows, rr: np.ndarray, k: int) -> list[np.ndarray]:
    """The arcs of wrap k at rows rr, in ground [m]."""
    rot, org = np.real(rows.rot[rr, k]), np.real(rows.org[rr, k])
    if rows.points is not None and rows.points[rr[0], k] is not None:
        local = [rows.points[r, k] for r in rr]
        return [pts @ R.T + o for pts, R, o in zip(local, rot, org, strict=True)]
    screw, r1 = rows.screw[rr, k], np.real(rows.t1[rr, k])
    steps = np.maximum((np.abs(np.real(rows.arc[rr, k])) / DRAW_STEP).astype(int), 1)
    arcs: list[np.ndarray | None] = [None] * rr.size
    for count in np.unique(steps):
        sel = np.flatnonzero(steps == count)
        t = np.linspace(0.0, 1.0, count + 1)
        axis = np.broadcast_to(screw[sel, None, :3], (sel.size, t.size, 3))
        start = np.broadcast_to(r1[sel, None], (sel.size, t.size, 3))
        local = rotate(start, axis, t * screw[sel, 3:4]) + t[:, None] * screw[sel, None, 4:]
        ground = np.einsum("sij,stj->sti", rot[sel], local) + org[sel, None]
        for j, i in enumerate(sel):
            arcs[i] = ground[j]
    return arcs


def _segment_rows(call, p, s, batch=None) -> WrapRows:
    """WrapRows from a single-segment function `call` (or `batch`, the same
    for many segments at once), called once per distinct (real) segment.
    Its tangent points move with the wrap body; the arc's imaginary part
    makes the wrapped segment's length change by dlength_dp . dp +
    dlength_ds . ds, the complex step of the segment gradients."""
    pr, sr = np.real(p), np.real(s)
    keys, inverse = np.unique(np.concatenate([pr, sr], axis=1), axis=0, return_inverse=True)
    inverse = np.reshape(inverse, -1)
    if batch is not None:
        results = list(batch(keys[:, :3], keys[:, 3:]))
    else:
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
