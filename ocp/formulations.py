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
coordinate, plus f3 or f4 = 0 in the implicit formulations, plus, with EMG
in ``bound`` or ``driven`` mode, each EMG muscle's activation minus its
scaled EMG within the band (the only inequality constraints).

Measured data and estimated parameters (:mod:`mrsolve.ocp.tracking`,
:mod:`mrsolve.ocp.parameters`) make the per-instant function depend on the
NLP's static parameters theta as well: each EMG channel's scale factor and
each estimated parameter factor.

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
from .parameters import scaled_parameters
from .problem import MuscleRedundancyProblem

__all__ = [
    "Formulation",
    "FORMULATIONS",
    "formulation",
    "point_function",
    "moment_arm_pattern",
    "data_stack",
    "data_vector",
    "theta_stack",
    "bounds",
    "theta_bounds",
    "path_bounds",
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
        band = (
            problem.emg.muscles
            if problem.emg is not None and problem.emg.spec.mode != "track"
            else ()
        )
        path = Stack.of(
            ("balance", "coordinate", coords),
            ("equilibrium", "muscle", extra),
            ("emg_band", "muscle", band),
        )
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
    (coordinate after coordinate, each over all muscles), torques [N m];
    with measured data also each EMG muscle's envelope [-] and each
    measured fiber length [m]."""
    m, k = problem.n_muscles, problem.n_coordinates
    muscles = np.arange(m)
    emg, us = problem.emg, problem.fiber_lengths
    return Stack.of(
        ("length", "muscle", muscles),
        ("velocity", "muscle", muscles),
        ("moment_arm", "muscle", np.tile(muscles, k)),
        ("torque", "coordinate", np.arange(k)),
        ("emg", "muscle", () if emg is None else emg.muscles),
        ("measured_fiber_length", "muscle", () if us is None else us.muscles),
    )


def data_vector(problem: MuscleRedundancyProblem, times: np.ndarray) -> np.ndarray:
    """Per-instant data (n_data, n) at `times` [s], laid out as
    :func:`data_stack`."""
    d = problem.data.sample(times)
    n = times.size
    arms = d.moment_arm.transpose(0, 2, 1).reshape(n, -1)  # coordinate-major
    columns = [d.length, d.velocity, arms, d.torque]
    if problem.emg is not None:
        columns.append(problem.emg.sample(times)[:, problem.emg.channel_of])
    if problem.fiber_lengths is not None:
        columns.append(problem.fiber_lengths.sample(times))
    return np.column_stack(columns).T


def theta_stack(problem: MuscleRedundancyProblem) -> Stack:
    """The static decision parameters: each EMG channel's scale factor,
    then each estimated parameter factor."""
    channels = () if problem.emg is None else np.arange(len(problem.emg.channels))
    return Stack.of(
        ("emg_scale", "parameter", channels),
        ("factor", "parameter", np.arange(len(problem.estimate))),
    )


def moment_arm_pattern(problem: MuscleRedundancyProblem) -> np.ndarray:
    """(M, K) bool: which muscles span which balanced coordinates (a moment
    arm above :data:`ZERO_MOMENT_ARM` somewhere in the data)."""
    return np.abs(problem.data.moment_arm).max(axis=0) > ZERO_MOMENT_ARM


def point_function(problem: MuscleRedundancyProblem, form: Formulation) -> ca.Function:
    """CasADi function (x, u, p, theta) -> (xdot, path, cost integrand) at
    one instant, laid out as :meth:`Formulation.stacks`, :func:`data_stack`
    and :func:`theta_stack`."""
    m, k = problem.n_muscles, problem.n_coordinates
    xs, us, _ = form.stacks(problem)
    ps, ts = data_stack(problem), theta_stack(problem)
    x = ca.SX.sym("x", xs.size)
    u = ca.SX.sym("u", us.size)
    p = ca.SX.sym("p", ps.size)
    theta = ca.SX.sym("theta", ts.size)
    factors = theta[ts.rows("factor")] if "factor" in ts else ca.SX(0, 1)
    params = scaled_parameters(problem.muscles, problem.estimate, factors)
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
        sdot, equilibrium_path, ft = _contraction(
            params.subset(c), problem, form, a[c], x, xs, extra, lmt[c], vmt[c]
        )
        force[c] = ft * params.F_M0[c]
        path += equilibrium_path
    balance = ca.mtimes(arms.T, force) + problem.max_reserve * reserve - torque
    terms = _cost_terms(problem, form, params, xs, ps, ts, x, p, theta, e, reserve)
    if problem.emg is not None and problem.emg.spec.mode != "track":
        em = problem.emg.muscles.tolist()
        scale = theta[ts.rows("emg_scale")][problem.emg.channel_of.tolist()]
        path.append(a[em] - scale * p[ps.rows("emg")])
    return ca.Function(
        f"formulation{form.number}",
        [x, u, p, theta],
        [ca.vertcat(adot, sdot), ca.vertcat(balance, *path), sum(terms.values())],
        ["x", "u", "p", "theta"],
        ["xdot", "path", "cost"],
    )


def _cost_terms(problem, form, params, xs, ps, ts, x, p, theta, e, reserve) -> dict:
    """The cost integrand's terms by name (eq. 8's effort and reserves,
    plus activations, EMG and fiber length tracking where asked), each
    weighted and, with ``averaged_cost``, divided by its number of entries
    and the window's duration."""
    a = x[xs.rows("activation")]
    emg, us = problem.emg, problem.fiber_lengths
    averaged = problem.averaged_cost

    def mean(value, count):
        return value / (count * (problem.solve_t1 - problem.solve_t0)) if averaged else value

    terms = {
        "effort": problem.effort_weight * mean(ca.sumsqr(e), e.numel()),
        "reserve": problem.weight * mean(ca.sumsqr(reserve), reserve.numel()),
    }
    if problem.activation_weight:
        terms["activation"] = problem.activation_weight * mean(ca.sumsqr(a), a.numel())
    if emg is not None and emg.spec.weight:
        em = emg.muscles.tolist()
        scale = theta[ts.rows("emg_scale")][emg.channel_of.tolist()]
        gap = e[em] - scale * p[ps.rows("emg")]
        terms["emg"] = emg.spec.weight * mean(ca.sumsqr(gap), len(em))
    if us is not None:
        measured = us.muscles.tolist()
        lm = normalized_fiber_length(
            params, form, xs, x, p[ps.rows("length")], p[ps.rows("velocity")]
        )
        generic = problem.muscles.l_M0[measured]
        gap = (lm[measured] * params.l_M0[measured] - p[ps.rows("measured_fiber_length")]) / generic
        terms["fiber_length"] = us.spec.weight * mean(ca.sumsqr(gap), len(measured))
    return terms


def normalized_fiber_length(params, form, xs, x, lmt, vmt) -> ca.SX:
    """(M, 1) normalized fiber lengths lM~ [-] at one instant: of the
    compliant muscles from their contraction state (the Hill equilibrium
    for a tendon force state), of the rigid ones from l_MT and v_MT; where
    the tendon is slack, the pennation width (no length along the tendon)."""
    m = params.n_muscles
    lm = ca.SX(m, 1)
    if form.contraction_state in xs:
        c = xs.part(form.contraction_state).members.tolist()
        s = x[xs.rows(form.contraction_state)]
        pc = params.subset(c)
        lm[c] = (
            equilibrium.fiber_length_from_tendon_force(pc, s, lmt[c])
            if form.contraction_state == "tendon_force"
            else s
        )
    r = np.flatnonzero(params.rigid_tendon).tolist()
    if r:
        lm[r] = equilibrium.rigid_tendon_kinematics(params.subset(r), lmt[r], vmt[r])[0]
    slack = equilibrium.slack_tendon(params, lmt)
    return where(slack, params.fiber_width / params.l_M0, lm)


def _contraction(params, problem, form, a, x, xs, extra, lmt, vmt):
    """The contraction dynamics of the compliant muscles whose parameters
    are `params`: (state derivative, [Hill equilibrium path constraint] or
    [], normalized tendon force), at one instant."""
    s = x[xs.rows(form.contraction_state)]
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


def theta_bounds(problem: MuscleRedundancyProblem) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the static parameters: each EMG channel's scale factor
    within the EMG's scale bounds, each estimated factor within its
    group's."""
    pairs = []
    if problem.emg is not None:
        pairs += [problem.emg.spec.scale] * len(problem.emg.channels)
    pairs += [g.bounds for g in problem.estimate]
    lo = np.array([p[0] for p in pairs], dtype=float)
    hi = np.array([p[1] for p in pairs], dtype=float)
    return lo, hi


def path_bounds(
    problem: MuscleRedundancyProblem, form: Formulation
) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) of the path constraints per instant: 0 for the equalities,
    the band +-delta for the EMG band."""
    _, _, path = form.stacks(problem)
    lo, hi = np.zeros(path.size), np.zeros(path.size)
    if "emg_band" in path:
        band = problem.emg.spec.band
        lo[path.rows("emg_band")], hi[path.rows("emg_band")] = -band, band
    return lo, hi
