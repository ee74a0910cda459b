"""Inverse dynamics: the generalized forces of the model coordinates that,
with gravity and the external loads, produce a given motion.

Pinocchio's recursive Newton-Euler algorithm gives the joint torques
``tau_pin`` of the converted URDF; the coordinate forces are their projection
through the coupling Jacobian, ``tau = C^T tau_pin`` (virtual work), so a
knee whose tibia translates as a function of the knee angle gets one knee
moment, as in OpenSim.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from mrsolve.models.exceptions import DataFileError

from .external_loads import ExternalLoads, evaluate_loads
from .muscle_paths import body_kinematics
from .skeleton import Skeleton

__all__ = ["AppliedLoad", "applied_loads", "inverse_dynamics"]


@dataclass(frozen=True, eq=False)
class AppliedLoad:
    """An external load on one body, sampled at the motion's times.

    Attributes:
        body: Name of the body it acts on.
        force: (n, 3) force in ground axes [N].
        point: (n, 3) point of application in ground [m].
        torque: (n, 3) free torque in ground axes [N m].
    """

    body: str
    force: np.ndarray
    point: np.ndarray
    torque: np.ndarray


def inverse_dynamics(
    skel: Skeleton,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    loads: tuple[AppliedLoad, ...] = (),
) -> np.ndarray:
    """Generalized forces (n, n_coord) [N m for rotational, N for translational
    coordinates] at poses q [rad or m], velocities qd and accelerations qdd
    (each (n, n_coord)), with the external `loads`."""
    conf = skel.configuration(q, qd, qdd)
    pm = skel.pin_model
    data = pm.createData()
    n = conf.q.shape[0]
    parents = {ld.body: pm.frames[skel.body_frames[ld.body]].parentJoint for ld in loads}
    tau = np.zeros((n, skel.n_coordinates))
    for t in range(n):
        fext = pin.StdVec_Force()
        for _ in range(pm.njoints):
            fext.append(pin.Force.Zero())
        if loads:
            pin.forwardKinematics(pm, data, conf.q[t])
            for ld in loads:
                jid = parents[ld.body]
                omi = data.oMi[jid]
                f = ld.force[t]
                moment = ld.torque[t] + np.cross(ld.point[t] - omi.translation, f)
                rt = omi.rotation.T
                fext[jid] = fext[jid] + pin.Force(rt @ f, rt @ moment)
        tau_pin = pin.rnea(pm, data, conf.q[t], conf.v[t], conf.a[t], fext)
        tau[t] = conf.coupling[t].T @ tau_pin
    return tau


def applied_loads(
    skel: Skeleton,
    loads: ExternalLoads,
    times: np.ndarray,
    q: np.ndarray,
) -> tuple[AppliedLoad, ...]:
    """The enabled forces of an ExternalLoads file at `times` [s], in ground.

    Forces, torques and points expressed in a body frame are rotated (and
    moved) into ground with the body poses at `q` (n, n_coord); a force with
    no point identifier acts at the origin of its body.

    Raises:
        DataFileError: A force names a body the model lacks.
    """
    model = skel.model
    names = model.body_names
    for f in loads.forces:
        for body in (f.applied_to_body_name, f.force_expressed_in_body, f.point_expressed_in_body):
            b = body.rstrip("/").rsplit("/", 1)[-1]
            if f.enabled and b and b not in names:
                raise DataFileError(
                    loads.path,
                    f"ExternalForce {f.name!r} names body {b!r}, which model {model.name!r} "
                    f"lacks (its bodies: {', '.join(names)})",
                )
    sampled = evaluate_loads(loads, times)
    fk = None
    out = []
    for f in loads.forces:
        if not f.enabled:
            continue
        force, point, torque = sampled[f.name]
        fin = f.force_expressed_in_body.rstrip("/").rsplit("/", 1)[-1] or "ground"
        pin_ = f.point_expressed_in_body.rstrip("/").rsplit("/", 1)[-1] or "ground"
        body = f.applied_to_body_name
        if not f.specifies_point:
            pin_ = body
        if fk is None and (fin != "ground" or pin_ != "ground"):
            fk = body_kinematics(skel, q, jacobians=False)
        if fin != "ground":
            r = fk.rotations[:, names.index(fin)]
            force = np.einsum("nij,nj->ni", r, force)
            torque = np.einsum("nij,nj->ni", r, torque)
        if pin_ != "ground":
            k = names.index(pin_)
            point = np.einsum("nij,nj->ni", fk.rotations[:, k], point) + fk.origins[:, k]
        out.append(AppliedLoad(body, force, point, torque))
    return tuple(out)
