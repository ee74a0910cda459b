"""Transcriptions of the optimal control problem, chosen by name.

A transcription places the states and the controls on a time grid and turns
the dynamics into algebraic defect constraints and the cost integral into a
quadrature:

- ``lgr``: Legendre-Gauss-Radau collocation of degree d (the paper's: d = 3)
  on N equal mesh intervals. States at the interval starts and the d Radau
  points of each interval (the last one is the next interval's start);
  controls, dynamics and path constraints at the Radau points. The initial
  time is not a Radau point: where a state's derivative is a control (the
  implicit formulations' u_F and u_v, which have no cost), the slope of the
  collocation polynomial at t0 is held to the derivative at the first Radau
  point (:meth:`Transcription.initial_slopes`).
- ``trapezoidal``: states and controls at the N + 1 mesh points.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import Enum

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError

from .sparse import sparse_dm

__all__ = ["TranscriptionKind", "Transcription", "LegendreGaussRadau", "Trapezoidal", "make"]


#: Highest Radau degree offered (CasADi's collocation points go to 9).
MAX_DEGREE = 9


class TranscriptionKind(str, Enum):
    LGR = "lgr"
    TRAPEZOIDAL = "trapezoidal"


@dataclass(frozen=True)
class Transcription:
    """Common interface: the grids, the defects and the quadrature.

    Attributes:
        intervals: Number of equal mesh intervals N.
    """

    intervals: int

    name = "base"
    #: Whether the initial time is a control point (dynamics and path
    #: constraints hold there); if not, :meth:`initial_slopes` ties the
    #: initial state of the rows that need it.
    collocates_start = True

    def state_times(self, t0: float, t1: float) -> np.ndarray:
        raise NotImplementedError

    def point_counts(self) -> tuple[int, int]:
        """(state points, control points), without building the grids."""
        raise NotImplementedError

    def control_state_index(self) -> np.ndarray:
        """Index into the state grid of each control point."""
        raise NotImplementedError

    def mesh_state_index(self) -> np.ndarray:
        """Index into the state grid of each mesh point (N + 1)."""
        raise NotImplementedError

    def defect_state_index(self) -> np.ndarray:
        """Index into the state grid of the point each block of defects
        (nx each, in the order :meth:`defects` stacks them) belongs to."""
        raise NotImplementedError

    def row_maps(self, h: float) -> tuple[ca.DM, ca.DM]:
        """(D, E), sparse: the defects of one state row x (n_states,) with
        derivatives xdot (n_controls,) are D x + E xdot, in the order
        :meth:`defects` stacks them; h [s]."""
        raise NotImplementedError

    def defect_shape(self, nx: int) -> tuple[int, int]:
        """Shape of :meth:`defects` for nx state rows."""
        raise NotImplementedError

    def initial_row_maps(self, h: float) -> tuple[ca.DM, ca.DM]:
        """(D0, E0), sparse (1, n_states) and (1, n_controls): the initial
        slope constraint of one held state row is D0 x + E0 xdot (none here)."""
        n_s = self.state_times(0.0, 1.0).size
        return ca.DM(0, n_s), ca.DM(0, self.control_state_index().size)

    def linear_maps(self, nx: int, h: float, held=()) -> tuple[ca.DM, ca.DM, int]:
        """(A_X, A_D, number of defects), sparse: [vec(defects); initial
        slopes of the state rows `held`] = A_X vec(X) + A_D vec(XDOT) for
        X (nx, n_states) and XDOT (nx, n_controls). Every state row obeys
        the same :meth:`row_maps`, so A = kron(D, I_nx)."""
        d, e = self.row_maps(h)
        eye = ca.DM.eye(nx)
        a_x, a_d = ca.kron(d, eye), ca.kron(e, eye)
        ndef = int(a_x.size1())
        held = list(held)
        if held:
            d0, e0 = self.initial_row_maps(h)
            pick = sparse_dm(np.arange(len(held)), held, np.ones(len(held)), (len(held), nx))
            a_x = ca.vertcat(a_x, ca.kron(d0, pick))
            a_d = ca.vertcat(a_d, ca.kron(e0, pick))
        return a_x, a_d, ndef

    def defects(self, x: ca.MX, xdot: ca.MX, h: float) -> ca.MX:
        """Defect constraints (= 0) from states x (nx, n_states) and state
        derivatives at the control points xdot (nx, n_controls); h [s]."""
        nx = x.shape[0]
        a_x, a_d, _ = self.linear_maps(nx, h)
        v = ca.mtimes(a_x, ca.vec(x)) + ca.mtimes(a_d, ca.vec(xdot))
        return ca.reshape(v, *self.defect_shape(nx))

    def initial_slopes(self, x: ca.MX, xdot: ca.MX, h: float, rows) -> ca.MX:
        """Constraints (= 0) tying the initial state rows `rows` to the
        dynamics where the initial time is not a control point. Arguments
        as :meth:`defects`."""
        rows = list(rows)
        if not rows:
            return type(x)(0, 1)
        a_x, a_d, ndef = self.linear_maps(x.shape[0], h, rows)
        return ca.mtimes(a_x[ndef:, :], ca.vec(x)) + ca.mtimes(a_d[ndef:, :], ca.vec(xdot))

    def quadrature(self, integrand: ca.MX, h: float) -> ca.MX:
        """Integral over the horizon of a (1, n_controls) integrand [.. s]."""
        raise NotImplementedError

    def control_times(self, t0: float, t1: float) -> np.ndarray:
        return self.state_times(t0, t1)[self.control_state_index()]


@dataclass(frozen=True)
class LegendreGaussRadau(Transcription):
    """Radau collocation of degree `degree` (number of collocation points per
    interval)."""

    degree: int = 3
    name = "lgr"
    collocates_start = False

    def _tau(self) -> np.ndarray:
        return _radau_points(self.degree)

    def _matrices(self):
        return _radau_matrices(self.degree)

    def state_times(self, t0: float, t1: float) -> np.ndarray:
        h = (t1 - t0) / self.intervals
        tau = self._tau()
        starts = t0 + h * np.arange(self.intervals)
        inner = (starts[:, None] + h * tau[None, 1:]).ravel()
        return np.concatenate([[t0], inner])

    def point_counts(self) -> tuple[int, int]:
        return self.intervals * self.degree + 1, self.intervals * self.degree

    def control_state_index(self) -> np.ndarray:
        return np.arange(1, self.intervals * self.degree + 1)

    def mesh_state_index(self) -> np.ndarray:
        return np.arange(0, self.intervals * self.degree + 1, self.degree)

    def defect_state_index(self) -> np.ndarray:
        # Defect block j * N + k: interval k, collocation point j + 1.
        j, k = np.divmod(np.arange(self.degree * self.intervals), self.intervals)
        return 1 + k * self.degree + j

    def row_maps(self, h: float) -> tuple[ca.DM, ca.DM]:
        # Defect j * N + k: the slope of interval k's polynomial through its
        # d + 1 states at its Radau point j + 1, minus the derivative there.
        c, _ = self._matrices()
        d, n = self.degree, self.intervals
        j, k, i = (a.ravel() for a in np.meshgrid(range(d), range(n), range(d + 1), indexing="ij"))
        rows = j * n + k
        dm = sparse_dm(rows, k * d + i, c[i, j + 1] / h, (d * n, d * n + 1))
        rows = np.arange(d * n)
        em = sparse_dm(rows, (rows % n) * d + rows // n, -np.ones(d * n), (d * n, d * n))
        return dm, em

    def defect_shape(self, nx: int) -> tuple[int, int]:
        # Rows k * nx + r: interval k, state r; columns: Radau points.
        return self.intervals * nx, self.degree

    def initial_row_maps(self, h: float) -> tuple[ca.DM, ca.DM]:
        """The slope of the first interval's polynomial at t0 minus the state
        derivative at the first Radau point.

        The initial state is at no Radau point, so nothing but the first
        interval's polynomial ties it. For a state whose derivative is a
        control without cost (u_F, u_v) the optimum exploits that with a
        spurious transient in the first interval, and the direction is so
        weakly determined (an inactive muscle's initial tendon force changes
        the cost only through a f_V) that IPOPT needs Hessian regularisation
        and wanders along it (figures in ``benchmarks/history.md``). Holding
        the initial slope to the first point's derivative (the control held
        over [t0, tau_1]) removes that freedom; the constraint is linear and
        consistent with any smooth solution as h -> 0.
        """
        c, _ = self._matrices()
        d, n = self.degree, self.intervals
        d0 = sparse_dm(np.zeros(d + 1), np.arange(d + 1), c[:, 0] / h, (1, d * n + 1))
        return d0, sparse_dm([0], [0], [-1.0], (1, d * n))

    def quadrature(self, integrand: ca.MX, h: float) -> ca.MX:
        _, w = self._matrices()
        weights = np.tile(w, self.intervals) * h
        return ca.mtimes(integrand, ca.DM(weights))


@functools.cache
def _radau_points(degree: int) -> np.ndarray:
    """0 and the Radau points of `degree` on [0, 1]."""
    return np.array([0.0, *ca.collocation_points(degree, "radau")])


@functools.cache
def _radau_matrices(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(C, w) of Radau collocation of `degree` (read-only arrays)."""
    tau = _radau_points(degree)
    d = degree
    # C[r, j]: derivative at tau_j of the Lagrange basis polynomial r over
    # the d+1 points (states); w[j]: Radau quadrature weights.
    c = np.zeros((d + 1, d + 1))
    for r in range(d + 1):
        basis = np.poly1d([1.0])
        for s in range(d + 1):
            if s != r:
                basis *= np.poly1d([1.0, -tau[s]]) / (tau[r] - tau[s])
        dbasis = np.polyder(basis)
        for j in range(d + 1):
            c[r, j] = dbasis(tau[j])
    w = np.zeros(d)
    for j in range(d):
        basis = np.poly1d([1.0])
        for s in range(d):
            if s != j:
                basis *= np.poly1d([1.0, -tau[s + 1]]) / (tau[j + 1] - tau[s + 1])
        integral = np.polyint(basis)
        w[j] = integral(1.0) - integral(0.0)
    c.flags.writeable = w.flags.writeable = False
    return c, w


@dataclass(frozen=True)
class Trapezoidal(Transcription):
    """Trapezoidal rule: second-order accurate, states and controls at the
    mesh points."""

    name = "trapezoidal"

    def state_times(self, t0: float, t1: float) -> np.ndarray:
        return np.linspace(t0, t1, self.intervals + 1)

    def point_counts(self) -> tuple[int, int]:
        return self.intervals + 1, self.intervals + 1

    def control_state_index(self) -> np.ndarray:
        return np.arange(self.intervals + 1)

    def mesh_state_index(self) -> np.ndarray:
        return np.arange(self.intervals + 1)

    def defect_state_index(self) -> np.ndarray:
        # Defect k joins mesh points k and k + 1; it is reported at k + 1.
        return np.arange(1, self.intervals + 1)

    def row_maps(self, h: float) -> tuple[ca.DM, ca.DM]:
        # Defect k: x[k+1] - x[k] - h/2 (xdot[k] + xdot[k+1]).
        n = self.intervals
        k = np.arange(n)
        rows, cols = np.r_[k, k], np.r_[k, k + 1]
        dm = sparse_dm(rows, cols, np.r_[-np.ones(n), np.ones(n)], (n, n + 1))
        return dm, sparse_dm(rows, cols, np.full(2 * n, -0.5 * h), (n, n + 1))

    def defect_shape(self, nx: int) -> tuple[int, int]:
        return nx, self.intervals

    def quadrature(self, integrand: ca.MX, h: float) -> ca.MX:
        w = np.full(self.intervals + 1, h)
        w[[0, -1]] = 0.5 * h
        return ca.mtimes(integrand, ca.DM(w))


def make(name: str, intervals: int = 100, degree: int = 3) -> Transcription:
    """A transcription by name: ``lgr`` (the default in the paper, degree 3)
    or ``trapezoidal``."""
    try:
        kind = TranscriptionKind(str(name).lower())
    except ValueError:
        raise OptionError("transcription", name, "lgr or trapezoidal") from None
    if int(intervals) != intervals or intervals < 1:
        raise OptionError("intervals", intervals, "an integer >= 1")
    if kind is TranscriptionKind.LGR:
        if int(degree) != degree or not 1 <= degree <= MAX_DEGREE:
            raise OptionError("degree", degree, f"an integer from 1 to {MAX_DEGREE}")
        return LegendreGaussRadau(int(intervals), int(degree))
    return Trapezoidal(int(intervals))
