"""Costate estimates from the NLP's Lagrange multipliers (post-optimality
analysis of De Groote et al. 2016, after Garg et al. 2011 and Graham and
Rao).

Conventions. CasADi's Lagrangian is ``L = f + lam_g' g + lam_x' w``: at a
KKT point ``grad f + J_g' lam_g + lam_x = 0``, and the sensitivity of the
optimal value to a quantity fixed by bounds (lbx = ubx) is ``-lam_x``. The
continuous problem has the Hamiltonian ``H = l + lam' f(x, u) + mu' c(x, u)``
(cost integrand l, dynamics f, path constraints c) and the costate obeys
``dlam/dt = -dH/dx``; the costate at the initial time is the sensitivity of
the optimal cost to the initial state, ``lam(t0) = dJ*/dx(t0)`` [cost units
per state unit; for activations, s].

Radau (LGR) collocation, as written in :mod:`.transcription`: states X_k,r
at tau_0 = 0 and the d Radau points tau_1..tau_d = 1 of interval k (length
h), cost ``sum_kj h w_j l_kj``, defects ``D_kj = sum_r X_k,r C[r, j] / h -
f_kj`` with multipliers Lambda_kj. Stationarity of L in X_k,j (j >= 1)

    h w_j l_x + sum_j' C[j, j'] Lambda_kj' / h - f_x' Lambda_kj + c_x' M_kj = 0

divided by h w_j is the discrete costate equation for

    lam(t_kj) = -Lambda_kj / (h w_j)                      (collocation points)

(the sum over C[j, .] weighted by w is the Radau adjoint derivative). The
initial state X_0,0 has no control, cost or path constraint; it appears in
the defects of the first interval and, for the states whose derivative is a
control (implicit formulations), in the initial-slope constraint ``S_i =
sum_r X_0,r,i C[r, 0] / h - xdot_0,i`` (multiplier sigma_i), so

    dL/dX_0 = sum_j C[0, j] Lambda_0j / h + C[0, 0] sigma / h + lam_x(X_0) = 0,

and, X_0 being fixed (or free, with lam_x = 0 strictly inside its bounds),

    lam(t0) = dJ*/dX_0 = sum_j C[0, j] Lambda_0j / h + C[0, 0] sigma / h
            (= -lam_x(X_0)),

sigma being zero for the other states. (In the first interval the
initial-slope multipliers also enter the stationarity of X_0,j, j >= 1; the
mapping at those points leaves them out.)

It is exact for the NLP (the envelope theorem), not an approximation. With
the initial state free and inside its bounds it is zero (the transversality
condition); Table 5 therefore concerns a problem whose initial state is
imposed (see :func:`mrsolve.ocp.verification.costate_check`).

Trapezoidal rule: defects ``D_k = x_k+1 - x_k - h/2 (f_k+1 + f_k)``,
k = 0..N-1, weights h/2 at the ends and h inside. Stationarity in x_k
(inside) reads ``h l_x + Lambda_k-1 - Lambda_k - h/2 f_x' (Lambda_k-1 +
Lambda_k) + c_x' M_k = 0``, the discrete costate equation for

    lam(t_k + h/2) = -Lambda_k                                 (midpoints)

and the sensitivity to x_0 (which has a control and path constraints here) is

    lam(t0) = h/2 l_x(0) - Lambda_0 - h/2 f_x(0)' Lambda_0 + c_x(0)' M_0.

Defect multipliers are laid out as :meth:`Transcription.defects` stacks the
defects and ``ca.vec`` flattens them (column-major): LGR rows are
(interval k, state i) and columns the collocation points j, so
``lam_g[j * N * nx + k * nx + i]``; trapezoidal ``lam_g[k * nx + i]``. Path
constraint multipliers follow, ``(n_path, n_controls)`` column-major, then
those of the initial slopes.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .transcription import LegendreGaussRadau, Trapezoidal

__all__ = [
    "defect_multipliers",
    "path_multipliers",
    "initial_slope_multipliers",
    "costate",
    "initial_costate",
    "lagrangian_initial_state_gradient",
]


def _grid(solution):
    t = solution.transcribed
    return t, t.transcription, t.step


def defect_multipliers(solution) -> np.ndarray:
    """Multipliers of the defects: LGR (d, N, nx) indexed [point j - 1,
    interval k, state i]; trapezoidal (N, nx) indexed [interval k, state i]."""
    t, tr, _ = _grid(solution)
    lam = t.layout.defect_values(solution.lam_g)
    if isinstance(tr, LegendreGaussRadau):
        return lam.reshape(tr.degree, tr.intervals, t.layout.nx)
    if isinstance(tr, Trapezoidal):
        return lam.reshape(tr.intervals, t.layout.nx)
    raise TypeError(f"no costate mapping for transcription {tr.name!r}")


def path_multipliers(solution) -> np.ndarray:
    """Multipliers of the path constraints, (n_path, n_controls)."""
    return solution.transcribed.layout.path_values(solution.lam_g)


def initial_slope_multipliers(solution) -> np.ndarray:
    """Multipliers sigma of the initial-slope constraints, (nx,): zero for
    the states whose initial slope is not held."""
    return solution.transcribed.layout.initial_values(solution.lam_g)


def costate(solution, *, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The discrete costate along the solution.

    Args:
        solution: A :class:`~mrsolve.ocp.solution.Solution`.
        sign: Multiplies the mapping (1; -1 gives a deliberately wrong one,
            for testing that the check can fail).

    Returns:
        (times [s] (n,), costate (n, nx)) at the initial time and then the
        collocation points (LGR) or the interval midpoints (trapezoidal);
        rows of the costate as the states (activations, then the
        contraction state) [cost units per state unit].
    """
    t, tr, h = _grid(solution)
    lam = defect_multipliers(solution)
    first = initial_costate(solution, sign=sign)
    if isinstance(tr, LegendreGaussRadau):
        _, w = tr._matrices()
        inner = -lam / (h * w[:, None, None])  # [j, k, i]
        values = inner.transpose(1, 0, 2).reshape(-1, lam.shape[2])  # interval-major
        times = t.state_times[1:]
    else:
        values = -lam
        times = 0.5 * (t.state_times[1:] + t.state_times[:-1])
    return np.r_[t.state_times[0], times], np.vstack([first, sign * values])


def initial_costate(solution, *, sign: float = 1.0) -> np.ndarray:
    """lam(t0) = dJ*/dx(t0), (nx,) [cost units per state unit], from the
    multipliers of the constraints at the first interval (exact for the
    NLP; see the module docstring). `sign` as in :func:`costate`."""
    t, tr, h = _grid(solution)
    lam = defect_multipliers(solution)
    if isinstance(tr, LegendreGaussRadau):
        c, _ = tr._matrices()
        sigma = initial_slope_multipliers(solution)
        return sign * (c[0, 1:] @ lam[:, 0, :] + c[0, 0] * sigma) / h
    # Trapezoidal: node 0 has a control, a cost weight h/2 and path constraints.
    fn = t.graph.function
    nx, nu = t.layout.nx, t.layout.nu
    x, u = t.split(solution.w)
    xs, us = ca.MX.sym("x", nx), ca.MX.sym("u", nu)
    ps = ca.MX.sym("p", fn.size1_in(2))
    th = ca.MX.sym("theta", fn.size1_in(3))
    xdot, path, cost = fn(xs, us, ps, th)
    jac = ca.Function(
        "point_jacobians",
        [xs, us, ps, th],
        [ca.jacobian(xdot, xs), ca.jacobian(path, xs), ca.gradient(cost, xs)],
    )
    p0 = t.graph.data[:, 0]
    theta = t.layout.parameters(solution.w)
    fx, cx, lx = (np.asarray(v) for v in jac(x[:, 0], u[:, 0], p0, theta))
    lam0, mu0 = lam[0], path_multipliers(solution)[:, 0]
    value = 0.5 * h * lx.ravel() - lam0 - 0.5 * h * fx.T @ lam0 + cx.T @ mu0
    return sign * value


def lagrangian_initial_state_gradient(solution) -> np.ndarray:
    """d(f + lam_g' g)/dx(t0), (nx,), evaluated by CasADi on the whole NLP
    at the solution: the transcription-independent form of
    :func:`initial_costate` (equal to it, and to -lam_x of the initial state
    at a KKT point), for cross-checking the mappings."""
    t = solution.transcribed
    lam = ca.MX.sym("lam", t.g.numel())
    grad = ca.Function("grad", [t.w, lam], [ca.gradient(t.f + ca.dot(lam, t.g), t.w)])
    first = t.layout.states_slice.start + np.arange(t.layout.nx)
    return np.asarray(grad(solution.w, solution.lam_g)).ravel()[first]
