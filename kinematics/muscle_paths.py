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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from mrsolve.models.model import ConditionalPathPoint, MovingPathPoint

from .skeleton import Skeleton

__all__ = [
    "CONDITIONAL_TOLERANCE",
    "PathGeometry",
    "FrameKinematics",
    "body_kinematics",
    "path_geometry",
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
            translational coordinates).
        velocity: (n, n_muscles) lengthening velocity v_MT [m/s], or None.
    """

    length: np.ndarray
    moment_arm: np.ndarray
    velocity: np.ndarray | None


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
        np.array(mi), np.array(bi), np.array(loc, dtype=float).reshape(-1, 3), cond, mov
    )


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
    table = _path_table(skel, sel)
    fk = kinematics if kinematics is not None else body_kinematics(skel, q)
    n, nc, nm = q.shape[0], skel.n_coordinates, len(sel)
    npts = table.muscle.size
    length = np.zeros((n, nm))
    dldq = np.zeros((n, nm, nc))
    for t in range(n):
        local = table.location.copy()
        dlocal = np.zeros((npts, 3, nc))  # d(location in body)/dq, moving points
        for idx, p, ci in table.moving:
            for ax in range(3):
                if ci[ax] is None:
                    local[idx, ax] = p.functions[ax].value(0.0)
                    continue
                x = q[t, ci[ax]]
                local[idx, ax] = p.functions[ax].value(x)
                dlocal[idx, ax, ci[ax]] = p.functions[ax].derivative(x, 1)
        active = np.ones(npts, dtype=bool)
        for idx, c, lo, hi in table.conditional:
            active[idx] = lo - CONDITIONAL_TOLERANCE <= q[t, c] <= hi + CONDITIONAL_TOLERANCE
        r = fk.rotations[t, table.body]  # (P, 3, 3)
        o = fk.origins[t, table.body]  # (P, 3)
        x = np.einsum("pij,pj->pi", r, local) + o
        jb = fk.jacobians[t, table.body]  # (P, 6, nc)
        arm = x - o
        # dx/dq = J_v + w x (x - o) = J_v - [x - o]_x J_w, plus R dlocal/dq.
        jx = jb[:, :3] + np.cross(jb[:, 3:].transpose(0, 2, 1), arm[:, None, :]).transpose(0, 2, 1)
        jx += np.einsum("pij,pjc->pic", r, dlocal)
        ids = np.flatnonzero(active)
        a, b = ids[:-1], ids[1:]
        keep = table.muscle[a] == table.muscle[b]
        a, b = a[keep], b[keep]
        d = x[b] - x[a]
        seg = np.linalg.norm(d, axis=1)
        e = d / np.where(seg > 0, seg, 1.0)[:, None]
        dseg = np.einsum("si,sic->sc", e, jx[b] - jx[a])
        np.add.at(length[t], table.muscle[a], seg)
        np.add.at(dldq[t], table.muscle[a], dseg)
    velocity = None
    if qd is not None:
        velocity = np.einsum("nmc,nc->nm", dldq, np.atleast_2d(qd))
    return PathGeometry(length, -dldq, velocity)
