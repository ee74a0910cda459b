"""Verification built in: the checks of De Groote et al. (2016), "Analysis
of results" and Table 5, run on a solution.

1. **Costate (post-optimality) check.** The costate of each muscle's
   activation at the initial time, estimated from the NLP's multipliers
   (:mod:`.costate`), is the sensitivity of the optimal cost to the
   initial activation, which is also estimated by finite differences:
   re-solving with the initial state fixed to the optimal one, and with
   each muscle's initial activation perturbed by +0.001 (+0.0005 where
   0.001 would leave the bounds, -0.001 where both would).

   As in the paper, the initial time is the start of the *reported* window
   (the gait cycle), with the solution's state there imposed: the problem is
   re-solved from the first reported mesh point to the end of the solved
   window, on the same mesh intervals. (At the solved window's own start
   the initial state is free, so the costate there is zero, the
   transversality condition, except for activations sitting on a bound; the
   check would be empty.) By the principle of optimality the re-solve with
   the unperturbed state reproduces the tail of the solution.

   The re-solves use IPOPT tolerance 1e-10 instead of 1e-6: a perturbation
   of 0.001 changes the cost by ~1e-5 (s), while at tolerance 1e-6 the
   optimal cost itself is only known to ~1e-4 (the barrier term of the
   interior point method; 1e-8 at tolerance 1e-10).

   Criterion, per muscle: ``|lambda - dJ/da| <= 0.1 max_m |dJ/da| + 5e-4``
   [s]. The forward difference has a truncation error ``J'' delta / 2``:
   for most muscles J'' is ~0.02 s (error 1e-5 s), but for weakly active
   muscles (activation ~0.01, excitation on its lower bound) J'' reaches
   0.7 s (formulation 3) to 2 s (formulation 4) on the simple model, errors
   of 3e-4 to 1e-3 s; the absolute 5e-4 s and the relative 10 % cover them,
   and 10 % is about the agreement of the paper's own Table 5 (RF 0.0026
   against 0.0030, VA 0.0069 against 0.0075, our VA in formulation 4:
   0.0064 against 0.0074). Central differences with half step 1e-4 are
   computed beside them (two more re-solves per muscle): they agree with the
   costate to 3e-7 s on the simple model, which shows that the rest is the
   curvature term. A muscle also passes when its central difference meets
   the tolerance: with the trapezoidal rule the imposed initial node carries
   the Hill equilibrium, which divides by the activation, and for a weakly
   active muscle J'' reaches ~1000 s there. A flipped or mis-scaled mapping
   fails for every muscle whose costate exceeds the tolerance.

2. **Static-dynamic limit check.** With activation and deactivation time
   constants of 5 ms and tendon stiffness kT = 1000, dynamic optimization
   should approach static optimization. The RMS difference of activations
   between static and dynamic optimization, at the dynamic solution's
   reported mesh points, must fall by at least a factor 5 from the
   original to the limit parameters (paper: 0.0223 to 0.0027).

   The static problems match the dynamic ones as closely as possible:
   same cost (activations for excitations), activation and reserve bounds,
   moment arms and torques, and, for the formulations with a tendon-force
   state (1, 3), the same bounds on the normalized tendon force (0 to 5):
   that lower bound is active in the dynamic solutions wherever the
   passive fiber force is negative (the paper's f_pas below the optimal
   fiber length) and forces a small activation there, which plain static
   optimization does not. The original problem's static counterpart has a
   rigid tendon of its slack length. With the paper's curves (c2 = 0.995)
   a tendon of kT = 1000 does not settle at its slack length but at
   ``f_t^-1(F~T)`` = 0.9952 to 0.9968 l_T^s (F~T from 0 to 1), which
   lengthens the fibers by up to ~1.8 mm (2 to 2.5 % of the
   gastrocnemius' and soleus' optimal fiber lengths; a rigid tendon of
   slack length would carry 29 F_M^0). The limit problem's static
   counterpart therefore has rigid tendons of that length, found by
   fixed-point iteration (static forces -> lengths, five iterations to
   1e-8). The figures of the slack-length and unbounded variants are
   reported too.
   The limit problem is solved from the hot start (static optimization,
   which it approaches).

3. **Mesh accuracy.** The RMS difference of excitations between the
   solution on N intervals and one on 2N intervals interpolated onto the
   N mesh points (the paper's "accuracy" row: 0.0019 to 0.0026 for the
   formulations that converged, 0.0044 for formulation 2). Criterion:
   RMS <= 0.005, about twice the paper's figures.

:func:`verify` runs them and returns a :class:`Report`, written as
``verification.json`` and ``verification.md``.

A check that cannot be carried out, because the problem it re-solves
cannot be posed (e.g. a muscle whose tendon, nearly rigid at the limit's
kT = 1000, leaves its fiber stretched beyond any force bound: the limit
problem is infeasible; seen on gait2392's tfl_r), fails with the reason
(:meth:`Check.not_carried_out`) and the other checks still run: what it
would show was not shown, as when one of its re-solves does not converge.
A solution that did not converge is not checked: the report has one failed
``solve`` entry for it (`mrsolve verify` refuses the folder of such a solve
before any work).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from mrsolve.models.exceptions import MrsolveError, OptionError

from ..output import problem_record
from ..problem import MuscleRedundancyProblem
from ..solution import Solution
from ..solver import SolverOptions, solve
from .costate_check import TITLE as COSTATE_TITLE
from .costate_check import costate_check, tail_problem
from .limit_check import TITLE as LIMIT_TITLE
from .limit_check import limit_check
from .mesh_check import TITLE as MESH_TITLE
from .mesh_check import mesh_accuracy_check
from .report import Check, Progress, Report, quiet

__all__ = [
    "Check",
    "Report",
    "CHECKS",
    "tail_problem",
    "costate_check",
    "limit_check",
    "mesh_accuracy_check",
    "verify",
    "verify_solution",
]

CHECKS = ("costate", "limit", "mesh")


def _unconverged(solution: Solution) -> Check:
    return Check(
        "solve",
        "Solution",
        solution.transcribed.form.number,
        False,
        "the solve converges",
        ["IPOPT status"],
        [[solution.status]],
    )


def verify_solution(
    solution: Solution,
    checks: Sequence[str] = CHECKS,
    *,
    central: bool = True,
    options: SolverOptions | None = None,
    progress: Progress = quiet,
) -> list[Check]:
    """Run `checks` (names from CHECKS) on one solution (`central`: see
    :func:`costate_check`). A check that cannot be carried out (its
    problem cannot be posed: MrsolveError) fails with the reason and the
    others still run; a solution that did not converge gets one failed
    ``solve`` check instead."""
    unknown = sorted(set(checks) - set(CHECKS))
    if unknown:
        raise OptionError("checks", unknown[0], ", ".join(CHECKS))
    if not solution.converged:
        return [_unconverged(solution)]
    out = []
    run = {
        "costate": (costate_check, COSTATE_TITLE),
        "limit": (limit_check, LIMIT_TITLE),
        "mesh": (mesh_accuracy_check, MESH_TITLE),
    }
    number = solution.transcribed.form.number
    for name in CHECKS:
        if name not in checks:
            continue
        check, title = run[name]
        extra = {"central": central} if name == "costate" else {}
        started = time.perf_counter()
        try:
            c = check(solution, options=options, progress=progress, **extra)
        except MrsolveError as e:
            c = Check.not_carried_out(name, title, number, str(e), time.perf_counter() - started)
        reason = f": {c.error}" if c.error else ""
        progress(f"{c.title} (formulation {c.formulation}): {c.outcome}{reason}")
        out.append(c)
    return out


def verify(
    problem: MuscleRedundancyProblem,
    *,
    formulations: Sequence[int] = (3,),
    transcription: str = "lgr",
    intervals: int = 100,
    degree: int = 3,
    guess: str = "arbitrary",
    checks: Sequence[str] = CHECKS,
    central: bool = True,
    options: SolverOptions | None = None,
    solutions: dict[int, Solution] | None = None,
    progress: Progress = quiet,
) -> Report:
    """Solve `problem` with each formulation (unless given in `solutions`)
    and run the checks on each solution (:func:`verify_solution`: a
    solution that did not converge fails, unchecked)."""
    started = time.perf_counter()
    solutions = dict(solutions or {})
    all_checks: list[Check] = []
    solved = []
    for number in formulations:
        sol = solutions.get(number)
        if sol is None:
            progress(
                f"solving formulation {number}, {transcription} {intervals} intervals, "
                f"guess {guess}"
            )
            sol = solve(
                problem,
                formulation=number,
                transcription=transcription,
                intervals=intervals,
                degree=degree,
                guess=guess,
                options=(options or SolverOptions()).with_(verbose=False),
            )
        solved.append(
            {
                "formulation": number,
                "status": sol.status,
                "iterations": sol.iterations,
                "objective": sol.objective,
                "solve_seconds": round(sol.solve_seconds, 3),
            }
        )
        all_checks += verify_solution(
            sol, checks, central=central, options=options, progress=progress
        )
    setup = {
        **problem_record(problem),
        "activation_bounds": list(problem.bounds.activation),
        "transcription": transcription,
        "degree": degree if transcription == "lgr" else None,
        "intervals": intervals,
        "guess": guess,
        "checks": [c for c in CHECKS if c in checks],
        "solutions": solved,
    }
    return Report(all_checks, setup, time.perf_counter() - started)
