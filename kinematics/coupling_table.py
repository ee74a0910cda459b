"""The coupling of model coordinates to Pinocchio joints at one pose, fast.

:meth:`Skeleton.configuration <mrsolve.kinematics.skeleton.Skeleton.configuration>`
evaluates every joint function exactly; for one pose that costs about 50 us
per non-linear function (NumPy's per-call overhead), which an iterative
solver evaluating one pose hundreds of times per trial pays in full. This
table evaluates all of them in a few vectorized operations:

- ``LinearFunction`` axes (pins, sliders, most CustomJoint axes) exactly,
  ``q_pin = slope * q + intercept``;
- every other function by cubic Hermite interpolation of its exact values
  and slopes on a uniform grid of step ``h`` (1e-3 by default) over the
  coordinate's range, limited to its default value +- :data:`TABLE_HALF_SPAN`
  (unclamped coordinates have ranges of +-1e5). Within a grid cell this is
  exact for a cubic (a SimmSpline piece, a linear function); otherwise the
  error is below ``h^4 max|f''''| / 384`` in value and ``h^3 max|f''''| / 24``
  in slope, except in the cells holding a knot of a spline, where it is of
  order ``h^3`` times the jump of f''' (on the Rajagopal knees: values to
  4e-12, slopes to 3e-6, second derivatives to ~1). A value outside the
  table is evaluated exactly.

So it is an approximation, for the iterations of a solver whose results are
then checked (and finished) with the exact
:meth:`~mrsolve.kinematics.skeleton.Skeleton.configuration`, as
:mod:`mrsolve.kinematics.inverse_kinematics` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from mrsolve.models.functions import Function, LinearFunction

from .skeleton import Skeleton

__all__ = ["CouplingTable", "TABLE_STEP", "TABLE_HALF_SPAN"]

#: Grid step of the tables [rad or m].
TABLE_STEP = 1e-3
#: Half width of a table around the coordinate's default value, where its
#: range is wider: 2 pi [rad] (any angle) or 2 [m] (any joint translation).
TABLE_HALF_SPAN = {"translational": 2.0, "rotational": 2 * math.pi, "coupled": 2 * math.pi}


@dataclass(frozen=True, eq=False)
class CouplingTable:
    """Joint values and their derivatives at one pose, from tables.

    Attributes:
        nv: Number of Pinocchio joints (= Pinocchio's nq and nv).
        linear: (pin index, coordinate index, slope, intercept) arrays of the
            joints whose function is linear.
        tabled: (pin index, coordinate index) of the others, in table order.
        functions: Their functions, for values outside the tables.
        start: (k,) first grid node of each table [rad or m].
        step: (k,) grid step of each table.
        size: (k,) number of nodes of each table.
        offset: (k,) where each table's cells start in ``cubics``.
        cubics: (cells, 4) per grid cell, the Hermite cubic
            ``c0 + c1 t + c2 t^2 + c3 t^3`` in the cell's local ``t`` in
            [0, 1], tables one after the other.
    """

    nv: int
    linear: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
    tabled: tuple[np.ndarray, np.ndarray]
    functions: tuple[Function, ...]
    start: np.ndarray
    step: np.ndarray
    size: np.ndarray
    offset: np.ndarray
    cubics: np.ndarray

    @staticmethod
    def from_skeleton(skel: Skeleton, step: float = TABLE_STEP) -> CouplingTable:
        """Tables for every non-linear joint function of `skel` (step [rad or m])."""
        lin, tab = [], []
        for k, j in enumerate(skel.joints):
            (lin if isinstance(j.function, LinearFunction) else tab).append(k)
        qi, ci = skel.q_index, skel.coordinate_index
        starts, steps, sizes, cubics = [], [], [], []
        for k in tab:
            c = skel.model.coordinates[ci[k]]
            half = TABLE_HALF_SPAN[c.motion_type]
            lo = max(c.range[0], c.default_value - half)
            hi = min(c.range[1], c.default_value + half)
            if not hi > lo:  # a default outside (or a point) range
                lo, hi = c.default_value - half, c.default_value + half
            n = max(int(math.ceil((hi - lo) / step)), 1) + 1
            grid = np.linspace(lo, hi, n)
            h = grid[1] - grid[0]
            f = skel.joints[k].function
            y = np.asarray(f.value(grid), dtype=float)
            m = np.asarray(f.derivative(grid, 1), dtype=float) * h
            dy = y[1:] - y[:-1]
            cubics.append(
                np.column_stack(
                    [y[:-1], m[:-1], 3 * dy - 2 * m[:-1] - m[1:], m[:-1] + m[1:] - 2 * dy]
                )
            )
            starts.append(lo)
            steps.append(h)
            sizes.append(n)
        size = np.array(sizes, dtype=int)
        cells = size - 1
        return CouplingTable(
            nv=skel.pin_model.nv,
            linear=(
                qi[lin],
                ci[lin],
                np.array([skel.joints[k].function.slope for k in lin]),
                np.array([skel.joints[k].function.intercept for k in lin]),
            ),
            tabled=(qi[tab], ci[tab]),
            functions=tuple(skel.joints[k].function for k in tab),
            start=np.array(starts),
            step=np.array(steps),
            size=size,
            offset=np.concatenate([[0], np.cumsum(cells)[:-1]]).astype(int),
            cubics=np.concatenate(cubics) if cubics else np.zeros((0, 4)),
        )

    def evaluate(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint values ``q_pin`` (nv,) [rad or m], and each joint's first
        and second derivatives with respect to the coordinate driving it
        (nv,), at model coordinates `q` (n_coord,)."""
        qp = np.empty(self.nv)
        d1 = np.empty(self.nv)
        d2 = np.zeros(self.nv)
        li, lc, slope, intercept = self.linear
        qp[li] = slope * q[lc] + intercept
        d1[li] = slope
        ti, tc = self.tabled
        if ti.size == 0:
            return qp, d1, d2
        x = q[tc]
        h = self.step
        u = (x - self.start) / h
        cell = np.clip(np.floor(u).astype(int), 0, self.size - 2)
        t = u - cell
        c0, c1, c2, c3 = self.cubics[self.offset + cell].T
        qp[ti] = c0 + t * (c1 + t * (c2 + t * c3))
        d1[ti] = (c1 + t * (2 * c2 + 3 * t * c3)) / h
        d2[ti] = (2 * c2 + 6 * t * c3) / (h * h)
        outside = np.flatnonzero((u < 0) | (u > self.size - 1))
        for k in outside:
            f, xk = self.functions[k], float(x[k])
            qp[ti[k]], d1[ti[k]], d2[ti[k]] = f.value(xk), f.derivative(xk, 1), f.derivative(xk, 2)
        return qp, d1, d2
