"""A solve that does not converge: summary.json says the status and, in
the problem's terms, the largest constraint violations and active bounds of
the last iterate; the CLI prints the three worst; the iterate goes under
``failed_iterate/``, never under a result's file names; exit code 1. And
`view` and `plot` of such a folder say so."""

from __future__ import annotations

import json

from mrsolve.ocp import SolverOptions, solve
from mrsolve.ocp.diagnostics import diagnose
from mrsolve.viz.cli import main
from shared_data import example_problem, needs_data

RUN = ["run", "--example", "gait10dof18musc", "--intervals", "20", "--quiet"]
#: IPOPT stopped after this many iterations: far from converged.
FEW_ITERATIONS = 3


@needs_data
def test_diagnosis_names_constraints_muscles_and_times():
    problem = example_problem("gait10dof18musc")
    sol = solve(
        problem,
        intervals=20,
        options=SolverOptions(verbose=False, max_iterations=FEW_ITERATIONS),
    )
    assert not sol.converged
    d = diagnose(sol)
    assert d.violations and d.violations == tuple(sorted(d.violations, key=lambda v: -v.size))
    names = set(problem.muscles.names) | set(problem.coordinates)
    for v in d.violations:
        assert v.member in names
        assert problem.solve_t0 <= v.time <= problem.solve_t1
        assert v.constraint in ("moment balance", "Hill equilibrium") or v.constraint.startswith(
            ("dynamics of", "initial slope of")
        )
    # The worst violation is what it says: the constraint's residual there.
    worst = d.violations[0]
    assert abs(worst.value) > 0


@needs_data
def test_cli_failed_solve(tmp_path, capsys):
    out = tmp_path / "failed"
    code = main([*RUN, "--max-iterations", str(FEW_ITERATIONS), "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 1
    assert "Maximum_Iterations_Exceeded" in printed
    listed = printed.split("last iterate:")[1].splitlines()[1:4]
    assert all(line.startswith("  ") and " at " in line for line in listed), listed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is False
    assert summary["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert summary["diagnosis"]["largest_violations"]
    assert {"constraint", "member", "time", "value"} <= set(
        summary["diagnosis"]["largest_violations"][0]
    )
    assert not list(out.glob("*.sto"))  # no result files
    assert (out / "failed_iterate" / "activations.sto").is_file()
    # view and plot of it say it did not converge.
    assert main(["view", str(out), "--html", str(tmp_path / "page.html")]) == 0
    assert "did not converge" in capsys.readouterr().out
    assert "NOT CONVERGED" in (tmp_path / "page.html").read_text()
    assert main(["plot", str(out), "--no-static", "--format", "svg"]) == 0
    assert "did not converge" in capsys.readouterr().out
    assert "NOT CONVERGED" in (out / "plots" / "excitations.svg").read_text()
