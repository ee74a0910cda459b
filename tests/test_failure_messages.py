"""What `mrsolve solve` says when it refuses a problem or a solve fails:
reserves in N m and the --max-reserve that would do; a hint on --infeasible
only where that option would go on (checked by running it); one line of
advice by IPOPT's status, in summary.json too; padding that stops where the
loads do; a warning for a balanced coordinate no muscle spans; and no
--degree with the trapezoidal rule. Small meshes, short windows."""

from __future__ import annotations

import json

import pytest
from mrsolve.models.exceptions import DataFileError
from mrsolve.ocp.problem import ProblemSpec, build_problem
from mrsolve.ocp.solution import advice
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

GAIT = DATA / "gait10dof18musc"
GAIT2392 = DATA / "gait2392"
RIGHT = "hip_flexion_r,knee_angle_r,ankle_angle_r"


def _solve(out, *extra: str) -> list[str]:
    """A solve of the gait10dof18musc trial's right gait cycle."""
    argv = ["solve", "--model", str(GAIT / "subject01.osim")]
    argv += ["--ik", str(GAIT / "subject01_walk_IK.mot")]
    argv += ["--loads", str(GAIT / "subject01_walk_grf.xml"), "--t0", "0.618", "--t1", "1.853"]
    if "--coordinates" not in extra:
        argv += ["--coordinates", RIGHT]
    if "--intervals" not in extra:
        argv += ["--intervals", "10"]
    return [*argv, "--quiet", "--out", str(out), *extra]


def _error(capsys, argv: list[str]) -> str:
    """Run `argv`: exit 2 with one error line (warnings aside); the line."""
    code = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("warning:")]
    assert code == 2 and len(lines) == 1, err
    return lines[0]


# ---- refusals before solving: reserves in N m, hints that hold ----------------------


#: The lumbar torque of the trial, which no leg muscle spans: at most 35.2 N m.
LUMBAR = ("--coordinates", f"{RIGHT},lumbar_extension", "--max-reserve", "2")


@needs_data
def test_reserve_refusal_in_newton_meters_with_the_reserve_hint(capsys, tmp_path):
    line = _error(capsys, _solve(tmp_path / "a", *LUMBAR, "--infeasible", "error"))
    assert "lumbar_extension: reserve of at most 2 N m cannot hold" in line, line
    assert "needs --max-reserve >= 35.2 N m" in line, line
    assert "would go on" not in line and "leave reserves as they are" in line, line
    # As said: relax and drop refuse it alike, and 35.2 N m is within reach.
    for mode in ("relax", "drop"):
        again = _error(capsys, _solve(tmp_path / mode, *LUMBAR, "--infeasible", mode))
        assert "needs --max-reserve >= 35.2 N m" in again, again
    code = main(_solve(tmp_path / "b", *LUMBAR[:2], "--max-reserve", "35.2"))
    capsys.readouterr()
    assert code != 2


#: Fiber length bounds that some muscles' lengths cannot keep to (formulation 4).
TIGHT = ("--formulation", "4", "--bound", "fiber_length=0.8,1.2")


@needs_data
def test_muscle_refusal_hint_holds(capsys, tmp_path):
    line = _error(capsys, _solve(tmp_path / "a", *TIGHT, "--infeasible", "error"))
    assert "fiber_length lower bound 0.8 cannot hold" in line, line
    assert line.endswith("; --infeasible relax or drop would go on"), line
    for mode in ("relax", "drop"):
        code = main(_solve(tmp_path / mode, *TIGHT, "--infeasible", mode))
        capsys.readouterr()
        assert code in (0, 1), mode


# ---- failed solves: reserves in N m, advice by status -------------------------------


@needs_data
def test_reserves_on_their_bounds_in_newton_meters_and_advice(capsys, tmp_path):
    # The vasti cannot flex the knee: its reserve of 5 N m does what it can.
    out = tmp_path / "failed"
    argv = _solve(out, "--coordinates", "knee_angle_r", "--muscles", "vasti_r")
    code = main([*argv, "--max-reserve", "5"])
    printed = capsys.readouterr().out
    assert code == 1
    assert "Infeasible_Problem_Detected" in printed
    assert "reserve of knee_angle_r on its lower bound -5 N m from" in printed, printed
    expected = "raise --max-reserve (it was 5 N m; the reserve of knee_angle_r sits on its bound)"
    assert f"advice: {expected}" in printed, printed
    diagnosis = json.loads((out / "summary.json").read_text())["diagnosis"]
    assert diagnosis["advice"] == expected
    (reserve,) = [b for b in diagnosis["active_bounds"] if b["variable"] == "reserve"]
    assert reserve["bound"] == -5.0 and reserve["units"] == "N m"


@needs_data
@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        (("--max-iterations", "3"), "raise --max-iterations (it was 3)"),
        (
            ("--formulation", "1", "--transcription", "trapezoidal", "--intervals", "50"),
            "formulations 1 and 2 often fail from the arbitrary guess (the paper's finding): "
            "try --formulation 3 or 4, or --guess hot",
        ),
    ],
    ids=["iterations", "formulation 1"],
)
def test_failed_solve_advice(capsys, tmp_path, extra, expected):
    out = tmp_path / "failed"
    code = main(_solve(out, *extra))
    printed = capsys.readouterr().out
    assert code == 1
    assert f"advice: {expected}\n" in printed, printed
    assert json.loads((out / "summary.json").read_text())["diagnosis"]["advice"] == expected


def test_advice_only_where_it_helps():
    assert advice("Restoration_Failed", 3, "arbitrary", 40) is None
    assert advice("Restoration_Failed", 1, "hot", 40) is None
    assert advice("Infeasible_Problem_Detected", 3, "arbitrary", 40) is None
    assert advice("Infeasible_Problem_Detected", 2, "paper", 40).startswith("formulations 1 and 2")
    two = advice("Infeasible_Problem_Detected", 4, "hot", 9, ("hip_flexion_r", "knee_angle_r"), 10)
    assert two == (
        "raise --max-reserve (it was 10 N m; the reserves of hip_flexion_r, knee_angle_r sit "
        "on their bounds)"
    )


# ---- the window: padding within the loads ----------------------------------------------


def _gait2392(t0: float, t1: float, pad: int = 5) -> ProblemSpec:
    return ProblemSpec(
        model=str(GAIT2392 / "subject01_simbody.osim"),
        motion=str(GAIT2392 / "subject01_walk1_ik.mot"),
        loads=str(GAIT2392 / "subject01_walk1_grf.xml"),
        coordinates=("hip_flexion_r", "knee_angle_r", "ankle_angle_r"),
        t0=t0,
        t1=t1,
        pad_frames=pad,
    )


@needs_data
def test_padding_stops_where_the_loads_end():
    # The loads end at 2.5 s, the motion later: the window ends at the
    # loads' end, its start keeps its 5 frames.
    times = build_problem(_gait2392(2.0, 2.5)).data.times
    assert times[-1] == pytest.approx(2.5)
    assert times[0] == pytest.approx(2.0 - 5 * (times[1] - times[0]))
    # A window beyond the loads is still refused.
    with pytest.raises(DataFileError, match="loads are needed"):
        build_problem(_gait2392(2.0, 2.6, pad=0))


# ---- coordinates no muscle spans -------------------------------------------------------


@needs_data
def test_coordinate_no_muscle_spans_is_named(recwarn):
    from mrsolve.ocp.examples import example

    spec = example("gait10dof18musc").spec(coordinates=("pelvis_tilt", "knee_angle_r"))
    with pytest.warns(UserWarning, match="no muscle spans pelvis_tilt") as found:
        problem = build_problem(spec)
    assert "its reserve carries all of its torque" in str(found[-1].message)
    assert problem.coordinates == ("pelvis_tilt", "knee_angle_r")
    recwarn.clear()
    build_problem(example("gait10dof18musc").spec(coordinates=("knee_angle_r",)))
    assert not [w for w in recwarn if "spans" in str(w.message)]


# ---- --degree with the trapezoidal rule -----------------------------------------------


RUN = ["run", "--example", "gait10dof18musc", "--quiet", "--intervals", "10"]


@needs_data
@pytest.mark.parametrize("degree", ["5", "3"])
def test_degree_with_trapezoidal_is_refused(capsys, tmp_path, degree):
    out = tmp_path / "out"
    line = _error(
        capsys, [*RUN, "--transcription", "trapezoidal", "--degree", degree, "--out", str(out)]
    )
    assert line.startswith(f"mrsolve run: error: degree: {degree}"), line
    assert "--transcription trapezoidal" in line
    assert not out.exists()


@needs_data
def test_trapezoidal_without_degree_and_lgr_with_one(capsys, tmp_path):
    assert main([*RUN, "--transcription", "trapezoidal", "--out", str(tmp_path / "t")]) == 0
    assert main([*RUN, "--degree", "2", "--out", str(tmp_path / "l")]) == 0
    capsys.readouterr()
    summary = json.loads((tmp_path / "l" / "summary.json").read_text())
    assert summary["degree"] == 2
