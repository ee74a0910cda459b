"""An estimation study: muscle parameters estimated from some trials and
checked on others.

:class:`Study` names the trials (each a :class:`~mrsolve.ocp.problem.ProblemSpec`
with its measured data), the parameter groups, and the held-out trials.
:func:`run_study` estimates the parameters from the estimation trials in one
NLP (:func:`mrsolve.ocp.estimation.estimate`), then solves each held-out
trial twice, with the generic and with the estimated parameters (fixed,
without tracking), and compares their fiber lengths with the measured ones.
:func:`study_files` lays the results out as one output folder:

- ``summary.json``: ``parameters`` (muscle, parameter, generic, estimated,
  factor), ``validation`` (held-out trial -> ``fiber_length_rms_generic``,
  ``fiber_length_rms_estimated`` [mm]), the estimation's outcome;
- ``estimation/<trial>/``: each estimation trial's solution folder;
- ``validation/<trial>_generic/``, ``validation/<trial>_estimated/``;
- ``model_estimated.osim``: the model with the estimated parameters.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import OptionError

from .estimation import Estimate, estimate, mesh_intervals
from .output import ESTIMATION_SCHEMA, check_folder_name
from .parameters import ParameterGroup
from .problem import ProblemSpec, build_problem
from .solution import Solution
from .solver import SolverOptions, solve
from .tracking import fiber_length_agreement, load_fiber_lengths

__all__ = ["Study", "StudyResult", "run_study", "study_files", "fixed_groups"]

#: ``"schema"`` and version of a study folder's summary.
SCHEMA = ESTIMATION_SCHEMA
VERSION = 1


@dataclass(frozen=True)
class Study:
    """What to estimate from which trials, and where to check it.

    Attributes:
        trials: (name, spec) of the estimation trials: the same model,
            coordinates and ``estimate`` groups, each its own motion, data
            and measured fiber lengths or EMG. Every name, here and in
            `validation`, is a plain folder name
            (:func:`~mrsolve.ocp.output.check_folder_name`) of its own
            (OptionError otherwise).
        validation: (name, spec) of the held-out trials, with measured
            fiber lengths (``fiber_lengths``) to compare with; their
            ``estimate`` is ignored.
        formulation: The formulation of every solve.
        guess: The initial guess of every solve.
    """

    trials: tuple[tuple[str, ProblemSpec], ...]
    validation: tuple[tuple[str, ProblemSpec], ...] = ()
    formulation: int = 3
    guess: str = "arbitrary"

    def __post_init__(self) -> None:
        # Each name is a folder of the output (estimation/<name>/,
        # validation/<name>_generic/): a path would write outside it.
        every = (*self.trials, *self.validation)
        names = [check_folder_name(name, "trial name") for name, _ in every]
        if len(set(names)) != len(names):
            raise OptionError("trial name", ", ".join(names), "trials of different names")

    @property
    def groups(self) -> tuple[ParameterGroup, ...]:
        return self.trials[0][1].estimate


@dataclass(frozen=True, eq=False)
class StudyResult:
    """A study's solutions.

    Attributes:
        study: What was run.
        estimate: The joint estimation.
        validation: (name, generic solution, estimated solution) of each
            held-out trial.
        seconds: Wall time of the whole study [s].
    """

    study: Study
    estimate: Estimate
    validation: tuple[tuple[str, Solution, Solution], ...]
    seconds: float

    def parameters(self) -> list[dict]:
        return self.estimate.parameters()

    def validation_record(self) -> dict:
        """Held-out trial -> RMS [mm] of the measured muscles' fiber lengths
        against the measured ones, with generic and estimated parameters
        (the mean over the measured muscles where there are several)."""
        out = {}
        for (name, spec), (_, generic, estimated) in zip(
            self.study.validation, self.validation, strict=True
        ):
            out[name] = {
                "fiber_length_rms_generic": _rms(generic, spec),
                "fiber_length_rms_estimated": _rms(estimated, spec),
                "converged": bool(generic.converged and estimated.converged),
            }
        return out


def _rms(sol: Solution, spec: ProblemSpec) -> float:
    p = sol.problem
    measured = load_fiber_lengths(
        spec.fiber_lengths, tuple(p.muscles.names), p.solve_t0, p.solve_t1
    )
    return float(np.mean([r["rms_mm"] for r in fiber_length_agreement(sol, measured)]))


def fixed_groups(groups: tuple[ParameterGroup, ...], factors: np.ndarray):
    """The groups with each factor fixed (bounds min = max) to `factors`."""
    return tuple(
        replace(g, bounds=(float(f), float(f))) for g, f in zip(groups, factors, strict=True)
    )


def run_study(
    study: Study,
    options: SolverOptions | None = None,
    progress: Callable[[str], None] = lambda line: None,
) -> StudyResult:
    """Estimate from the estimation trials, then solve each held-out trial
    with the generic and the estimated parameters (`progress` gets a line
    per step)."""
    started = time.perf_counter()
    options = options or SolverOptions(verbose=False)
    progress(f"building {len(study.trials)} estimation trials")
    problems = [build_problem(spec) for _, spec in study.trials]
    progress(
        f"estimating {len(study.groups)} factors from {len(problems)} trials "
        f"({problems[0].n_muscles} muscles, {', '.join(problems[0].coordinates)})"
    )
    est = estimate(problems, formulation=study.formulation, guess=study.guess, options=options)
    progress(
        f"estimation: {est.status} in {est.iterations} iterations, {est.solve_seconds:.1f} s; "
        + ", ".join(f"{g.label} x {f:.4g}" for g, f in zip(study.groups, est.factors, strict=True))
    )
    fixed = fixed_groups(study.groups, est.factors)
    checked = []
    for name, spec in study.validation:
        solutions = []
        for label, groups in (("generic", ()), ("estimated", fixed)):
            base = replace(spec, fiber_lengths=None, emg=None, estimate=groups)
            problem = build_problem(base)
            sol = solve(
                problem,
                formulation=study.formulation,
                intervals=mesh_intervals(problem),
                guess=study.guess,
                options=options,
            )
            solutions.append(sol)
            progress(
                f"validation {name}, {label} parameters: {sol.status} in {sol.iterations} "
                f"iterations, fiber length RMS {_rms(sol, spec):.2f} mm"
            )
        checked.append((name, *solutions))
    return StudyResult(study, est, tuple(checked), time.perf_counter() - started)


def study_files(folder: Path, result: StudyResult) -> dict[str, str]:
    """The files (name -> text) of a study's output folder (see the module
    documentation)."""
    from .output import ESTIMATED_MODEL, solution_files
    from .parameters import estimated_model_text

    est = result.estimate
    files: dict[str, str] = {}
    for (name, _), sol in zip(result.study.trials, est.solutions, strict=True):
        for key, text in solution_files(folder / "estimation" / name, sol).items():
            files[f"estimation/{name}/{key}"] = text
    for name, generic, estimated in result.validation:
        for label, sol in (("generic", generic), ("estimated", estimated)):
            sub = f"validation/{name}_{label}"
            for key, text in solution_files(folder / sub, sol).items():
                files[f"{sub}/{key}"] = text
    first = est.solutions[0]
    if est.converged:
        files[ESTIMATED_MODEL] = estimated_model_text(first.problem.spec.model, first)
    import json

    summary = {
        "schema": SCHEMA,
        "version": VERSION,
        "kind": "estimation",
        "converged": est.converged,
        "ipopt_status": est.status,
        "iterations": est.iterations,
        "objective": est.objective,
        "build_seconds": round(est.build_seconds, 4),
        "solve_seconds": round(est.solve_seconds, 4),
        "seconds": round(result.seconds, 2),
        "formulation": result.study.formulation,
        "trials": [name for name, _ in result.study.trials],
        "estimate": [g.to_dict() for g in result.study.groups],
        "parameters": result.parameters(),
        "fiber_lengths": {
            name: fiber_length_agreement(sol)
            for (name, _), sol in zip(result.study.trials, est.solutions, strict=True)
            if sol.problem.fiber_lengths is not None
        },
        "validation": result.validation_record(),
        "model_estimated": "model_estimated.osim" if est.converged else None,
    }
    files["summary.json"] = json.dumps(summary, indent=1) + "\n"
    return files
