"""A static optimization that fails says why, in the problem's terms
(``mrsolve static`` and :func:`static_optimization`):

- reserves that the muscles leave more than their bound: exit 1, the
  coordinate, its bound [N m] and the frames printed, and in summary.json's
  ``diagnosis`` the reserve bound those frames need, which suffices (the
  same problem with it converges) and is needed (a little less fails);
- IPOPT's iteration limit (--max-iterations, which static optimization now
  honours, as --tolerance and --linear-solver): the diagnosis says so and
  that every frame can balance;
- a converged one has no diagnosis; option values that cannot be are
  refused before any work.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mrsolve.ocp.solver import SolverOptions
from mrsolve.ocp.static_optimization import MAX_ITERATIONS, static_optimization
from mrsolve.viz.cli import main
from shared_data import DATA, example_problem

GAIT = DATA / "gait10dof18musc"
GAIT2392 = DATA / "gait2392"
RIGHT = "hip_flexion_r,knee_angle_r,ankle_angle_r"
#: The simple model's right leg on a short window, its muscles held below 5 %
#: activation and its reserves at 1 N m: the ankle cannot balance.
WEAK = ("--t0", "0.7", "--t1", "1.0", "--bound", "activation=0.01,0.05", "--max-reserve", "1")
#: How far below the reserve bound it advises a bound must fail [-]: far
#: above the diagnosis' accuracy (1e-3 N m on tens of N m).
BELOW = 0.99

needs_gait = pytest.mark.skipif(not GAIT.is_dir(), reason="shared data not found")


def _static(out: Path, *extra: str, data: Path = GAIT, files=None) -> list[str]:
    model, ik, loads = files or (
        "subject01.osim",
        "subject01_walk_IK.mot",
        "subject01_walk_grf.xml",
    )
    argv = ["static", "--model", str(data / model), "--ik", str(data / ik)]
    argv += ["--loads", str(data / loads), "--coordinates", RIGHT]
    return [*argv, "--out", str(out), "--quiet", *extra]


def _run(capsys, argv: list[str], code: int) -> tuple[str, dict]:
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == code, captured
    assert "Traceback" not in captured.out + captured.err
    out = Path(argv[argv.index("--out") + 1])
    return captured.out, json.loads((out / "summary.json").read_text())


def _diagnosis_lines(stdout: str) -> list[str]:
    return [ln.strip() for ln in stdout.splitlines() if ln.startswith("  ")]


@needs_gait
def test_reserves_at_their_bound_are_named_with_the_bound_they_need(capsys, tmp_path):
    stdout, summary = _run(capsys, _static(tmp_path / "weak", *WEAK), 1)
    d = summary["diagnosis"]
    assert summary["converged"] is False
    worst = d["reserve_shortfalls"][0]
    assert worst["coordinate"] == "ankle_angle_r" and worst["side"] == "lower"
    assert worst["bound"] == -1.0 and worst["needed"] < -1.0
    assert set(d) >= {"reason", "failing_times", "advice", "largest_violations", "active_bounds"}
    assert d["largest_violations"][0]["member"] == "ankle_angle_r"
    first = d["active_bounds"][0]
    assert (first["variable"], first["bound"], first["units"]) == ("reserve", -1.0, "N m")
    # Every span's frames are among the failing ones.
    failing = np.array(d["failing_times"])
    for s in d["reserve_shortfalls"]:
        assert np.isclose(failing, s["start"]).any() and np.isclose(failing, s["end"]).any()
    lines = _diagnosis_lines(stdout)
    assert 1 <= len(lines) <= 3, stdout
    assert f"ankle_angle_r on its lower bound -1 N m from {worst['start']:.3f} s" in lines[1]
    assert f"to {worst['end']:.3f} s" in lines[1]
    assert "--max-reserve" in lines[2] and "inverse dynamics" in lines[2]
    # The bound it advises suffices, a little less does not.
    needed = d["needed_max_reserve"]
    advised = lines[2].split("at least ")[1].split(" N m")[0]
    assert float(advised) >= needed
    weak = [w for w in WEAK if w not in ("--max-reserve", "1")]
    _, ok = _run(capsys, _static(tmp_path / "ok", *weak, "--max-reserve", advised), 0)
    assert ok["converged"] is True and "diagnosis" not in ok
    less = str(BELOW * needed)
    _, short = _run(capsys, _static(tmp_path / "short", *weak, "--max-reserve", less), 1)
    assert short["diagnosis"]["reserve_shortfalls"]


@pytest.mark.skipif(not GAIT2392.is_dir(), reason="shared data not found")
def test_gait2392_knee_reserve(capsys, tmp_path):
    files = ("subject01_simbody.osim", "subject01_walk1_ik.mot", "subject01_walk1_grf.xml")
    window = ("--t0", "0.618", "--t1", "1.853")
    argv = _static(tmp_path / "out", *window, data=GAIT2392, files=files)
    stdout, summary = _run(capsys, argv, 1)
    knee = summary["diagnosis"]["reserve_shortfalls"][0]
    assert knee["coordinate"] == "knee_angle_r" and abs(knee["bound"]) == 150.0
    assert knee["start"] == pytest.approx(1.40, abs=0.01)
    assert knee["end"] == pytest.approx(1.52, abs=0.01)
    assert "knee_angle_r" in stdout and "1.400 s to 1.517 s" in stdout
    assert summary["diagnosis"]["needed_max_reserve"] > 150.0


@needs_gait
def test_max_iterations_stop_static_optimization(capsys, tmp_path):
    window = ("--t0", "0.7", "--t1", "1.0")
    stdout, summary = _run(capsys, _static(tmp_path / "out", *window, "--max-iterations", "1"), 1)
    assert summary["ipopt_status"] == "Maximum_Iterations_Exceeded"
    assert summary["iterations"] == 1
    d = summary["diagnosis"]
    assert d["failing_times"] == [] and d["reserve_shortfalls"] == []
    assert "iteration limit (1)" in d["reason"]
    assert "--max-iterations" in _diagnosis_lines(stdout)[-1]


@needs_gait
def test_static_options_of_the_python_api():
    problem = example_problem("gait10dof18musc")
    times = problem.data.times[20:30]
    default = static_optimization(problem, times)
    assert default.converged and default.diagnosis is None
    assert default.iterations < MAX_ITERATIONS
    stopped = static_optimization(problem, times, options=SolverOptions(max_iterations=2))
    assert (stopped.status, stopped.iterations) == ("Maximum_Iterations_Exceeded", 2)
    assert stopped.diagnosis.failing_times == ()
    loose = static_optimization(problem, times, options=SolverOptions(tolerance=1e-2))
    assert loose.converged and loose.iterations < default.iterations


@needs_gait
@pytest.mark.parametrize(
    "option, value", [("--tolerance", "0"), ("--max-iterations", "-1"), ("--linear-solver", "x")]
)
def test_impossible_solver_options_are_refused(capsys, tmp_path, option, value):
    out = tmp_path / "out"
    rc = main(_static(out, "--t0", "0.7", "--t1", "1.0", option, value))
    captured = capsys.readouterr()
    assert rc == 2, captured
    assert option.removeprefix("--").replace("-", "_") in captured.err
    assert not out.exists()
