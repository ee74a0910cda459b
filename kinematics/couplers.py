"""Coordinate couplers (OpenSim's CoordinateCouplerConstraint):
``q_dependent = scale_factor * f(q_independent)``.

The independent coordinates of a model are all its coordinates but the
couplers' dependent ones. The coupler Jacobian ``C = dq/dq_independent``
(n_coord x n_independent: identity rows for the independent coordinates,
``scale_factor * f'(q_i)`` in a dependent coordinate's row) maps what acts on
every coordinate onto the independent ones: a muscle's moment arm about an
independent coordinate on the constraint manifold is ``r_partial @ C`` (the
moment arm OpenSim's computeMomentArm reports), and generalized forces of an
inverse dynamics that ignores the constraints (OpenSim's
InverseDynamicsTool) map as ``tau @ C``.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.model import Model

__all__ = [
    "coupler_jacobian",
    "dependent_values",
    "independent_coordinates",
    "manifold_moment_arms",
]


def independent_coordinates(model: Model) -> tuple[str, ...]:
    """The coordinates no coupler sets, in model order."""
    dependent = {k.dependent for k in model.couplers}
    return tuple(c for c in model.coordinate_names if c not in dependent)


def dependent_values(model: Model, q: np.ndarray, only: set[str] | None = None) -> np.ndarray:
    """`q` (n, n_coord) with every dependent coordinate (or those named in
    `only`) set from its independent one [rad or m] (a copy)."""
    q = np.array(q, dtype=float, ndmin=2)
    names = model.coordinate_names
    for k in model.couplers:
        if only is not None and k.dependent not in only:
            continue
        x = q[:, names.index(k.independent[0])]
        q[:, names.index(k.dependent)] = k.scale_factor * k.function.value(x)
    return q


def _slopes(model: Model, q: np.ndarray):
    """Per coupler: (dependent index, independent index, dq_dep/dq_indep (n,))."""
    names = model.coordinate_names
    out = []
    for k in model.couplers:
        i = names.index(k.independent[0])
        slope = k.scale_factor * np.asarray(k.function.derivative(q[:, i], 1), dtype=float)
        out.append((names.index(k.dependent), i, np.broadcast_to(slope, q.shape[:1])))
    return out


def coupler_jacobian(model: Model, q: np.ndarray) -> np.ndarray:
    """dq/dq_independent at poses `q` (n, n_coord): (n, n_coord,
    n_independent), columns in the order of :func:`independent_coordinates`."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    names = model.coordinate_names
    free = independent_coordinates(model)
    jac = np.zeros((q.shape[0], len(names), len(free)))
    for col, c in enumerate(free):
        jac[:, names.index(c), col] = 1.0
    for dep, ind, slope in _slopes(model, q):
        jac[:, dep, free.index(names[ind])] = slope
    return jac


def manifold_moment_arms(model: Model, q: np.ndarray, partial: np.ndarray) -> np.ndarray:
    """Moment arms as OpenSim's computeMomentArm reports them, from the
    partial ones (each coordinate moved alone).

    About an independent coordinate i: ``r_i + r_d * s f'(q_i)`` summed over
    the couplers it drives. About a dependent coordinate d: the same, per
    unit of d, i.e. divided by ``s f'(q_i)`` (MomentArmSolver lights up d's
    speed and projects it onto the constraint; where ``s f'`` is 0 that
    projection is 0/0, NaN).

    Args:
        model: The model (its couplers).
        q: (n, n_coord) poses [rad or m].
        partial: (n, n_muscles, n_coord) -dl/dq [m].

    Returns:
        (n, n_muscles, n_coord) [m].
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.array(partial, dtype=float)
    slopes = _slopes(model, q)
    for dep, ind, slope in slopes:
        out[:, :, ind] += partial[:, :, dep] * slope[:, None]
    for dep, ind, slope in slopes:
        with np.errstate(divide="ignore", invalid="ignore"):
            out[:, :, dep] = out[:, :, ind] / slope[:, None]
    return out
