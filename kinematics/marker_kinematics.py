"""Model markers in ground and their derivatives, from Pinocchio.

One Pinocchio pass per pose (``computeJointJacobians``, which includes the
forward kinematics, and ``updateFramePlacements``) gives the placements of
the bodies holding markers and every joint's motion in ground (Pinocchio's
``data.J``: the spatial velocity, at the ground origin, per unit joint
velocity). The markers' Jacobians follow without further calls: a joint's
motion (v, w) moves a point p of a body it carries with ``v + w x p``
(:meth:`MarkerKinematics.marker_jacobian`, vectorised over the markers with
NumPy), and the second derivatives from ``d(dp/dq_j)/dq_i = w_i x dp/dq_j``
(:meth:`MarkerKinematics.second_order`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from mrsolve.models.model import Model

from .skeleton import Skeleton

__all__ = ["MarkerKinematics"]

# The entries of -[p]x in a marker's (3, 6) block [I | -[p]x] (row, column),
# the component of p each holds and its sign: w x p = -[p]x w.
_CROSS_ROW = np.array([0, 0, 1, 1, 2, 2])
_CROSS_COL = np.array([4, 5, 3, 5, 3, 4])
_CROSS_OF = np.array([2, 1, 2, 0, 1, 0])
_CROSS_SIGN = np.array([1.0, -1.0, -1.0, 1.0, 1.0, -1.0])


@dataclass(frozen=True, eq=False)
class MarkerKinematics:
    """Model markers in ground, and their first and second derivatives.

    Attributes:
        skeleton: The skeleton.
        data: Pinocchio work space.
        frames: Pinocchio frame ids of the bodies holding markers.
        slot: (m,) each marker's entry in ``frames``.
        location: (m, 4) markers in their bodies, homogeneous [m].
        support: (nb, nv) 1 where a Pinocchio joint moves the body, else 0.
        members: (nb, m) 1 where the marker is on the body, else 0.
        ancestor: (nv, nv) 1 where joint i is joint j or one it hangs from.
        pick: (m, 3) where each marker's coordinates are in the flattened
            (3 nb, m) product of the bodies' placements and the markers.
        cross_at, cross_of, cross_sign: where -[p_m]x goes in the flattened
            (3 m, 6 nb) map from the bodies' motions to the markers', which
            coordinate of p it holds and its sign.
        spread: (3 m, 6 nb) that map with its identity blocks, 0 elsewhere.
    """

    skeleton: Skeleton
    data: pin.Data
    frames: tuple[int, ...]
    slot: np.ndarray
    location: np.ndarray
    support: np.ndarray
    members: np.ndarray
    ancestor: np.ndarray
    pick: np.ndarray
    cross_at: np.ndarray
    cross_of: np.ndarray
    cross_sign: np.ndarray
    spread: np.ndarray

    @staticmethod
    def build(skel: Skeleton, model: Model, names: tuple[str, ...]) -> MarkerKinematics:
        """For the model markers `names`, in that order."""
        pm = skel.pin_model
        by_name = {m.name: m for m in model.markers}
        bodies = list(dict.fromkeys(by_name[n].body for n in names))
        frames = tuple(skel.body_frames[b] for b in bodies)
        support = np.zeros((len(bodies), pm.nv))
        for i, f in enumerate(frames):
            for j in pm.supports[pm.frames[f].parentJoint]:
                if j > 0:  # 0 is the universe
                    support[i, pm.idx_vs[j]] = 1.0
        ancestor = np.zeros((pm.nv, pm.nv))
        for j in range(1, pm.njoints):
            for i in pm.supports[j]:
                if i > 0:
                    ancestor[pm.idx_vs[i], pm.idx_vs[j]] = 1.0
        location = np.ones((len(names), 4))
        location[:, :3] = [by_name[n].location for n in names]
        slot = np.array([bodies.index(by_name[n].body) for n in names], dtype=int)
        members = (slot[None, :] == np.arange(len(bodies))[:, None]).astype(float)
        m, nb = len(names), len(bodies)
        marker = np.arange(m)
        pick = (3 * slot[:, None] + np.arange(3)) * m + marker[:, None]
        rows = 3 * marker[:, None] + _CROSS_ROW  # (m, 6)
        cols = 6 * slot[:, None] + _CROSS_COL
        spread = np.zeros((3 * m, 6 * nb))
        for k in range(3):
            spread[3 * marker + k, 6 * slot + k] = 1.0
        return MarkerKinematics(
            skel,
            pm.createData(),
            frames,
            slot,
            location,
            support,
            members,
            ancestor,
            pick,
            (rows * 6 * nb + cols).ravel(),
            (3 * marker[:, None] + _CROSS_OF).ravel(),
            np.tile(_CROSS_SIGN, m),
            spread,
        )

    @property
    def n_markers(self) -> int:
        return self.slot.size

    def one(self, qp: np.ndarray, jacobian: bool = True):
        """At Pinocchio joint values `qp` (nv,): the markers in ground p
        (m, 3) [m] and, with `jacobian`, every joint's motion in ground
        (6, nv), linear part (at the ground origin) first, else None."""
        pm, data = self.skeleton.pin_model, self.data
        if jacobian:
            pin.computeJointJacobians(pm, data, qp)  # includes forward kinematics
        else:
            pin.forwardKinematics(pm, data, qp)
        pin.updateFramePlacements(pm, data)
        oMf = data.oMf
        pose = np.array([oMf[f].homogeneous[:3] for f in self.frames])  # (nb, 3, 4)
        p = (pose.reshape(-1, 4) @ self.location.T).ravel()[self.pick]
        return p, (np.array(data.J) if jacobian else None)

    def many(self, qp: np.ndarray, jacobian: bool = True):
        """:meth:`one` at n poses `qp` (n, nv): p (n, m, 3) [m] and the
        joint motions (n, 6, nv) or None."""
        n = qp.shape[0]
        p = np.empty((n, self.n_markers, 3))
        motion = np.empty((n, 6, qp.shape[1])) if jacobian else None
        for k in range(n):
            pk, mk = self.one(qp[k], jacobian)
            p[k] = pk
            if jacobian:
                motion[k] = mk
        return p, motion

    def marker_jacobian(self, p: np.ndarray, motion: np.ndarray, dqp: np.ndarray) -> np.ndarray:
        """dp/dx (3 m, nx), rows marker-major, at one pose: markers `p`
        (m, 3) [m], joint motions `motion` (6, nv), ``dqp = dq_pin/dx``
        (nv, nx).

        The joints carrying body b move its marker m with
        ``V_b + W_b x p_m = [I | -[p_m]x] (V_b, W_b)``, where (V_b, W_b)
        (6, nx) sums their motions chained to x."""
        body = (self.support[:, None, :] * motion).reshape(-1, motion.shape[1]) @ dqp
        spread = self.spread.copy()
        spread.flat[self.cross_at] = p.ravel()[self.cross_of] * self.cross_sign
        return spread @ body

    def jacobian(self, p: np.ndarray, motion: np.ndarray, dqp: np.ndarray) -> np.ndarray:
        """dp/dx (n, m, 3, nx) at n poses: markers `p` (n, m, 3), joint
        motions `motion` (n, 6, nv), ``dqp = dq_pin/dx`` (n, nv, nx).

        A joint's motion (v, w) at the ground origin moves a point p of a
        body it carries with v + w x p; summed over the body's joints and
        chained to x, (V, W) = (support * motion) @ dqp per body."""
        n, nb = p.shape[0], self.support.shape[0]
        body = (self.support[None, :, None, :] * motion[:, None]).reshape(n, nb * 6, -1)
        body = (body @ dqp).reshape(n, nb, 6, -1)[:, self.slot]
        dp, w = body[:, :, :3], body[:, :, 3:]
        px, py, pz = p[..., 0, None], p[..., 1, None], p[..., 2, None]
        dp[:, :, 0] += w[:, :, 1] * pz - w[:, :, 2] * py
        dp[:, :, 1] += w[:, :, 2] * px - w[:, :, 0] * pz
        dp[:, :, 2] += w[:, :, 0] * py - w[:, :, 1] * px
        return dp

    def second_order(
        self, p: np.ndarray, motion: np.ndarray, e: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """For weights `e` (n, m, 3) [m] at n poses (markers `p`, joint
        motions `motion` as for :meth:`jacobian`): the gradient
        sum_m e_m . dp_m/dq_pin (n, nv) and the Hessian
        sum_m e_m . d^2 p_m / dq_pin^2 (n, nv, nv).

        With c_j(p) = v_j + w_j x p the motion of p due to joint j: for
        joints i, j that both move p, i being j or hanging above it,
        d c_j / d q_i = w_i x c_j (joint i turns joint j's screw and p with
        it), so the Hessian's (i, j) entry is w_i . D_j with
        D_j = sum_m c_j(p_m) x e_m = v_j x E_j + G_j w_j - s_j w_j, where,
        over the markers joint j moves, E_j = sum e_m, G_j = sum p_m e_m^T,
        s_j = sum p_m . e_m ((w x p) x e = p (w . e) - w (p . e)); the
        gradient is v_j . E_j + w_j . sum (p_m x e_m)."""
        n, m = p.shape[:2]
        spread = self.support.T @ self.members  # (nv, m): joint j moves marker m
        e_j = spread @ e
        k_j = spread @ np.cross(p, e)
        g_j = (spread @ (p[..., :, None] * e[..., None, :]).reshape(n, m, 9)).reshape(n, -1, 3, 3)
        s_j = spread @ np.einsum("tmk,tmk->tm", p, e)[..., None]
        v, w = motion[:, :3].transpose(0, 2, 1), motion[:, 3:].transpose(0, 2, 1)
        gradient = np.einsum("tjk,tjk->tj", v, e_j) + np.einsum("tjk,tjk->tj", w, k_j)
        d = np.cross(v, e_j) + (g_j @ w[..., None])[..., 0] - s_j * w
        upper = (w @ d.transpose(0, 2, 1)) * self.ancestor
        diagonal = np.diagonal(upper, axis1=1, axis2=2)[:, :, None] * np.eye(upper.shape[1])
        return gradient, upper + upper.transpose(0, 2, 1) - diagonal
