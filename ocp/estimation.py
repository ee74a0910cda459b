"""Muscle parameters estimated over several trials at once.

One NLP holds every trial's states and controls and, once, the static
parameters theta they share (:func:`mrsolve.ocp.formulations.theta_stack`:
EMG scale factors and parameter factors):

    w = [vec(X_1); vec(U_1); ...; vec(X_n); vec(U_n); theta]
    g = [g_1; ...; g_n],   f = f_1 + ... + f_n

Each trial is transcribed as on its own (:func:`mrsolve.ocp.nlp.transcribe`,
with the shared theta symbol), and the derivatives are assembled over all of
them (:func:`mrsolve.ocp.derivatives.assemble`). The result is one
:class:`~mrsolve.ocp.solution.Solution` per trial (in its own layout, theta
included) and the estimated parameters.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace
from functools import cached_property

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError

from .feasibility import prepare
from .formulations import Formulation, theta_stack
from .formulations import formulation as formulation_by_number
from .guess import GUESSES, initial_guess
from .nlp import Transcribed, transcribe
from .parameters import parameter_table
from .problem import MuscleRedundancyProblem
from .solution import Solution
from .solver import Solver, SolverOptions
from .transcription import make

__all__ = ["Joint", "Estimate", "estimate", "mesh_intervals", "MESH_RATE"]

#: Mesh intervals per second of each trial's solved window [1/s]: with
#: Radau collocation of degree 3, 150 collocation points per second (the
#: MuscleRedundancySolver's trapezoidal mesh has 100 points per second).
#: On us_tracking the factors move by less than 0.1 % from 34 to 100
#: intervals per second (benchmarks/estimation.md).
MESH_RATE = 50.0


def mesh_intervals(problem: MuscleRedundancyProblem) -> int:
    """:data:`MESH_RATE` intervals per second of the problem's solved window."""
    return max(1, round(MESH_RATE * (problem.solve_t1 - problem.solve_t0)))


@dataclass(frozen=True, eq=False)
class Joint:
    """The NLP of several transcribed trials sharing their static
    parameters (see the module documentation)."""

    trials: tuple[Transcribed, ...]
    theta: ca.MX

    @property
    def segments(self) -> tuple[Transcribed, ...]:
        return self.trials

    @property
    def n_theta(self) -> int:
        return self.trials[0].layout.n_theta

    @cached_property
    def _offsets(self) -> np.ndarray:
        cores = [t.n_w - self.n_theta for t in self.trials]
        return np.concatenate([[0], np.cumsum(cores)]).astype(int)

    @cached_property
    def _g_offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum([t.n_g for t in self.trials])]).astype(int)

    @property
    def n_w(self) -> int:
        return int(self._offsets[-1]) + self.n_theta

    @property
    def n_g(self) -> int:
        return int(self._g_offsets[-1])

    @cached_property
    def w(self) -> ca.MX:
        cores = [ca.vertcat(ca.vec(t.graph.states), ca.vec(t.graph.controls)) for t in self.trials]
        return ca.vertcat(*cores, self.theta)

    @cached_property
    def f(self) -> ca.MX:
        return sum((t.f for t in self.trials), ca.MX(0))

    @cached_property
    def g(self) -> ca.MX:
        return ca.vertcat(*[t.g for t in self.trials])

    @property
    def nlp(self) -> dict:
        return {"x": self.w, "f": self.f, "g": self.g}

    def _join(self, name: str) -> np.ndarray:
        parts = [getattr(t, name)[: t.n_w - self.n_theta] for t in self.trials]
        return np.concatenate(
            [*parts, getattr(self.trials[0], name)[self.trials[0].layout.theta_slice]]
        )

    @property
    def lbx(self) -> np.ndarray:
        return self._join("lbx")

    @property
    def ubx(self) -> np.ndarray:
        return self._join("ubx")

    @property
    def lbg(self) -> np.ndarray:
        return np.concatenate([t.lbg for t in self.trials])

    @property
    def ubg(self) -> np.ndarray:
        return np.concatenate([t.ubg for t in self.trials])

    @property
    def step(self) -> float:
        """The trials' mean mesh step [s] (for the objective's scaling)."""
        return float(np.mean([t.step for t in self.trials]))

    def violation(self, g: np.ndarray) -> np.ndarray:
        g = np.asarray(g, dtype=float).ravel()
        return g - np.clip(g, self.lbg, self.ubg)

    def join(self, ws: list[np.ndarray]) -> np.ndarray:
        """The joint w from each trial's own w (theta from the first)."""
        cores = [w[: t.n_w - self.n_theta] for t, w in zip(self.trials, ws, strict=True)]
        return np.concatenate([*cores, ws[0][self.trials[0].layout.theta_slice]])

    def trial_w(self, w: np.ndarray, i: int) -> np.ndarray:
        """Trial `i`'s own w (its states and controls, then theta)."""
        w = np.asarray(w).ravel()
        return np.concatenate(
            [w[self._offsets[i] : self._offsets[i + 1]], w[self.n_w - self.n_theta :]]
        )

    def trial_g(self, g: np.ndarray, i: int) -> np.ndarray:
        return np.asarray(g).ravel()[self._g_offsets[i] : self._g_offsets[i + 1]]


@dataclass(frozen=True, eq=False)
class Estimate:
    """What :func:`estimate` found.

    Attributes:
        solutions: Each trial's solution (in its own layout; its muscles'
            parameters the estimated ones, :attr:`Solution.muscles`).
        theta: The static parameters (EMG scale factors, then parameter
            factors).
        status, iterations: IPOPT's.
        objective: The joint optimal cost.
        build_seconds, solve_seconds: Building the NLP and IPOPT [s].
    """

    solutions: tuple[Solution, ...]
    theta: np.ndarray
    status: str
    iterations: int
    objective: float
    build_seconds: float
    solve_seconds: float

    @property
    def converged(self) -> bool:
        return self.solutions[0].converged

    @property
    def problem(self) -> MuscleRedundancyProblem:
        return self.solutions[0].problem

    @property
    def factors(self) -> np.ndarray:
        """One per parameter group of the problems' ``estimate``."""
        ts = theta_stack(self.problem)
        return self.theta[ts.rows("factor")] if "factor" in ts else np.zeros(0)

    def parameters(self) -> list[dict]:
        """Each estimated muscle parameter: muscle, parameter, generic and
        estimated value (m for lengths, - for kT), factor."""
        return parameter_table(self.problem, self.factors)


def _check_trials(problems) -> None:
    first = problems[0]
    for p in problems[1:]:
        if tuple(p.muscles.names) != tuple(first.muscles.names):
            raise OptionError(
                "trials", p.spec.motion if p.spec else "a trial", "the same muscles in every trial"
            )
        if theta_stack(p).size != theta_stack(first).size or p.estimate != first.estimate:
            raise OptionError(
                "trials", "estimate", "the same estimated parameters and EMG channels"
            )
        if p.emg is not None and first.emg is not None and p.emg.channels != first.emg.channels:
            raise OptionError("trials", "emg map", "the same EMG channels in every trial")


def estimate(
    problems: list[MuscleRedundancyProblem] | tuple[MuscleRedundancyProblem, ...],
    *,
    formulation: int | Formulation = 3,
    transcription: str = "lgr",
    intervals: int | None = None,
    degree: int = 3,
    guess: str = "arbitrary",
    options: SolverOptions | None = None,
) -> Estimate:
    """Solve several trials in one NLP with shared static parameters.

    Args:
        problems: The trials (the same muscles, estimated parameters and EMG
            channels; each its own data and window).
        formulation, transcription, degree, guess, options: As
            :func:`mrsolve.ocp.solver.solve`'s.
        intervals: Mesh intervals of every trial (None:
            :data:`MESH_RATE` per second of each trial's solved window).
    """
    problems = tuple(problems)
    if not problems:
        raise OptionError("trials", "none", "at least one trial")
    if guess not in GUESSES:
        raise OptionError("guess", guess, " or ".join(GUESSES))
    _check_trials(problems)
    options = options or SolverOptions()
    form = (
        formulation if isinstance(formulation, Formulation) else formulation_by_number(formulation)
    )
    started = time.perf_counter()
    theta = ca.MX.sym("theta", theta_stack(problems[0]).size)
    trials, feasibilities = [], []
    for p in problems:
        p, feasibility = prepare(p, form, options.infeasible)
        for f in feasibility.findings:
            what = "widened" if feasibility.mode == "relax" else "muscle left out"
            warnings.warn(f"{f.describe()}; {what}", stacklevel=2)
        n = intervals or mesh_intervals(p)
        trials.append(transcribe(p, form, make(transcription, n, degree), theta=theta))
        feasibilities.append(feasibility)
    joint = Joint(tuple(trials), theta)
    w0 = joint.join([initial_guess(t, guess) for t in trials])
    build = time.perf_counter() - started
    sol = Solver(joint, replace(options, decompose=False), w0, name="mrsolve_estimate").run(
        w0, guess=guess, build_seconds=build
    )
    solutions = []
    for i, (t, feasibility) in enumerate(zip(trials, feasibilities, strict=True)):
        wi = joint.trial_w(sol.w, i)
        objective = float(ca.Function("f", [t.w], [t.f])(wi))
        solutions.append(
            Solution(
                t,
                wi,
                joint.trial_g(sol.lam_g, i),
                joint.trial_w(sol.lam_x, i),
                objective,
                sol.status,
                sol.iterations,
                sol.build_seconds,
                sol.solve_seconds,
                guess,
                feasibility=feasibility,
            )
        )
    return Estimate(
        tuple(solutions),
        sol.w[joint.n_w - joint.n_theta :],
        sol.status,
        sol.iterations,
        sol.objective,
        sol.build_seconds,
        sol.solve_seconds,
    )
