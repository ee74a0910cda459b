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

from .skeleton import Skeleton

__all__ = ["AppliedLoad", "inverse_dynamics"]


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
