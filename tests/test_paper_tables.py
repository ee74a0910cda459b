"""The paper's Tables 1 and 3 on the simple model (gait10dof18musc, right
leg, 100 LGR intervals, the paper's bounds and weights), pinned: each
formulation's optimal value as ``benchmarks/paper_tables.py`` measured it
(benchmarks/paper_tables.md, where the paper's own values stand beside
them). A change that moves an optimum fails here; one that only moves
iteration counts or times shows in the benchmark."""

from __future__ import annotations

import pytest
from mrsolve.ocp import Bounds, SolverOptions, build_problem, solve
from mrsolve.ocp.examples import example
from shared_data import needs_data

#: IPOPT stops at tolerance 1e-6 on the objective scaled by 1/h: the
#: optimum is known to ~1e-7 relative (seen: the same 8 digits from both
#: guesses); 1e-5 leaves room for another BLAS or CPU.
OBJECTIVE_RTOL = 1e-5

#: (minimum activation, formulation, guess) -> optimal value [s], measured
#: by benchmarks/paper_tables.py (formulation 2 does not converge from the
#: arbitrary guess, as in the paper: tests/test_ocp.py). Formulation 2 has
#: more than one local optimum here, and which one its hot start reaches
#: turns on rounding: 0.28821275 from static optimization's muscle forces,
#: 0.28830413 from the steady tendon forces (both to 1e-8 at tolerance
#: 1e-9), 0.28821051 from the same start with the geometry splined in NumPy
#: and the defects as one sparse product. Either optimum passes.
PINNED = {
    (0.01, 1, "hot"): 0.32256281,
    (0.01, 2, "hot"): (0.28821051, 0.28830413),
    (0.01, 3, "hot"): 0.32272482,
    (0.01, 3, "arbitrary"): 0.32272482,
    (0.01, 4, "hot"): 0.28841431,
    (0.0, 3, "hot"): 0.31374042,
    (0.0, 3, "arbitrary"): 0.31374042,
    (0.0, 4, "hot"): 0.26127051,
}

_PROBLEMS: dict[float, object] = {}


def _problem(a_min: float):
    if a_min not in _PROBLEMS:
        spec = example("gait10dof18musc").spec(bounds=Bounds(activation=(a_min, 1.0)))
        _PROBLEMS[a_min] = build_problem(spec)
    return _PROBLEMS[a_min]


@needs_data
@pytest.mark.parametrize(("a_min", "number", "guess"), list(PINNED), ids=str)
def test_optimal_value_pinned(a_min, number, guess, record_property):
    sol = solve(
        _problem(a_min), formulation=number, guess=guess, options=SolverOptions(verbose=False)
    )
    record_property("iterations", sol.iterations)
    assert sol.converged, sol.status
    known = PINNED[a_min, number, guess]
    optima = known if isinstance(known, tuple) else (known,)
    assert any(sol.objective == pytest.approx(v, rel=OBJECTIVE_RTOL) for v in optima), (
        f"objective {sol.objective}, known optima {optima}"
    )
