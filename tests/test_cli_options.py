"""Options refused before any work: each bad value gives one line naming the
option, what was given and what would be right, exit code 2, and no output
folder (mrsolve run/solve/static)."""

from __future__ import annotations

import pytest
from mrsolve.viz.cli import main
from shared_data import needs_data

RUN = ["run", "--example", "gait10dof18musc", "--quiet", "--intervals", "10"]

CASES = {
    "unknown example": (["run", "--example", "nope", "--quiet"], "example: 'nope'"),
    "zero intervals": ([*RUN, "--intervals", "0"], "intervals: 0"),
    "zero degree": ([*RUN, "--degree", "0"], "degree: 0"),
    "activation above 1": ([*RUN, "--min-activation", "2"], "activation bounds"),
    "linear solver not in this build": ([*RUN, "--linear-solver", "ma27"], "linear_solver"),
    "zero cutoff": ([*RUN, "--cutoff", "0"], "cutoff: 0.0"),
    "zero tolerance": ([*RUN, "--tolerance", "0"], "tolerance: 0.0"),
    "negative padding": ([*RUN, "--pad", "-1"], "pad: -1"),
    "negative weight": ([*RUN, "--weight", "-1"], "weight: -1.0"),
}


@needs_data
@pytest.mark.parametrize("case", list(CASES))
def test_refused_before_any_work(case, tmp_path, capsys):
    args, expected = CASES[case]
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("mrsolve run: error: ") and expected in err[0], err[0]
    assert not out.exists()


@needs_data
def test_window_of_no_length(tmp_path, capsys):
    from mrsolve.ocp.examples import example

    ex = example("gait10dof18musc")
    args = ["solve", "--model", str(ex.path("model")), "--ik", str(ex.path("ik"))]
    args += ["--loads", str(ex.path("loads")), "--coordinates", "knee_angle_r"]
    out = tmp_path / "out"
    assert main([*args, "--t0", "1", "--t1", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t1: 1.0" in err[0], err
    assert not out.exists()


def test_out_naming_a_file_is_refused(tmp_path, capsys):
    taken = tmp_path / "taken.txt"
    taken.write_text("mine")
    assert main([*RUN, "--out", str(taken)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a file" in err[0], err
    assert taken.read_text() == "mine"


@needs_data
def test_out_holding_other_files_is_not_overwritten(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me")
    assert main([*RUN, "--out", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not hold mrsolve results" in err[0], err
    assert (folder / "notes.txt").read_text() == "keep me"
