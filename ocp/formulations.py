"""The paper's four formulations of contraction dynamics, chosen by number.

Each formulation defines the states and controls of a muscle, their bounds,
and, at one time instant, the state derivatives, the path constraints and
the cost integrand (eq. 8) as a CasADi function of (states, controls,
data), vectorised over the muscles:

1. normalized tendon force state, explicit: dF~T/dt = f1(a, F~T)
2. normalized fiber length state, explicit: dl~M/dt = f2(a, l~M)
3. normalized tendon force state, implicit: dF~T/dt = s_F u_F, f3 = 0
4. normalized fiber length state, implicit: dl~M/dt = (v_M^max / l_M^0) u_v, f4 = 0

Path constraints: the moment balance of eq. 11 for every balanced
coordinate, plus f3 or f4 = 0 in the implicit formulations.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from mrsolve.muscles import activation_derivative, equilibrium

from .problem import MuscleRedundancyProblem

__all__ = ["Formulation", "FORMULATIONS", "formulation", "point_function", "moment_arm_pattern"]

#: Moment arms below this everywhere in the data are round-off of a muscle
#: that does not span the coordinate (the geometry's are 0 or ~1e-16 m
#: there, and above 1e-3 m where a muscle spans it) [m].
ZERO_MOMENT_ARM = 1e-12


@dataclass(frozen=True)
class Formulation:
    """What distinguishes one formulation.

    Attributes:
        number: 1 to 4, as in the paper.
        contraction_state: ``tendon_force`` (F~T) or ``fiber_length`` (l~M).
        implicit: Whether the state derivative is an extra control (u_F or
            u_v) and the Hill equilibrium a path constraint.
    """

    number: int
    contraction_state: str
    implicit: bool

    @property
    def extra_control(self) -> str | None:
        if not self.implicit:
            return None
        return "u_f" if self.contraction_state == "tendon_force" else "u_v"

    def control_derivative_rows(self, m: int) -> np.ndarray:
        """Rows of the per-instant states (2M) whose derivative is a control
        (the implicit formulations' contraction states)."""
        return np.arange(m, 2 * m) if self.implicit else np.arange(0)

    def state_names(self) -> tuple[str, str]:
        return ("activation", self.contraction_state)

    def control_names(self) -> tuple[str, ...]:
        extra = (self.extra_control,) if self.implicit else ()
        return ("excitation", *extra, "reserve")


FORMULATIONS = {
    1: Formulation(1, "tendon_force", False),
    2: Formulation(2, "fiber_length", False),
    3: Formulation(3, "tendon_force", True),
    4: Formulation(4, "fiber_length", True),
}


def formulation(number: int | str) -> Formulation:
    try:
        return FORMULATIONS[int(number)]
    except (KeyError, ValueError):
        raise ValueError(f"formulation must be 1, 2, 3 or 4, got {number!r}") from None


def data_vector(problem: MuscleRedundancyProblem, times: np.ndarray) -> np.ndarray:
    """Per-instant data (n_data, n) at `times` [s]: l_MT [m], v_MT [m/s],
    moment arms [m] (muscle-major within each coordinate) and the torques."""
    d = problem.data.sample(times)
    n = times.size
    arms = d.moment_arm.transpose(0, 2, 1).reshape(n, -1)  # coordinate-major
    return np.column_stack([d.length, d.velocity, arms, d.torque]).T


def moment_arm_pattern(problem: MuscleRedundancyProblem) -> np.ndarray:
    """(M, K) bool: which muscles span which balanced coordinates (a moment
    arm above :data:`ZERO_MOMENT_ARM` somewhere in the data)."""
    return np.abs(problem.data.moment_arm).max(axis=0) > ZERO_MOMENT_ARM


def point_function(problem: MuscleRedundancyProblem, form: Formulation) -> ca.Function:
    """CasADi function (x, u, p) -> (xdot, path, cost integrand) at one
    instant; x = [a; s] (2M), u = [e; (u_F or u_v); e_T], p = data."""
    m, k = problem.n_muscles, problem.n_coordinates
    params = problem.muscles
    x = ca.SX.sym("x", 2 * m)
    u = ca.SX.sym("u", (2 if form.implicit else 1) * m + k)
    p = ca.SX.sym("p", 2 * m + m * k + k)
    a, s = x[:m], x[m:]
    e = u[:m]
    extra = u[m : 2 * m] if form.implicit else None
    reserve = u[-k:]
    lmt, vmt = p[:m], p[m : 2 * m]
    # Moment arms as data, structurally zero where a muscle does not span a
    # coordinate: the moment balance then couples only the muscles that
    # matter, which keeps the KKT systems sparse (e.g. the two legs of
    # gait10dof18musc decouple).
    spans = moment_arm_pattern(problem)
    arms = ca.SX(m, k)
    for i, j in zip(*np.nonzero(spans), strict=True):
        arms[int(i), int(j)] = p[2 * m + int(j) * m + int(i)]
    torque = p[2 * m + m * k :]

    adot = activation_derivative(params, e, a)
    path = []
    if form.contraction_state == "tendon_force":
        ft = s
        if form.implicit:
            sdot = problem.tendon_force_scale * extra
            path.append(
                equilibrium.f3(
                    params, a, ft, extra, lmt, vmt, problem.tendon_force_scale, normalized=True
                )
            )
        else:
            sdot = equilibrium.f1(params, a, ft, lmt, vmt)
    else:
        ft = equilibrium.tendon_force_from_fiber_length(params, s, lmt)
        if form.implicit:
            sdot = params.v_Mmax / params.l_M0 * extra
            path.append(equilibrium.f4(params, a, s, extra, lmt, normalized=True))
        else:
            sdot = equilibrium.f2(params, a, s, lmt, vmt)
    force = ft * params.F_M0  # [N]
    balance = ca.mtimes(arms.T, force) + problem.max_reserve * reserve - torque
    path.insert(0, balance)
    cost = ca.sumsqr(e) + problem.weight * ca.sumsqr(reserve)
    return ca.Function(
        f"formulation{form.number}",
        [x, u, p],
        [ca.vertcat(adot, sdot), ca.vertcat(*path), cost],
        ["x", "u", "p"],
        ["xdot", "path", "cost"],
    )


def bounds(problem: MuscleRedundancyProblem, form: Formulation):
    """(x_lo, x_hi, u_lo, u_hi) per instant."""
    b = problem.bounds
    m, k = problem.n_muscles, problem.n_coordinates
    second = b.tendon_force if form.contraction_state == "tendon_force" else b.fiber_length
    x_lo = np.r_[np.full(m, b.activation[0]), np.full(m, second[0])]
    x_hi = np.r_[np.full(m, b.activation[1]), np.full(m, second[1])]
    u_lo, u_hi = [np.full(m, b.excitation[0])], [np.full(m, b.excitation[1])]
    if form.implicit:
        extra = b.u_f if form.extra_control == "u_f" else b.u_v
        u_lo.append(np.full(m, extra[0]))
        u_hi.append(np.full(m, extra[1]))
    u_lo.append(np.full(k, b.reserve[0]))
    u_hi.append(np.full(k, b.reserve[1]))
    return x_lo, x_hi, np.concatenate(u_lo), np.concatenate(u_hi)
