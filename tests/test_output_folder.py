"""A solve's output folder is replaced as a whole, its figures (``plots/``)
and verification included; one that also holds the user's own files is
refused rather than deleted with it (``ocp.output.check_output_folder``)."""

from __future__ import annotations

import pytest
from mrsolve.models.exceptions import DataFileError
from mrsolve.ocp.output import foreign_entries, write_solution
from mrsolve.ocp.solver import SolverOptions, solve
from shared_data import example_problem, needs_data

pytestmark = needs_data


@pytest.fixture(scope="module")
def solution():
    problem = example_problem("gait10dof18musc", ("hip_flexion_r", "knee_angle_r"))
    return solve(problem, intervals=20, options=SolverOptions(verbose=False))


def test_an_earlier_output_with_its_figures_is_replaced(solution, tmp_path):
    out = tmp_path / "solve"
    write_solution(out, solution)
    (out / "plots").mkdir()
    (out / "plots" / "excitations.png").write_bytes(b"png")
    (out / "verification.md").write_text("# verification\n")
    (out / ".DS_Store").write_bytes(b"")
    assert foreign_entries(out) == []
    write_solution(out, solution)
    assert not (out / "plots").exists() and not (out / "verification.md").exists()
    assert (out / "summary.json").is_file()


def test_the_users_own_files_are_not_deleted(solution, tmp_path, capsys):
    out = tmp_path / "solve"
    write_solution(out, solution)
    (out / "notes.txt").write_text("my notes\n")
    (out / "analysis").mkdir()
    assert foreign_entries(out) == ["analysis", "notes.txt"]
    with pytest.raises(DataFileError, match="holds an earlier output and analysis, notes.txt"):
        write_solution(out, solution)
    assert (out / "notes.txt").read_text() == "my notes\n"
    # ... and on the command line, before any work.
    from mrsolve.viz.cli import main

    argv = ["run", "--example", "gait10dof18musc", "--intervals", "20", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "which mrsolve did not write" in err and err.count("\n") == 1
    assert (out / "notes.txt").is_file() and (out / "analysis").is_dir()


def test_a_missing_table_is_named(solution, tmp_path):
    from mrsolve.ocp.output import read_result

    out = tmp_path / "solve"
    write_solution(out, solution)
    (out / "excitations.sto").unlink()
    with pytest.warns(UserWarning, match=r"no excitations.sto \(what uses it is left out\)"):
        result = read_result(out)
    assert "excitations" not in result.tables and "activations" in result.tables


def test_plot_static_refuses_a_dynamic_solve(solution, tmp_path, capsys):
    from mrsolve.viz.cli import main

    out = tmp_path / "solve"
    write_solution(out, solution)
    figures = tmp_path / "figures"
    assert main(["plot", str(out), "--static", str(out), "--out", str(figures)]) == 2
    err = capsys.readouterr().err
    assert "--static: holds a dynamic solve, not a static optimization" in err
    assert not figures.exists()
