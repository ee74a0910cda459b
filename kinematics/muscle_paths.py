"""Muscle-tendon lengths, lengthening velocities and moment arms.

A muscle's path is the polyline through its active path points, so
``l_MT = sum_i |x_{i+1} - x_i|`` and, with unit segment directions ``e_i``,
``dl_MT/dq = sum_i e_i . (dx_{i+1}/dq - dx_i/dq)``. Point Jacobians come
from Pinocchio frame Jacobians of the bodies,
``dx/dq_pin = J_v - [x - o]_x J_w``, chained through the coupling Jacobian
to the model coordinates, plus, for a moving path point, the derivative of
its location functions. The moment arm is OpenSim's ``r = -dl_MT/dq``, and
``v_MT = dl_MT/dq . qdot``. A conditional path point takes part while its
coordinate lies within its range widened by :data:`CONDITIONAL_TOLERANCE`
at both ends (bounds included), as OpenSim's
``ConditionalPathPoint::isActive`` decides.

:func:`path_geometry` works on many frames at once (chunks of
``_CHUNK_FRAMES``): moving points' location functions are evaluated for all
frames in one call each, and frames whose conditional points are in the same
state share one set of segments. It never forms point Jacobians: with the
body Jacobian ``(J_v, J_w)`` at the body origin ``o``,
``e . dx/dq = [e, (x - o) x e] . [J_v; J_w]``, so each segment end
contributes a unit wrench; the wrenches are summed per muscle and body and
multiplied by the body Jacobians (one small matrix product per frame).

Muscles with PathWraps take their paths from
:mod:`~mrsolve.kinematics.path_wrapping` (OpenSim's wrapping procedure, all
wrapped muscles at once). Their dl/dq are complex steps through that
procedure along each coordinate that moves some but not all of the
muscle's bodies (the others move its path rigidly: dl/dq = 0): per unit of
the coordinate, every path point moves by J_v + J_w x (x - o) of its body
(plus a moving point's location derivative) and every wrap frame turns by
J_w and moves by J_v + J_w x (o_W - o) of its body, so the derivative
includes how the tangent points move, through every pass. With coordinate
couplers, the moment arms are OpenSim's: on the constraint manifold
(:mod:`~mrsolve.kinematics.couplers`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from mrsolve.models.model import ConditionalPathPoint, MovingPathPoint

from .couplers import manifold_moment_arms
from .path_switches import PathSwitch, find_switches
from .path_wrapping import Directions, WrapJob, WrapStates, wrap_muscles
from .skeleton import Skeleton

__all__ = [
    "CONDITIONAL_TOLERANCE",
    "PathGeometry",
    "FrameKinematics",
    "body_kinematics",
    "path_geometry",
    "path_points",
]

# OpenSim 4 counts a conditional path point as active while
# range[0] - 1e-5 <= q <= range[1] + 1e-5 [rad or m].
CONDITIONAL_TOLERANCE = 1e-5


@dataclass(frozen=True, eq=False)
class FrameKinematics:
    """Body poses and Jacobians over a trajectory.

    Attributes:
        rotations: (n, n_bodies, 3, 3) body rotations in ground.
        origins: (n, n_bodies, 3) body origins in ground [m].
        jacobians: (n, n_bodies, 6, n_coord) body Jacobians w.r.t. the model
            coordinates, linear part of the origin first, then angular,
            expressed in ground axes; None when not requested.
    """

    rotations: np.ndarray
    origins: np.ndarray
    jacobians: np.ndarray | None


@dataclass(frozen=True, eq=False)
class PathGeometry:
    """Muscle path quantities over a trajectory.

    Attributes:
        length: (n, n_muscles) muscle-tendon length l_MT [m].
        moment_arm: (n, n_muscles, n_coord) r = -dl_MT/dq [m] (or [-] about
            translational coordinates), as OpenSim's computeMomentArm
            defines it: with the model's coordinate couplers enforced (see
            :func:`~mrsolve.kinematics.couplers.manifold_moment_arms`).
        velocity: (n, n_muscles) lengthening velocity v_MT [m/s], or None.
        partial_moment_arm: -dl_MT/dq with each coordinate moved alone
            (couplers ignored); the same array as ``moment_arm`` when the
            model has no couplers.
        switches: Where a wrap engaged, disengaged, moved to another segment
            or to the other side of its surface between consecutive frames
            (:func:`~mrsolve.kinematics.path_switches.find_switches`).
        wrap_states: Per wrapped muscle (by name), what each of its PathWraps
            did at each frame.
    """

    length: np.ndarray
    moment_arm: np.ndarray
    velocity: np.ndarray | None
    partial_moment_arm: np.ndarray | None = None
    switches: tuple[PathSwitch, ...] = ()
    wrap_states: dict[str, WrapStates] = field(default_factory=dict)


def body_kinematics(skel: Skeleton, q: np.ndarray, jacobians: bool = True) -> FrameKinematics:
    """Poses (and Jacobians) of every body of the model at poses `q`
    (n, n_coord) [rad or m]."""
    conf = skel.configuration(q)
    pm = skel.pin_model
    data = pm.createData()
    fids = list(skel.body_frames.values())
    n, nb = conf.q.shape[0], len(fids)
    rot = np.zeros((n, nb, 3, 3))
    org = np.zeros((n, nb, 3))
    jac = np.zeros((n, nb, 6, skel.n_coordinates)) if jacobians else None
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for t in range(n):
        qt = conf.q[t]
        if jacobians:
            pin.computeJointJacobians(pm, data, qt)
        else:
            pin.forwardKinematics(pm, data, qt)
        pin.updateFramePlacements(pm, data)
        for b, fid in enumerate(fids):
            m = data.oMf[fid]
            rot[t, b] = m.rotation
            org[t, b] = m.translation
            if jacobians:
                # (6, nv): Pinocchio hands back a (6,) vector when nv == 1.
                j6 = np.reshape(pin.getFrameJacobian(pm, data, fid, world), (6, pm.nv))
                jac[t, b] = j6 @ conf.coupling[t]
    return FrameKinematics(rot, org, jac)


@dataclass(frozen=True, eq=False)
class _PathTable:
    """All muscles' path points flattened, muscle after muscle."""

    muscle: np.ndarray  # (P,) muscle index
    body: np.ndarray  # (P,) body index
    location: np.ndarray  # (P, 3) fixed location in body [m]
    conditional: list[tuple[int, int, float, float]]  # point, coord, lo, hi
    moving: list[tuple[int, MovingPathPoint, tuple[int | None, ...]]]


def _path_table(skel: Skeleton, muscles) -> _PathTable:
    model = skel.model
    bodies = list(skel.body_frames)
    coords = model.coordinate_names
    mi, bi, loc, cond, mov = [], [], [], [], []
    for k, m in enumerate(muscles):
        for p in m.path:
            idx = len(mi)
            mi.append(k)
            bi.append(bodies.index(p.body))
            loc.append(p.location)
            if isinstance(p, ConditionalPathPoint):
                cond.append((idx, coords.index(p.coordinate), *p.range))
            elif isinstance(p, MovingPathPoint):
                ci = tuple(None if c is None else coords.index(c) for c in p.coordinates)
                mov.append((idx, p, ci))
    return _PathTable(
        np.array(mi, dtype=int),
        np.array(bi, dtype=int),
        np.array(loc, dtype=float).reshape(-1, 3),
        cond,
        mov,
    )


def _local_locations(
    table: _PathTable, q: np.ndarray, derivatives: bool
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Point locations in their bodies (n, P, 3) [m] at poses `q` (n, nc);
    with `derivatives`, the moving points' location derivatives (n, M, 3, nc)
    (else None); and each point's slot among the moving points (-1: fixed)."""
    n, nc = q.shape
    npts = table.muscle.size
    local = np.broadcast_to(table.location, (n, npts, 3)).copy()
    moving_slot = np.full(npts, -1)
    dlocal = np.zeros((n, len(table.moving), 3, nc)) if derivatives else None
    for k, (idx, p, ci) in enumerate(table.moving):
        moving_slot[idx] = k
        for ax in range(3):
            if ci[ax] is None:
                local[:, idx, ax] = p.functions[ax].value(0.0)
                continue
            xc = q[:, ci[ax]]
            local[:, idx, ax] = p.functions[ax].value(xc)
            if derivatives:
                dlocal[:, k, ax, ci[ax]] = p.functions[ax].derivative(xc, 1)
    return local, dlocal, moving_slot


def _active_points(table: _PathTable, q: np.ndarray) -> np.ndarray:
    """(n, P) whether each path point takes part at poses `q` (n, nc)."""
    active = np.ones((q.shape[0], table.muscle.size), dtype=bool)
    for idx, c, lo, hi in table.conditional:
        active[:, idx] = (lo - CONDITIONAL_TOLERANCE <= q[:, c]) & (
            q[:, c] <= hi + CONDITIONAL_TOLERANCE
        )
    return active


def path_points(
    skel: Skeleton,
    q: np.ndarray,
    muscles: tuple[str, ...] | None = None,
    kinematics: FrameKinematics | None = None,
) -> list[list[np.ndarray]]:
    """The muscles' current paths in ground at poses `q`.

    Conditional points are included only while active and moving points are
    where their location functions put them, exactly as :func:`path_geometry`
    measures the paths; a wrapped path runs over its wrap surfaces, each arc
    drawn as points about 2 mm apart from one tangent point to the other.

    Args:
        skel: The skeleton.
        q: (n, n_coord) model coordinates [rad or m].
        muscles: Muscle names (default: all, in model order).
        kinematics: Precomputed :func:`body_kinematics` at `q` (Jacobians not
            needed).

    Returns:
        One list per frame, holding per muscle a (P_i, 3) array of its path
        in ground, origin to insertion [m].
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    model = skel.model
    sel = model.muscles if muscles is None else tuple(model.muscle(m) for m in muscles)
    table = _path_table(skel, sel)
    fk = kinematics if kinematics is not None else body_kinematics(skel, q, jacobians=False)
    local, _, _ = _local_locations(table, q, derivatives=False)
    x = np.einsum("tpij,tpj->tpi", fk.rotations[:, table.body], local) + fk.origins[:, table.body]
    active = _active_points(table, q)
    # Points are stored muscle after muscle: split each frame's active points
    # at the muscle boundaries.
    out = []
    for t in range(q.shape[0]):
        keep = np.flatnonzero(active[t])
        bounds = np.searchsorted(table.muscle[keep], np.arange(1, len(sel)))
        out.append(np.split(x[t, keep], bounds))
    wrapped = [k for k, m in enumerate(sel) if m.wraps]
    jobs = [
        _job(
            skel,
            sel[k],
            fk,
            slice(None),
            x[:, table.muscle == k],
            active[:, table.muscle == k],
            None,
        )
        for k in wrapped
    ]
    for k, w in zip(wrapped, wrap_muscles(jobs, paths=True, source=model.source), strict=True):
        for t in range(q.shape[0]):
            out[t][k] = w.paths[t]
    return out


# Frames processed together by path_geometry (bounds its memory to a few
# tens of MB whatever the length of the motion); a wrapped muscle's frames
# are each evaluated in 3 N + 6 K complex-step directions.
_CHUNK_FRAMES = 128
_WRAP_CHUNK_FRAMES = 256


def path_geometry(
    skel: Skeleton,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    muscles: tuple[str, ...] | None = None,
    kinematics: FrameKinematics | None = None,
) -> PathGeometry:
    """l_MT, moment arms and (with `qd`) v_MT of the muscles at poses `q`.

    Args:
        skel: The skeleton.
        q: (n, n_coord) model coordinates [rad or m].
        qd: (n, n_coord) coordinate velocities [rad/s or m/s], optional.
        muscles: Muscle names (default: all, in model order).
        kinematics: Precomputed :func:`body_kinematics` at `q` (with Jacobians).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    model = skel.model
    sel = model.muscles if muscles is None else tuple(model.muscle(m) for m in muscles)
    fk = kinematics if kinematics is not None else body_kinematics(skel, q)
    n, nc, nm = q.shape[0], skel.n_coordinates, len(sel)
    plain = [k for k, m in enumerate(sel) if not m.wraps]
    wrapped = [k for k, m in enumerate(sel) if m.wraps]
    plain_length = np.zeros((n, len(plain)))
    plain_dldq = np.zeros((n, len(plain), nc))
    if plain:
        table = _path_table(skel, [sel[k] for k in plain])
        for t0 in range(0, n, _CHUNK_FRAMES):
            frames = slice(t0, min(t0 + _CHUNK_FRAMES, n))
            _path_chunk(table, fk, q, frames, len(plain), plain_length[frames], plain_dldq[frames])
    if wrapped:
        length = np.zeros((n, nm))
        dldq = np.zeros((n, nm, nc))
        length[:, plain] = plain_length
        dldq[:, plain] = plain_dldq
    else:
        length, dldq = plain_length, plain_dldq
    states = {}
    if wrapped:
        found = _wrapped_geometry(skel, sel, wrapped, fk, q, length, dldq)
        states = dict(zip(wrapped, found, strict=True))
    velocity = None
    if qd is not None:
        velocity = np.einsum("nmc,nc->nm", dldq, np.atleast_2d(qd))
    partial = -dldq
    arm = manifold_moment_arms(model, q, partial) if model.couplers else partial
    switches = find_switches(sel, states, q, length, partial)
    by_name = {sel[k].name: st for k, st in states.items()}
    return PathGeometry(length, arm, velocity, partial, switches, by_name)


def _wrapped_geometry(skel, sel, wrapped, fk, q, length, dldq) -> list[WrapStates]:
    """Fill the wrapped muscles' (indices `wrapped` of `sel`) columns of
    `length` (n, nm) [m] and `dldq` (n, nm, nc), all muscles at once, chunk
    by chunk; returns their wrap states over all frames."""
    n = q.shape[0]
    setup = []
    for k in wrapped:
        muscle = sel[k]
        setup.append((k, muscle, _path_table(skel, (muscle,)), _moving_coordinates(skel, muscle)))
    parts = [[] for _ in wrapped]
    for t0 in range(0, n, _WRAP_CHUNK_FRAMES):
        frames = slice(t0, min(t0 + _WRAP_CHUNK_FRAMES, n))
        qf = q[frames]
        jobs = []
        for _, muscle, table, coords in setup:
            local, dlocal, moving_slot = _local_locations(table, qf, derivatives=True)
            rot = fk.rotations[frames][:, table.body]
            x = np.einsum("tpij,tpj->tpi", rot, local) + fk.origins[frames][:, table.body]
            directions = None
            if coords.size:
                directions = _directions(
                    skel, muscle, fk, frames, x, rot, dlocal, moving_slot, coords
                )
            jobs.append(_job(skel, muscle, fk, frames, x, _active_points(table, qf), directions))
        results = wrap_muscles(jobs, source=skel.model.source)
        for part, (k, _, _, coords), w in zip(parts, setup, results, strict=True):
            length[frames, k] = w.length
            if coords.size:
                dldq[frames, k][:, coords] = w.derivative
            part.append(w.states)
    return [_concatenate_states(p) for p in parts]


def _moving_coordinates(skel, muscle) -> np.ndarray:
    """The coordinates that change the muscle's path: those whose joint moves
    some but not all of the bodies of its points and wrap objects (the others
    move the path rigidly), and those its moving points' locations take."""
    model = skel.model
    used = {p.body for p in muscle.path} | {
        model.wrap_object(w.wrap_object).body for w in muscle.wraps
    }
    parent = {j.child: j.parent for j in model.joints}
    joint_of = {j.name: j.child for j in model.joints}

    def ancestors(body):
        out = {body}
        while body in parent:
            body = parent[body]
            out.add(body)
        return out

    # A coordinate's joint moves the bodies below its child body.
    moved_by = {}
    for c in model.coordinates:
        child = joint_of[c.joint]
        moved_by[c.name] = {b for b in used if child in ancestors(b)}
    out = [
        k
        for k, c in enumerate(model.coordinates)
        if 0 < len(moved_by[c.name]) < len(used)
        or any(isinstance(p, MovingPathPoint) and c.name in p.coordinates for p in muscle.path)
    ]
    return np.array(out, dtype=int)


def _directions(skel, muscle, fk, frames, x, rot, dlocal, moving_slot, coords) -> Directions:
    """How the muscle's points and wrap frames move per unit of each of
    `coords`, from the body Jacobians (and the moving points' location
    functions)."""
    table_bodies = np.array([list(skel.body_frames).index(p.body) for p in muscle.path])
    jac = fk.jacobians[frames][:, :, :, coords]  # (n, nb, 6, D)
    jv, jw = jac[:, :, :3], jac[:, :, 3:]
    org = fk.origins[frames]
    arm = x - org[:, table_bodies]  # (n, N, 3)
    dx = np.moveaxis(jv[:, table_bodies], 3, 1) + np.cross(
        np.moveaxis(jw[:, table_bodies], 3, 1), arm[:, None]
    )
    for j in np.flatnonzero(moving_slot >= 0):
        dx[:, :, j] += np.einsum("tij,tjd->tdi", rot[:, j], dlocal[:, moving_slot[j]][..., coords])
    wb, wrot, worg = _wrap_frames(skel, muscle, fk, frames)
    w_jv = np.moveaxis(jv[:, wb], 3, 1)  # (n, D, K, 3)
    w_jw = np.moveaxis(jw[:, wb], 3, 1)
    drot = np.cross(w_jw[..., None, :], np.swapaxes(wrot, -1, -2)[:, None]).swapaxes(-1, -2)
    dorg = w_jv + np.cross(w_jw, (worg - org[:, wb])[:, None])
    return Directions(dx, drot, dorg)


def _wrap_frames(skel, muscle, fk, frames):
    """Body index of each PathWrap's wrap object, and its frame in ground
    ((n, K, 3, 3), (n, K, 3) [m]) at `frames`."""
    model = skel.model
    names = list(skel.body_frames)
    objects = [model.wrap_object(w.wrap_object) for w in muscle.wraps]
    b = np.array([names.index(o.body) for o in objects], dtype=int)
    rot_b = fk.rotations[frames][:, b]
    org_b = fk.origins[frames][:, b]
    frame_rot = np.array([o.frame.rotation for o in objects])
    frame_t = np.array([o.frame.translation for o in objects])
    rot = np.einsum("tkij,kjl->tkil", rot_b, frame_rot)
    org = np.einsum("tkij,kj->tki", rot_b, frame_t) + org_b
    return b, rot, org


def _job(skel, muscle, fk, frames, x, active, directions) -> WrapJob:
    objects = [skel.model.wrap_object(w.wrap_object) for w in muscle.wraps]
    _, rot, org = _wrap_frames(skel, muscle, fk, frames)
    return WrapJob(muscle, objects, x, active, rot, org, directions)


def _concatenate_states(parts: list[WrapStates]) -> WrapStates:
    return WrapStates(
        np.concatenate([p.wraps for p in parts]),
        np.concatenate([p.segment for p in parts]),
        np.concatenate([p.turn for p in parts]),
    )


def _path_chunk(
    table: _PathTable,
    fk: FrameKinematics,
    q_all: np.ndarray,
    frames: slice,
    nm: int,
    length: np.ndarray,
    dldq: np.ndarray,
) -> None:
    """Fill `length` (n, nm) [m] and `dldq` (n, nm, nc) for the `frames` of
    `q_all`, all frames at once (they are views of the caller's arrays, zero
    on entry)."""
    q = q_all[frames]
    n, nc = q.shape
    nb = fk.rotations.shape[1]
    local, dlocal, moving_slot = _local_locations(table, q, derivatives=True)
    rot = fk.rotations[frames][:, table.body]  # (n, P, 3, 3)
    org = fk.origins[frames][:, table.body]  # (n, P, 3)
    x = np.einsum("tpij,tpj->tpi", rot, local) + org  # in ground [m]
    arm = x - org  # from the body origin [m]
    jac = fk.jacobians[frames].reshape(n, nb * 6, nc)  # per body: linear, angular rows
    # Points taking part, per frame; frames with the same pattern share segments.
    active = _active_points(table, q)
    patterns, group = np.unique(active, axis=0, return_inverse=True)
    group = np.reshape(group, -1)
    for g, pattern in enumerate(patterns):
        pts = np.flatnonzero(pattern)  # active points, muscle after muscle
        keep = np.flatnonzero(table.muscle[pts[:-1]] == table.muscle[pts[1:]])
        pa, pb = pts[keep], pts[keep + 1]  # segment ends
        if pa.size == 0:
            continue
        fr = np.flatnonzero(group == g)
        ft = fr[:, None]
        d = x[ft, pb] - x[ft, pa]  # (nf, S, 3)
        seg = np.linalg.norm(d, axis=-1)
        e = d / np.where(seg > 0, seg, 1.0)[..., None]
        seg_muscle = table.muscle[pa]  # non-decreasing
        first = np.flatnonzero(np.r_[True, seg_muscle[1:] != seg_muscle[:-1]])
        length[ft, seg_muscle[first]] = np.add.reduceat(seg, first, axis=1)
        # dl/dq sums +-e . dx/dq over the segment ends. For a point on a body
        # whose Jacobian at its origin is (J_v, J_w), e . (J_v + J_w x arm) =
        # [e, arm x e] . [J_v; J_w]: one unit wrench per end, summed per
        # (muscle, body), times the body Jacobians.
        ends = np.r_[pb, pa]
        end_muscle = np.r_[seg_muscle, seg_muscle]
        pull = np.concatenate([e, -e], axis=1)  # (nf, 2S, 3)
        wrench = np.concatenate([pull, np.cross(arm[ft, ends], pull)], axis=2)
        key = end_muscle * nb + table.body[ends]
        order = np.argsort(key, kind="stable")
        starts = np.flatnonzero(np.r_[True, np.diff(key[order]) != 0])
        w = np.zeros((fr.size, nm * nb, 6))
        w[:, key[order][starts]] = np.add.reduceat(wrench[:, order], starts, axis=1)
        dldq[fr] = np.matmul(w.reshape(fr.size, nm, nb * 6), jac[fr])
        # A moving point adds e . R dlocal/dq.
        mov = np.flatnonzero(moving_slot[ends] >= 0)
        if mov.size:
            rte = np.einsum("tmji,tmj->tmi", rot[ft, ends[mov]], pull[:, mov])
            extra = np.einsum("tmi,tmic->tmc", rte, dlocal[ft, moving_slot[ends[mov]]])
            np.add.at(dldq, (ft, end_muscle[mov][None, :]), extra)
