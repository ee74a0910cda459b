"""The static-dynamic limit check: with time constants of 5 ms and a nearly
rigid tendon, dynamic optimization must approach static optimization (see
:mod:`mrsolve.ocp.verification`)."""

from __future__ import annotations

import time

import numpy as np
from mrsolve.muscles.curves import tendon_force_length_inverse

from ..feasibility import InfeasibleProblemError
from ..formulations import Formulation
from ..problem import MuscleRedundancyProblem
from ..solution import Solution
from ..solver import SolverOptions, solve
from ..static_optimization import StaticSolution, static_optimization
from .report import Check, Progress, quiet, rms

__all__ = ["limit_check"]

#: Heading of the check.
TITLE = "Static-dynamic limit: RMS of activations, static against dynamic optimization"
#: Limit parameters [s], [-] and the required reduction of the RMS.
LIMIT_TAU = 0.005
LIMIT_KT = 1000.0
LIMIT_FACTOR = 5.0


def _force_bounds(problem: MuscleRedundancyProblem, form: Formulation):
    return problem.bounds.tendon_force if form.contraction_state == "tendon_force" else None


def _matched_static(
    problem: MuscleRedundancyProblem,
    times: np.ndarray,
    force_bounds,
    *,
    iterations: int = 20,
    tol: float = 1e-8,
) -> tuple[StaticSolution, int, np.ndarray]:
    """Static optimization with rigid tendons of the length the problem's
    tendon curve gives at the static tendon force (fixed point from the
    slack length). Returns (solution, iterations, lT~ (n, M))."""
    c = problem.muscles.curves
    length = np.ones((times.size, problem.n_muscles))
    so = None
    for it in range(1, iterations + 1):
        so = static_optimization(
            problem,
            times,
            activation_bounds=problem.bounds.activation,
            tendon_length=length,
            tendon_force_bounds=force_bounds,
        )
        force = so.tendon_forces / problem.muscles.F_M0
        new = np.asarray(tendon_force_length_inverse(np.maximum(force, -0.9 * c.c3), c))
        change = float(np.abs(new - length).max())
        length = new
        if change < tol:
            return so, it, length
    return so, iterations, length


def limit_check(
    solution: Solution,
    *,
    tau: float = LIMIT_TAU,
    kT: float = LIMIT_KT,
    factor: float = LIMIT_FACTOR,
    options: SolverOptions | None = None,
    progress: Progress = quiet,
) -> Check:
    """Static-dynamic limit check: the RMS difference of activations between
    static and dynamic optimization must fall at least `factor`-fold when
    both time constants become `tau` [s] and the tendon stiffness `kT` [-]."""
    started = time.perf_counter()
    t = solution.transcribed
    p, form, tr = solution.problem, t.form, t.transcription
    bounds = _force_bounds(p, form)
    times = solution.times
    act_b = p.bounds.activation
    progress(f"limit check, formulation {form.number}: static optimization, original parameters")
    so_orig = static_optimization(p, times, activation_bounds=act_b, tendon_force_bounds=bounds)
    plain_orig = static_optimization(p, times, activation_bounds=act_b)
    limit_p = p.with_(muscles=p.muscles.with_(tau_a=tau, tau_d=tau, kT=kT))
    progress(
        f"limit check, formulation {form.number}: dynamic optimization with tau_a = tau_d = "
        f"{tau:g} s, kT = {kT:g}"
    )
    # The hot start (static optimization) is what the limit approaches; from
    # the paper's guess formulation 4's stiff tendons start at forces of
    # ~e^50 F_M0 and IPOPT's restoration fails.
    try:
        lim = solve(
            limit_p,
            formulation=form,
            transcription=tr,
            guess="hot",
            options=(options or SolverOptions()).with_(verbose=False),
        )
    except InfeasibleProblemError as e:
        # A tendon nearly rigid can leave a fiber stretched beyond any
        # force bound where the compliant one gave way.
        raise InfeasibleProblemError(
            f"the limit problem (tau_a = tau_d = {tau:g} s, kT = {kT:g}) cannot be posed: {e}"
        ) from None
    progress(f"limit check, formulation {form.number}: static optimization, limit parameters")
    so_lim, fixed_iterations, length = _matched_static(limit_p, lim.times, bounds)
    so_slack = static_optimization(
        limit_p, lim.times, activation_bounds=act_b, tendon_force_bounds=bounds
    )
    plain_lim = static_optimization(limit_p, lim.times, activation_bounds=act_b)
    rms_orig = rms(so_orig.activations, solution.activations)
    rms_lim = rms(so_lim.activations, lim.activations)
    ratio = rms_orig / rms_lim if rms_lim > 0 else float("inf")
    statics = (so_orig, so_lim, so_slack, plain_orig, plain_lim)
    converged = lim.converged and all(s.converged for s in statics)
    passed = bool(converged and ratio >= factor)
    bound_txt = (
        f"normalized tendon force in [{bounds[0]:g}, {bounds[1]:g}]"
        if bounds
        else "no tendon force bounds (fiber-length state)"
    )
    rows = [
        [
            "matched (used): original rigid at l_Ts; limit rigid at f_t^-1(F~T)",
            rms_orig,
            rms_lim,
            ratio,
        ],
        [
            "rigid at l_Ts, same force bounds",
            rms_orig,
            rms(so_slack.activations, lim.activations),
            rms_orig / max(rms(so_slack.activations, lim.activations), 1e-300),
        ],
        [
            "plain static optimization (rigid at l_Ts, no force bounds)",
            rms(plain_orig.activations, solution.activations),
            rms(plain_lim.activations, lim.activations),
            rms(plain_orig.activations, solution.activations)
            / max(rms(plain_lim.activations, lim.activations), 1e-300),
        ],
    ]
    per_muscle = {
        name: [
            rms(so_orig.activations[:, i], solution.activations[:, i]),
            rms(so_lim.activations[:, i], lim.activations[:, i]),
        ]
        for i, name in enumerate(p.muscles.names)
    }
    notes = [
        f"Compared at the dynamic solution's {times.size} reported mesh points; static problems "
        f"with the dynamic problem's activation bounds {list(act_b)}, reserves and {bound_txt}.",
        f"Limit dynamic solve (hot start): {lim.status}, {lim.iterations} iterations, objective "
        f"{lim.objective:.6g}.",
        f"Limit tendon lengths f_t^-1(F~T): {length.min():.5f} to {length.max():.5f} l_T^s "
        f"({fixed_iterations} fixed-point iterations).",
        "Paper (formulation 3, 0 <= a <= 1, 100 intervals): 0.0223 falling to 0.0027.",
    ]
    return Check(
        name="limit",
        title=TITLE,
        formulation=form.number,
        passed=passed,
        criterion=(
            f"RMS(original) / RMS(limit: tau_a = tau_d = {tau:g} s, kT = {kT:g}) >= {factor:g} "
            "(matched static problems), all solves converged"
        ),
        columns=["static problem", "RMS original", "RMS limit", "ratio"],
        rows=rows,
        figures={
            "rms_original": rms_orig,
            "rms_limit": rms_lim,
            "ratio": ratio,
            "rms_limit_slack_length": rows[1][2],
            "rms_plain_original": rows[2][1],
            "rms_plain_limit": rows[2][2],
            "per_muscle_rms_original_limit": per_muscle,
            "limit_objective": lim.objective,
            "limit_status": lim.status,
            "limit_tendon_length_range": [float(length.min()), float(length.max())],
            "tau": tau,
            "kT": kT,
        },
        notes=notes,
        seconds=time.perf_counter() - started,
    )
