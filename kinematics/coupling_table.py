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

    Every Pinocchio joint has a table, in Pinocchio order: a linear joint
    one cell, exact for any value (start 0, step 1, the cubic ``intercept +
    slope t``); a non-linear joint the cubic Hermite cells of its grid.

    Attributes:
        nv: Number of Pinocchio joints (= Pinocchio's nq and nv).
        coordinate: (nv,) index of the model coordinate driving each joint.
        start: (nv,) first grid node of each table [rad or m].
        step: (nv,) grid step of each table [rad or m].
        last: (nv,) index of each table's last cell (0: one cell).
        lower, upper: (nv,) where each table ends [rad or m] (+-inf for
            linear joints); a value outside is evaluated exactly.
        offset: (nv,) where each table's cells start in ``cubics``.
        cubics: (cells, 4) per grid cell, the cubic
            ``c0 + c1 t + c2 t^2 + c3 t^3`` in the cell's local ``t`` in
            [0, 1] (any t for a linear joint's cell), tables one after the
            other.
        joint_functions: (nv,) each joint's function, for values outside.
        tabled: (pin index, coordinate index) of the non-linear joints.
        functions: Their functions.
    """

    nv: int
    coordinate: np.ndarray
    start: np.ndarray
    step: np.ndarray
    last: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    offset: np.ndarray
    cubics: np.ndarray
    joint_functions: tuple[Function, ...]
    tabled: tuple[np.ndarray, np.ndarray]
    functions: tuple[Function, ...]

    @staticmethod
    def from_skeleton(skel: Skeleton, step: float = TABLE_STEP) -> CouplingTable:
        """Tables for every joint function of `skel` (step [rad or m])."""
        nv = skel.pin_model.nv
        by_pin = [0] * nv  # joint (skeleton order) of each Pinocchio index
        for k, i in enumerate(skel.q_index):
            by_pin[i] = k
        coordinate = np.asarray(skel.coordinate_index)[by_pin]
        starts, steps, lows, highs, cubics, functions = [], [], [], [], [], []
        for k in by_pin:
            f = skel.joints[k].function
            functions.append(f)
            if isinstance(f, LinearFunction):
                starts.append(0.0)
                steps.append(1.0)
                lows.append(-math.inf)
                highs.append(math.inf)
                cubics.append(np.array([[f.intercept, f.slope, 0.0, 0.0]]))
                continue
            c = skel.model.coordinates[skel.coordinate_index[k]]
            half = TABLE_HALF_SPAN[c.motion_type]
            lo = max(c.range[0], c.default_value - half)
            hi = min(c.range[1], c.default_value + half)
            if not hi > lo:  # a default outside (or a point) range
                lo, hi = c.default_value - half, c.default_value + half
            n = max(int(math.ceil((hi - lo) / step)), 1) + 1
            grid = np.linspace(lo, hi, n)
            h = grid[1] - grid[0]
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
            lows.append(lo)
            highs.append(grid[-1])
        cells = np.array([len(c) for c in cubics], dtype=int)
        tabled = np.array(
            [i for i in range(nv) if not isinstance(functions[i], LinearFunction)], dtype=int
        )
        return CouplingTable(
            nv=nv,
            coordinate=coordinate,
            start=np.array(starts),
            step=np.array(steps),
            last=cells - 1,
            lower=np.array(lows),
            upper=np.array(highs),
            offset=np.concatenate([[0], np.cumsum(cells)[:-1]]).astype(int),
            cubics=np.concatenate(cubics) if cubics else np.zeros((0, 4)),
            joint_functions=tuple(functions),
            tabled=(tabled, coordinate[tabled]),
            functions=tuple(functions[i] for i in tabled),
        )

    def evaluate(
        self, q: np.ndarray, second: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Joint values ``q_pin`` (nv,) [rad or m], and each joint's first
        and (with `second`, else None) second derivatives with respect to
        the coordinate driving it (nv,), at model coordinates `q`
        (n_coord,)."""
        x = q[self.coordinate]
        h = self.step
        u = (x - self.start) / h
        cell = np.floor(u).astype(np.intp)
        np.minimum(cell, self.last, out=cell)
        np.maximum(cell, 0, out=cell)
        t = u - cell
        c0, c1, c2, c3 = self.cubics[self.offset + cell].T
        qp = c0 + t * (c1 + t * (c2 + t * c3))
        d1 = (c1 + t * (2 * c2 + 3 * t * c3)) / h
        d2 = (2 * c2 + 6 * t * c3) / (h * h) if second else None
        outside = (x < self.lower) | (x > self.upper)
        if outside.any():
            for k in np.flatnonzero(outside):
                f, xk = self.joint_functions[k], float(x[k])
                qp[k], d1[k] = f.value(xk), f.derivative(xk, 1)
                if second:
                    d2[k] = f.derivative(xk, 2)
        return qp, d1, d2
