"""The mesh accuracy check: the RMS difference of excitations between N and
2N mesh intervals (the paper's "accuracy" row)."""

from __future__ import annotations

import time

import numpy as np

from ..guess import GUESSES
from ..solution import Solution
from ..solver import SolverOptions, solve
from ..transcription import make
from .report import Check, Progress, quiet, rms

__all__ = ["mesh_accuracy_check"]

#: Heading of the check (followed by the two meshes).
TITLE = "Mesh accuracy: RMS of excitations"
#: Mesh accuracy: refinement factor and the largest accepted RMS [-].
MESH_FACTOR = 2
MESH_RMS_THRESHOLD = 0.005


def mesh_accuracy_check(
    solution: Solution,
    *,
    factor: int = MESH_FACTOR,
    threshold: float = MESH_RMS_THRESHOLD,
    options: SolverOptions | None = None,
    progress: Progress = quiet,
) -> Check:
    """RMS difference of excitations between N and `factor` N intervals
    (the finer solution interpolated onto the N mesh points)."""
    started = time.perf_counter()
    t = solution.transcribed
    p, form, tr = solution.problem, t.form, t.transcription
    n_fine = tr.intervals * factor
    progress(f"mesh accuracy, formulation {form.number}: solving on {n_fine} intervals")
    fine = solve(
        p,
        formulation=form,
        transcription=make(tr.name, n_fine, getattr(tr, "degree", 3)),
        guess=solution.guess if solution.guess in GUESSES else "arbitrary",
        options=(options or SolverOptions()).with_(verbose=False),
    )
    times = solution.times
    interp = np.column_stack(
        [np.interp(times, fine.times, fine.excitations[:, i]) for i in range(p.n_muscles)]
    )
    overall = rms(interp, solution.excitations)
    per = [rms(interp[:, i], solution.excitations[:, i]) for i in range(p.n_muscles)]
    passed = bool(fine.converged and overall <= threshold)
    rows = [["all muscles", overall]] + [[n, v] for n, v in zip(p.muscles.names, per, strict=True)]
    return Check(
        name="mesh",
        title=f"{TITLE}, {tr.intervals} against {n_fine} intervals",
        formulation=form.number,
        passed=passed,
        criterion=f"RMS <= {threshold:g} (paper: 0.0019 to 0.0026), both solves converged",
        columns=["muscle", "RMS excitation difference"],
        rows=rows,
        figures={
            "rms": overall,
            "per_muscle": dict(zip(p.muscles.names, per, strict=True)),
            "intervals": tr.intervals,
            "fine_intervals": n_fine,
            "fine_status": fine.status,
            "fine_objective": fine.objective,
            "objective": solution.objective,
        },
        notes=[
            f"{n_fine}-interval solve: {fine.status}, {fine.iterations} iterations, objective "
            f"{fine.objective:.6g} ({tr.intervals} intervals: {solution.objective:.6g}).",
            f"Compared at the {times.size} reported mesh points of the {tr.intervals}-interval "
            "solution.",
        ],
        seconds=time.perf_counter() - started,
    )
