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

A muscle with a rigid tendon has only the activation state. Where a
muscle-tendon unit is no longer than its tendon's slack length (l_MT <=
l_T^s, known from the data), the tendon is slack whatever the fiber does:
the muscle transmits no force there, in every formulation. Its contraction
state then follows a benign law instead of the Hill equilibrium: formulation
3 holds F~T = 0, formulation 4 holds the fiber still (u_v = 0), formulation
1 relaxes F~T to 0 with the time constant :data:`SLACK_RELAXATION`, and
formulation 2 holds the fiber still.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.muscles import activation_derivative, equilibrium
from mrsolve.muscles.backend import where

from .layout import Stack
from .problem import MuscleRedundancyProblem

__all__ = [
    "Formulation",
    "FORMULATIONS",
    "formulation",
    "point_function",
    "moment_arm_pattern",
    "data_stack",
    "data_vector",
    "bounds",
]

#: Time constant with which formulation 1's tendon force state relaxes to
#: zero while the tendon is slack [s].
SLACK_RELAXATION = 0.01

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
        """Name of the contraction control (``u_f`` or ``u_v``), None for
        the explicit formulations."""
        if not self.implicit:
            return None
        return "u_f" if self.contraction_state == "tendon_force" else "u_v"

    def stacks(self, problem: MuscleRedundancyProblem) -> tuple[Stack, Stack, Stack]:
        """The per-instant states x, controls u and path constraints of
        `problem` in this formulation (:mod:`mrsolve.ocp.layout`). Muscles
        with a rigid tendon have an activation and an excitation only."""
        muscles = np.arange(problem.n_muscles)
        compliant = np.flatnonzero(~problem.muscles.rigid_tendon)
        coords = np.arange(problem.n_coordinates)
        extra = compliant if self.implicit else ()
        x = Stack.of(
            ("activation", "muscle", muscles), (self.contraction_state, "muscle", compliant)
        )
        u = Stack.of(
            ("excitation", "muscle", muscles),
            (str(self.extra_control), "muscle", extra),
            ("reserve", "coordinate", coords),
        )
        path = Stack.of(("balance", "coordinate", coords), ("equilibrium", "muscle", extra))
        return x, u, path

    def control_derivative_rows(self, x: Stack) -> np.ndarray:
        """Rows of the states `x` whose derivative is a control (the
        implicit formulations' contraction states)."""
        if not self.implicit or self.contraction_state not in x:
            return np.arange(0)
        r = x.rows(self.contraction_state)
        return np.arange(r.start, r.stop)


FORMULATIONS = {
    1: Formulation(1, "tendon_force", False),
    2: Formulation(2, "fiber_length", False),
    3: Formulation(3, "tendon_force", True),
    4: Formulation(4, "fiber_length", True),
}


def formulation(number: int | str) -> Formulation:
    """The formulation by its number (1 to 4)."""
    try:
        return FORMULATIONS[int(number)]
    except (KeyError, ValueError):
        raise OptionError("formulation", number, "1, 2, 3 or 4") from None


def data_stack(problem: MuscleRedundancyProblem) -> Stack:
    """The per-instant data p: l_MT [m], v_MT [m/s], moment arms [m]
    (coordinate after coordinate, each over all muscles), torques [N m]."""
    m, k = problem.n_muscles, problem.n_coordinates
    muscles = np.arange(m)
    return Stack.of(
        ("length", "muscle", muscles),
        ("velocity", "muscle", muscles),
        ("moment_arm", "muscle", np.tile(muscles, k)),
        ("torque", "coordinate", np.arange(k)),
    )


def data_vector(problem: MuscleRedundancyProblem, times: np.ndarray) -> np.ndarray:
    """Per-instant data (n_data, n) at `times` [s], laid out as
    :func:`data_stack`."""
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
    instant, laid out as :meth:`Formulation.stacks` and :func:`data_stack`."""
    m, k = problem.n_muscles, problem.n_coordinates
    params = problem.muscles
    xs, us, _ = form.stacks(problem)
    ps = data_stack(problem)
    x = ca.SX.sym("x", xs.size)
    u = ca.SX.sym("u", us.size)
    p = ca.SX.sym("p", ps.size)
    a = x[xs.rows("activation")]
    e = u[us.rows("excitation")]
    extra = u[us.rows(form.extra_control)] if form.extra_control in us else None
    reserve = u[us.rows("reserve")]
    lmt, vmt = p[ps.rows("length")], p[ps.rows("velocity")]
    arm0 = ps.rows("moment_arm").start
    # Moment arms as data, structurally zero where a muscle does not span a
    # coordinate: the moment balance then couples only the muscles that
    # matter, which keeps the KKT systems sparse (e.g. the two legs of
    # gait10dof18musc decouple).
    spans = moment_arm_pattern(problem)
    arms = ca.SX(m, k)
    for i, j in zip(*np.nonzero(spans), strict=True):
        arms[int(i), int(j)] = p[arm0 + int(j) * m + int(i)]
    torque = p[ps.rows("torque")]

    adot = activation_derivative(params, e, a)
    force = ca.SX(m, 1)  # tendon forces [N]
    rigid = np.flatnonzero(params.rigid_tendon)
    if rigid.size:
        # F_T = a * active + passive, both known from l_MT and v_MT.
        r = rigid.tolist()
        pr = params.subset(r)
        active, passive = equilibrium.rigid_tendon_forces(pr, lmt[r], vmt[r])
        force[r] = where(equilibrium.slack_tendon(pr, lmt[r]), 0.0, a[r] * active + passive)
    compliant = xs.part(form.contraction_state).members if form.contraction_state in xs else ()
    sdot, path = ca.SX(0, 1), []
    if len(compliant):
        c = np.asarray(compliant).tolist()
        sdot, equilibrium_path, ft = _contraction(problem, form, c, a[c], x, xs, extra, lmt, vmt)
        force[c] = ft * params.F_M0[c]
        path += equilibrium_path
    balance = ca.mtimes(arms.T, force) + problem.max_reserve * reserve - torque
    cost = ca.sumsqr(e) + problem.weight * ca.sumsqr(reserve)
    return ca.Function(
        f"formulation{form.number}",
        [x, u, p],
        [ca.vertcat(adot, sdot), ca.vertcat(balance, *path), cost],
        ["x", "u", "p"],
        ["xdot", "path", "cost"],
    )


def _contraction(problem, form, c, a, x, xs, extra, lmt, vmt):
    """The contraction dynamics of the compliant muscles `c` (indices):
    (state derivative, [Hill equilibrium path constraint] or [], normalized
    tendon force), at one instant."""
    params = problem.muscles.subset(c)
    s = x[xs.rows(form.contraction_state)]
    lmt, vmt = lmt[c], vmt[c]
    slack = equilibrium.slack_tendon(params, lmt)
    if form.contraction_state == "tendon_force":
        ft = s
        if form.implicit:
            scale = problem.tendon_force_scale
            residual = equilibrium.f3(params, a, ft, extra, lmt, vmt, scale, normalized=True)
            return scale * extra, [where(slack, ft, residual)], ft
        rate = equilibrium.f1(params, a, ft, lmt, vmt)
        return where(slack, -ft / SLACK_RELAXATION, rate), [], where(slack, 0.0, ft)
    ft = where(slack, 0.0, equilibrium.tendon_force_from_fiber_length(params, s, lmt))
    if form.implicit:
        residual = equilibrium.f4(params, a, s, extra, lmt, normalized=True)
        return params.v_Mmax / params.l_M0 * extra, [where(slack, extra, residual)], ft
    return where(slack, 0.0, equilibrium.f2(params, a, s, lmt, vmt)), [], ft


def bounds(problem: MuscleRedundancyProblem, form: Formulation):
    """((x_lo, x_hi), (u_lo, u_hi)) per instant, by part name: the
    problem's :class:`~mrsolve.ocp.problem.Bounds` field of the same name,
    or a muscle's own (``problem.muscle_bounds``)."""
    xs, us, _ = form.stacks(problem)
    b = problem.bounds
    own = problem.muscle_bounds or {}
    names = problem.muscles.names

    def per_instant(stack: Stack):
        lo = stack.fill({n: getattr(b, n)[0] for n in stack.names}, 1)[:, 0]
        hi = stack.fill({n: getattr(b, n)[1] for n in stack.names}, 1)[:, 0]
        start = 0
        for part in stack.parts:
            if part.kind == "muscle":
                for row, member in enumerate(part.members):
                    if part.name in own.get(names[member], {}):
                        lo[start + row], hi[start + row] = own[names[member]][part.name]
            start += part.size
        return lo, hi

    return per_instant(xs), per_instant(us)
