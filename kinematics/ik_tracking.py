"""The tracking pass of marker inverse kinematics: one frame after the
other, each warm-started from the previous frame's solution (as OpenSim's
InverseKinematicsSolver tracks), by projected Gauss-Newton with
Levenberg-Marquardt damping on

    f(x) = sum_i w_i |p_i(q) - o_i|^2 / (2 sum_i w_i)
           + sum_c w_c (q_c - v_c)^2 / 2                        [m^2]

(see :mod:`mrsolve.kinematics.inverse_kinematics`), with the joint
functions from a :class:`~mrsolve.kinematics.coupling_table.CouplingTable`.

A frame costs one Pinocchio pass per iteration, and NumPy on arrays of one
pose: ``x -> q -> q_pin`` (:class:`PoseMap`), the markers and their
Jacobian (:class:`~mrsolve.kinematics.marker_kinematics.MarkerKinematics`),
then ``J^T W J`` and ``J^T W r`` (:class:`FrameTerms`). The pose a frame
ends at is where the next one starts, so its kinematics are kept: only the
measured markers change.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from mrsolve.models.functions import Function, LinearFunction
from scipy.linalg.lapack import dposv

from .coupling_table import CouplingTable
from .marker_kinematics import MarkerKinematics

__all__ = ["FrameTerms", "Pose", "PoseMap", "solve_frame"]

# Relative rounding error of f, within which a step counts as no worse, and
# the relative size below which a step no longer changes x (as the polish).
_ROUNDING = 1e-13
_STEP_ROUNDING = 4e-16
_MAX_DAMPING = 1e12
_MIN_DAMPING = 1e-6


class Pose(NamedTuple):
    """The kinematics of one pose x.

    Attributes:
        x: (nx,) the free coordinates [rad or m].
        q: (n_coord,) every model coordinate [rad or m].
        dq: (n_coord, nx) dq/dx.
        p: (3 m,) the model markers in ground, marker-major [m].
        dp: (3 m, nx) dp/dx [m per rad or m].
    """

    x: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    p: np.ndarray
    dp: np.ndarray


@dataclass(frozen=True, eq=False)
class PoseMap:
    """x -> :class:`Pose`, with the joint functions from a table.

    Attributes:
        free: (nx,) model indices of the coordinates in x.
        fixed: (n_coord,) locked coordinates' values, 0 elsewhere [rad or m].
        couplers: (dependent, independent, function, scale) per coupler,
            in the order they are applied.
        dq: (n_coord, nx) dq/dx where every coupler is linear, else the
            free coordinates' identity rows only.
        chain: (nv, nx) dq/dx of the coordinate driving each Pinocchio
            joint (``dq`` rows), when constant; else None.
        table: The joint functions.
        kin: The markers.
    """

    free: np.ndarray
    fixed: np.ndarray
    couplers: tuple[tuple[int, int, Function, float], ...]
    dq: np.ndarray
    chain: np.ndarray | None
    table: CouplingTable
    kin: MarkerKinematics

    @staticmethod
    def build(free, fixed, couplers, table: CouplingTable, kin: MarkerKinematics) -> PoseMap:
        """From the layout of x (free, fixed values, couplers)."""
        nx = free.size
        dq = np.zeros((fixed.size, nx))
        dq[free, np.arange(nx)] = 1.0
        linear = all(isinstance(f, LinearFunction) for _, _, f, _ in couplers)
        if linear:
            for dep, ind, f, scale in couplers:
                dq[dep] = scale * f.slope * dq[ind]
        chain = dq[table.coordinate] if linear else None
        return PoseMap(free, fixed, tuple(couplers), dq, chain, table, kin)

    def __call__(self, x: np.ndarray) -> Pose:
        q = self.fixed.copy()
        q[self.free] = x
        dq = self.dq
        for dep, ind, f, scale in self.couplers:
            v = q[ind]
            if isinstance(f, LinearFunction):
                q[dep] = scale * (v * f.slope + f.intercept)
            else:
                q[dep] = scale * float(f.value(v))
        if self.chain is None:
            dq = dq.copy()
            for dep, ind, f, scale in self.couplers:
                dq[dep] = scale * float(f.derivative(q[ind], 1)) * dq[ind]
            chain = dq[self.table.coordinate]
        else:
            chain = self.chain
        qp, d1, _ = self.table.evaluate(q, second=False)
        p, motion = self.kin.one(qp)
        return Pose(x, q, dq, p.ravel(), self.kin.marker_jacobian(p, motion, d1[:, None] * chain))


@dataclass(frozen=True, eq=False)
class FrameTerms:
    """f, its gradient and the Gauss-Newton Hessian at a pose, per frame.

    Attributes:
        observed: (n, 3 m) measured markers, marker-major [m]; 0 where
            missing.
        weight: (n, 3 m) w_i / sum w of each marker's coordinates (0 where
            missing).
        task_index: (k,) model indices of the coordinate tasks.
        task_scale: (k,) sqrt(w_c).
        task_target: (n, k) their targets [rad or m].
    """

    observed: np.ndarray
    weight: np.ndarray
    task_index: np.ndarray
    task_scale: np.ndarray
    task_target: np.ndarray

    def __call__(self, pose: Pose, t: int) -> tuple[float, np.ndarray, np.ndarray]:
        """(f [m^2], g = df/dx (nx,), A = J^T J (nx, nx)) of frame `t`."""
        w = self.weight[t]
        e = pose.p - self.observed[t]
        we = w * e
        dp = pose.dp
        f = 0.5 * float(e @ we)
        g = dp.T @ we
        a = dp.T @ (w[:, None] * dp)
        if self.task_index.size:
            ts = self.task_scale
            rc = ts * (pose.q[self.task_index] - self.task_target[t])
            jc = ts[:, None] * pose.dq[self.task_index]
            f += 0.5 * float(rc @ rc)
            g += jc.T @ rc
            a += jc.T @ jc
        return f, g, a


def solve_frame(
    pose_map: PoseMap,
    terms: FrameTerms,
    t: int,
    pose: Pose,
    lower: np.ndarray | None,
    upper: np.ndarray | None,
    tol: float,
    max_iterations: int,
) -> tuple[Pose, int]:
    """Projected Gauss-Newton with Levenberg-Marquardt damping on frame
    `t` from `pose` (within the bounds `lower`, `upper` (nx,), or None when
    nothing is bounded) until the projected gradient of f is at most `tol`
    [m^2 per rad or m]. Returns the last accepted pose and the iterations
    (trial poses evaluated)."""
    x = pose.x
    f, g, a = terms(pose, t)
    damping = 0.0
    iterations = 0
    n = x.size
    diagonal = slice(None, None, n + 1)
    for _ in range(max_iterations):
        held = None
        if lower is not None:
            # A variable on a bound that f's descent would push further out is held.
            held = ((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0))
            if held.any():
                g = np.where(held, 0.0, g)
            else:
                held = None
        if not np.abs(g).max(initial=0.0) > tol or damping >= _MAX_DAMPING:
            break
        # (A + damping D + floor) dx = -g, D = diag(A) floored at 1e-12 of its
        # largest entry (which also keeps A regular); held variables fixed.
        m = a.copy()
        d = a.diagonal()
        floor = 1e-12 * d.max() + 1e-300
        m.flat[diagonal] += damping * np.maximum(d, floor) + floor
        if held is not None:
            m[held, :] = 0.0
            m[:, held] = 0.0
            m.flat[diagonal] += held
        step = _solve_spd(m, -g)
        if np.abs(step).max() <= _STEP_ROUNDING * (1 + np.abs(x).max()):
            break  # below the rounding of x: solved as far as floating point goes
        trial = x + step
        if lower is not None:
            trial = np.minimum(np.maximum(trial, lower), upper)
        candidate = pose_map(trial)
        ft, gt, at = terms(candidate, t)
        iterations += 1
        if ft <= f * (1 + _ROUNDING):  # near the optimum f drops by less than its rounding
            pose, x, f, g, a = candidate, trial, ft, gt, at
            damping = damping / 10 if damping > _MIN_DAMPING else 0.0
        else:
            damping = max(damping * 10, _MIN_DAMPING)
    return pose, iterations


def _solve_spd(m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """m^-1 b for a symmetric positive definite `m` (Cholesky; LU where
    rounding leaves it indefinite)."""
    _, x, info = dposv(m, b)
    return x if info == 0 else np.linalg.solve(m, b)
