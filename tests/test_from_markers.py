"""From raw motion capture in one command (issue 14 req. 4).

``mrsolve run --example rajagopal2016 --from-markers`` scales the generic
model with OpenSim's two setups (scaling on static_walk_1, marker placement
on static_walk_2), runs inverse kinematics of the walking trial, inverse
dynamics with its loads, and solves the right leg's problem: each stage's
output in its own folder, each stage's time in summary.json, the solution's
summary rebuilding its problem from the stage files. The right leg's joint
angles stay within PLACEMENT_TOL of OpenSim's IK (ik_walk.mot): the
remaining difference is the marker placement (OpenSim stops its static-pose
solve short of the optimum, up to 24 mm in marker positions; with OpenSim's
own scaled model mrsolve's IK is within 0.25 degrees RMS, test_inverse_kinematics).

The same for files given one by one (``mrsolve from-markers``), and bad
input: a missing .trc gives one line, exit code 2 and no output.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mrsolve.kinematics.storage import read_table
from mrsolve.ocp.output import problem_from_summary, read_result
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

pytestmark = needs_data

#: Right-leg joint angles of the chain against OpenSim's IK, RMS over the
#: trial [deg] (marker placement differs, see the module docstring).
PLACEMENT_TOL = 2.0
RIGHT_LEG = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r")


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    out = tmp_path_factory.mktemp("chain") / "out"
    rc = main(["run", "--example", "rajagopal2016", "--from-markers", "--out", str(out), "--quiet"])
    return rc, out


def test_stages_and_their_folders(chain):
    rc, out = chain
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [s["stage"] for s in summary["stages"]] == ["scale", "ik", "id", "solve"]
    assert all(s["seconds"] > 0 for s in summary["stages"])
    assert (out / "scale" / "model_scaled.osim").is_file()
    assert (out / "ik" / "ik.mot").is_file() and (out / "ik" / "ik_marker_errors.sto").is_file()
    assert (out / "id" / "inverse_dynamics.sto").is_file()
    result = read_result(out / "solve")
    assert result.summary["converged"]
    problem = problem_from_summary(result.summary)
    assert problem.spec.model == str((out / "scale" / "model_scaled.osim").resolve())
    assert problem.n_muscles == len(result.summary["muscles"])


def test_joint_angles_close_to_opensims(chain):
    _, out = chain
    mine = read_table(out / "ik" / "ik.mot")
    opensim = read_table(DATA / "rajagopal2016" / "ik_walk.mot")
    for name in RIGHT_LEG:
        d = mine.column(name) - opensim.column(name)
        assert np.sqrt(np.mean(d**2)) < PLACEMENT_TOL, name


def test_own_files_and_bad_input(tmp_path, capsys):
    folder = DATA / "rajagopal2016"
    argv = [
        "from-markers",
        "--scale-setup", str(folder / "setups" / "scale_setup_walk_scaleOnly.xml"),
        "--markers", str(tmp_path / "missing.trc"),
        "--ik-setup", str(folder / "setups" / "ik_setup_walk.xml"),
        "--loads", str(folder / "grf_walk.xml"),
        "--coordinates", "knee_angle_r,ankle_angle_r",
        "--t0", "0.268",
        "--t1", "1.412",
        "--out", str(tmp_path / "out"),
        "--quiet",
    ]  # fmt: skip
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2
    errors = [line for line in captured.err.splitlines() if not line.startswith("warning: ")]
    assert len(errors) == 1 and "missing.trc" in errors[0], captured.err
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == []  # no work folder left behind


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("--coordinates", "knee_flexion_r"), "coordinates: 'knee_flexion_r' is not allowed"),
        (("--muscles", "vasint_r,foo_r"), "muscles: 'foo_r' is not allowed"),
        (("--t1", "6"), "t1: 6.0 is not allowed; expected a time the motion covers: 0 to 2.37 s"),
        (("--t0", "1.5"), "t1: 1.412 is not allowed; expected a time after t0 = 1.5 s"),
    ],
)
def test_options_the_last_stage_refuses_are_refused_first(tmp_path, capsys, change, message):
    # Refused before scaling, with the user's files named (not the stages'
    # files in the work folder, which is gone by then).
    folder = DATA / "rajagopal2016"
    options = {
        "--scale-setup": str(folder / "setups" / "scale_setup_walk_scaleOnly.xml"),
        "--markers": str(folder / "motion_capture_walk.trc"),
        "--ik-setup": str(folder / "setups" / "ik_setup_walk.xml"),
        "--loads": str(folder / "grf_walk.xml"),
        "--coordinates": "knee_angle_r,ankle_angle_r",
        "--t0": "0.268",
        "--t1": "1.412",
        "--out": str(tmp_path / "out"),
    }
    options[change[0]] = change[1]
    argv = ["from-markers", "--quiet", *[x for item in options.items() for x in item]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mrsolve from-markers: error: ") and "\n" not in err, err
    assert message in err and ".work." not in err
    if change[0] in ("--coordinates", "--muscles"):
        assert "Rajagopal2016.osim" in err
    assert [p.name for p in tmp_path.iterdir()] == []


def test_an_output_folder_that_cannot_be_made(tmp_path, capsys):
    (tmp_path / "a_file").write_text("")
    argv = ["run", "--example", "rajagopal2016", "--from-markers", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "a_file" / "out")]) == 2
    err = capsys.readouterr().err.strip()
    expected = f"{tmp_path / 'a_file'}: is a file; give a folder for the output"
    assert err == f"mrsolve run: error: {expected}"
