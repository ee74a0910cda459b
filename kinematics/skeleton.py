"""A model's skeleton in Pinocchio, and the map from model coordinates to
Pinocchio joint configurations.

The converted URDF has one Pinocchio joint per non-constant OpenSim
transform axis; each joint value is a function of one model coordinate,
``q_pin[k] = f_k(q[c_k])``. Its derivatives give the coupling Jacobian
``C = dq_pin/dq`` (n_pin x n_coord, one non-zero per row), so that
``v_pin = C qdot`` and ``a_pin = C qddot + f_k''(q) qdot_c^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from mrsolve.models.chain import UrdfJoint, urdf_joints
from mrsolve.models.model import Model
from mrsolve.models.urdf import urdf_xml

__all__ = ["Skeleton", "Configuration"]


@dataclass(frozen=True, eq=False)
class Configuration:
    """Pinocchio joint trajectories for a sequence of model poses.

    Attributes:
        q: (n, nq) joint positions [rad or m].
        v: (n, nv) joint velocities, or None.
        a: (n, nv) joint accelerations, or None.
        coupling: (n, nv, n_coord) coupling Jacobians dq_pin/dq.
    """

    q: np.ndarray
    v: np.ndarray | None
    a: np.ndarray | None
    coupling: np.ndarray


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Pinocchio model of a :class:`~mrsolve.models.model.Model`.

    Attributes:
        model: The model description.
        pin_model: The Pinocchio model built from the converted URDF.
        joints: The moving URDF joints, in Pinocchio order.
        q_index: (n_joints,) index of each joint in Pinocchio's q (= v index).
        coordinate_index: (n_joints,) index of the model coordinate driving it.
        body_frames: Body name -> Pinocchio frame id.
    """

    model: Model
    pin_model: pin.Model
    joints: tuple[UrdfJoint, ...]
    q_index: np.ndarray
    coordinate_index: np.ndarray
    body_frames: dict[str, int]

    @staticmethod
    def from_model(model: Model) -> Skeleton:
        """Build the Pinocchio model from the model's URDF (no meshes needed)."""
        pm = pin.buildModelFromXML(urdf_xml(model))
        pm.gravity = pin.Motion(np.asarray(model.gravity, dtype=float), np.zeros(3))
        moving = [j for j in urdf_joints(model) if j.type != "fixed"]
        names = model.coordinate_names
        q_index = np.array([pm.idx_qs[pm.getJointId(j.name)] for j in moving], dtype=int)
        if pm.nq != pm.nv or pm.nq != len(moving):
            raise RuntimeError("converted URDF must have one-dof joints only")
        coord_index = np.array([names.index(j.coordinate) for j in moving], dtype=int)
        # Links only: a URDF joint may share its name with a link.
        frames = {b.name: pm.getFrameId(b.name, pin.FrameType.BODY) for b in model.bodies}
        return Skeleton(model, pm, tuple(moving), q_index, coord_index, frames)

    @property
    def n_coordinates(self) -> int:
        return len(self.model.coordinates)

    def configuration(
        self, q: np.ndarray, qd: np.ndarray | None = None, qdd: np.ndarray | None = None
    ) -> Configuration:
        """Joint positions, velocities, accelerations and coupling Jacobians.

        Args:
            q: (n, n_coord) model coordinates [rad or m].
            qd: (n, n_coord) their time derivatives, optional.
            qdd: (n, n_coord) second derivatives, optional (needs qd).
        """
        q = np.atleast_2d(q)
        n = q.shape[0]
        nv = self.pin_model.nv
        qp = np.zeros((n, nv))
        d1 = np.zeros((n, nv))
        d2 = np.zeros((n, nv))
        for k, j in enumerate(self.joints):
            x = q[:, self.coordinate_index[k]]
            i = self.q_index[k]
            qp[:, i] = j.function.value(x)
            d1[:, i] = j.function.derivative(x, 1)
            if qdd is not None:
                d2[:, i] = j.function.derivative(x, 2)
        coupling = np.zeros((n, nv, self.n_coordinates))
        coupling[:, self.q_index, self.coordinate_index] = d1[:, self.q_index]
        v = a = None
        if qd is not None:
            qd = np.atleast_2d(qd)
            v = np.einsum("nij,nj->ni", coupling, qd)
            if qdd is not None:
                qdd = np.atleast_2d(qdd)
                a = np.einsum("nij,nj->ni", coupling, qdd)
                c = self.coordinate_index
                a[:, self.q_index] += d2[:, self.q_index] * qd[:, c] ** 2
        return Configuration(qp, v, a, coupling)
