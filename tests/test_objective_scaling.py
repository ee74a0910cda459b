"""IPOPT sees the objective divided by the mesh step
(``SolverOptions.scale_objective``, :func:`mrsolve.ocp.solver.objective_scale`).

- the option reaches IPOPT as ``obj_scaling_factor`` = intervals / duration,
  is left out when switched off, and yields to an explicit IPOPT option;
- its purpose: at the default tolerance the optimum found is as close to the
  NLP's optimum (a solve at tolerance 1e-10) on 100 intervals as on 50,
  and close in absolute terms (the gait10dof18musc right leg, formulation 3).
"""

from __future__ import annotations

import pytest
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.solver import SolverOptions, nlpsol_options, objective_scale, solve
from mrsolve.ocp.transcription import make
from shared_data import example_problem

#: Relative distance of the default solve's objective (IPOPT tol 1e-6) from
#: the tol-1e-10 optimum of the same NLP. Seen: 4.6e-6 (50 intervals) and
#: 4.7e-6 (100); without the scaling 1.7e-4 and 3.5e-4, growing with the
#: mesh.
OBJECTIVE_RTOL = 2e-5
#: Tolerance of the reference solves.
REFERENCE_TOLERANCE = 1e-10


@pytest.fixture(scope="module")
def problem():
    return example_problem("gait10dof18musc")


def test_option_reaches_ipopt(problem):
    t = transcribe(problem, formulation(3), make("lgr", 40, 3))
    duration = problem.solve_t1 - problem.solve_t0
    assert objective_scale(t) == pytest.approx(40 / duration, rel=1e-12)
    ipopt = nlpsol_options(t, SolverOptions())["ipopt"]
    assert ipopt["obj_scaling_factor"] == pytest.approx(40 / duration, rel=1e-12)
    off = nlpsol_options(t, SolverOptions(scale_objective=False))["ipopt"]
    assert "obj_scaling_factor" not in off
    given = nlpsol_options(t, SolverOptions(extra={"obj_scaling_factor": 3.0}))["ipopt"]
    assert given["obj_scaling_factor"] == 3.0


@pytest.mark.parametrize("intervals", [50, 100])
def test_default_tolerance_reaches_the_optimum_on_any_mesh(problem, intervals, record_property):
    quiet = SolverOptions(verbose=False)
    tight = SolverOptions(verbose=False, tolerance=REFERENCE_TOLERANCE)
    ref = solve(problem, intervals=intervals, options=tight)
    sol = solve(problem, intervals=intervals, options=quiet)
    assert ref.converged and sol.converged
    gap = abs(sol.objective - ref.objective) / ref.objective
    record_property("relative_objective_gap", gap)
    assert gap < OBJECTIVE_RTOL
