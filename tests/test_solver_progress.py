"""IPOPT's per-iteration progress (``SolverOptions.progress``): called at
the start and after every iteration with the objective and the largest
constraint violation, read from CasADi's buffers in place (or, where
CasADi has no buffer callbacks, from copies)."""

from __future__ import annotations

import signal

import pytest
from mrsolve.ocp.solver import SolverOptions, _IterationCallback, solve
from shared_data import example_problem

COORDS = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")


@pytest.fixture(scope="module")
def problem():
    return example_problem("gait10dof18musc", COORDS)


@pytest.mark.parametrize("buffers", [True, False], ids=["buffers", "copies"])
def test_progress_reports_every_iteration(problem, buffers, monkeypatch):
    if not buffers:  # as with a CasADi that has no buffer callbacks
        monkeypatch.setattr(_IterationCallback, "has_eval_buffer", lambda self: False)
    seen = []
    options = SolverOptions(verbose=False, progress=lambda *row: seen.append(row))
    sol = solve(problem, intervals=25, options=options)
    assert sol.converged
    assert [row[0] for row in seen] == list(range(1, sol.iterations + 2))
    last_iteration, objective, violation = seen[-1]
    assert objective == pytest.approx(sol.objective, rel=1e-12)
    assert 0.0 <= violation < 1e-5  # IPOPT's constr_viol_tol at the optimum
    assert seen[0][2] > violation  # the start violates the dynamics


@pytest.mark.parametrize("progress", [True, False], ids=["progress", "quiet"])
def test_ctrl_c_stops_ipopt_and_reaches_the_caller(problem, progress, monkeypatch):
    # Ctrl-C (SIGINT) during the third iteration's report: IPOPT stops at the
    # end of it and the caller gets KeyboardInterrupt, not a failed solution
    # (which the command line would write over an earlier result).
    seen = []
    report = _IterationCallback._report

    def interrupted_at_three(self, f, g):
        seen.append(self.count + 1)
        if self.count + 1 == 3:
            signal.raise_signal(signal.SIGINT)  # its handler runs in this thread
        return report(self, f, g)

    monkeypatch.setattr(_IterationCallback, "_report", interrupted_at_three)
    rows = []
    options = SolverOptions(
        verbose=False, progress=(lambda *r: rows.append(r)) if progress else None
    )
    with pytest.raises(KeyboardInterrupt):
        solve(problem, intervals=25, options=options)
    assert seen == [1, 2, 3]  # IPOPT stopped where it was asked to
    assert len(rows) == (3 if progress else 0)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
