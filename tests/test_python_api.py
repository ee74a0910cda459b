"""The Python API's entry points with input they cannot take: each refuses
it up front in one line naming the argument (OptionError, DataFileError, or
TypeError for a wrong type), and valid input of other Python or NumPy types
gives the same results as the plain one.

- ProblemSpec: relative paths made absolute when the spec is made; NumPy
  numbers as Python ones; a string for muscles is one name; objects where
  paths belong.
- build_problem, solve, static_optimization, write_solution, write_static,
  geometry_tables, inverse_dynamics_table: arguments of the wrong type; a
  motion of other files; times outside the data; a scalar time; bounds;
  guesses; IPOPT options; summary entries.
- run_from_markers: solve options checked before the first stage.
- inverse_kinematics' tolerance; MuscleParameters.fiber_width read-only.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from mrsolve.kinematics.pipeline import geometry_tables, inverse_dynamics_table, load_motion
from mrsolve.models.exceptions import DataFileError, OptionError
from mrsolve.ocp import (
    ProblemSpec,
    SolverOptions,
    build_problem,
    read_result,
    solve,
    static_optimization,
    write_solution,
    write_static,
)
from shared_data import DATA, needs_data

GAIT = DATA / "gait10dof18musc"
MODEL, MOTION, LOADS = "subject01.osim", "subject01_walk_IK.mot", "subject01_walk_grf.xml"
QUIET = SolverOptions(verbose=False)


def _spec(**changes) -> ProblemSpec:
    base = {
        "model": GAIT / MODEL,
        "motion": GAIT / MOTION,
        "coordinates": ("knee_angle_r",),
        "t0": 0.618,
        "t1": 1.0,
    }
    return ProblemSpec(**{**base, **changes})


@pytest.fixture(scope="module")
def problem():
    return build_problem(_spec())


@pytest.fixture(scope="module")
def solution(problem):
    return solve(problem, intervals=10, options=QUIET)


# ---- ProblemSpec --------------------------------------------------------------------


def test_spec_paths_are_absolute_when_made(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = ProblemSpec(
        model="m.osim", motion="sub/ik.mot", loads="grf.xml", coordinates="knee_angle_r"
    )
    monkeypatch.chdir("/")
    assert spec.model == str(tmp_path / "m.osim")
    assert spec.motion == str(tmp_path / "sub" / "ik.mot")
    assert spec.loads == str(tmp_path / "grf.xml")
    assert spec.id_file is None
    assert spec.with_(t0=0.1).model == spec.model  # made again: unchanged
    absolute = ProblemSpec(model="/a/m.osim", motion="/a/ik.mot", coordinates="knee")
    assert (absolute.model, absolute.motion) == ("/a/m.osim", "/a/ik.mot")


@needs_data
def test_relative_spec_written_from_another_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(GAIT)
    spec = ProblemSpec(model=MODEL, motion=MOTION, coordinates="knee_angle_r", t0=0.618, t1=1.0)
    sol = solve(build_problem(spec), intervals=10, options=QUIET)
    monkeypatch.chdir(tmp_path)
    write_solution("out", sol)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["problem"]["model"] == str((GAIT / MODEL).resolve())
    assert build_problem(read_result("out").spec()).n_muscles == sol.problem.n_muscles


def test_spec_takes_numpy_numbers_as_python_ones():
    spec = ProblemSpec(
        model="/m.osim",
        motion="/ik.mot",
        coordinates=("knee",),
        t0=np.float32(0.5),
        t1=np.float64(1.0),
        weight=np.float32(100),
        tau_a=np.float32(0.02),
        max_reserve=np.int64(100),
        pad_frames=np.int64(3),
        cutoff_hz=np.float32(6),
        averaged_cost=np.bool_(True),
    )
    d = spec.to_dict()
    for key in ("t0", "t1", "weight", "tau_a", "max_reserve", "cutoff_hz"):
        assert type(d[key]) is float, key
    assert type(d["pad_frames"]) is int and type(d["averaged_cost"]) is bool
    json.dumps(d)  # all JSON
    assert spec.t0 == float(np.float32(0.5))


def test_spec_refuses_a_number_that_is_none():
    with pytest.raises(OptionError, match="weight: 'heavy'"):
        _spec(weight="heavy")
    with pytest.raises(OptionError, match="pad: 2.5"):
        _spec(pad_frames=2.5)


def test_a_string_of_muscles_is_one_name():
    kw = {"model": "/m.osim", "motion": "/ik.mot"}
    assert ProblemSpec(**kw, coordinates="knee_angle_r").coordinates == ("knee_angle_r",)
    assert ProblemSpec(**kw, coordinates="knee", muscles="vasti_r").muscles == ("vasti_r",)
    # as for coordinates, a comma is part of the one name (no duplicate error)
    spec = ProblemSpec(**kw, coordinates="knee", muscles="soleus_r,gastroc_r")
    assert spec.muscles == ("soleus_r,gastroc_r",)


@needs_data
def test_spec_refuses_objects_where_paths_belong():
    motion = load_motion(GAIT / MODEL, GAIT / MOTION)
    with pytest.raises(TypeError, match="ProblemSpec model: expected a file path.*got Model"):
        _spec(model=motion.model)
    with pytest.raises(TypeError, match="ProblemSpec model: expected a file path.*NoneType"):
        _spec(model=None)
    with pytest.raises(TypeError, match="ProblemSpec motion: expected a file path.*got Motion"):
        _spec(motion=motion)
    with pytest.raises(TypeError, match="ProblemSpec loads: expected a file path"):
        _spec(loads=3)


# ---- build_problem -------------------------------------------------------------------


@needs_data
def test_build_problem_refuses_a_motion_of_other_files():
    spec = _spec()
    generic = load_motion(GAIT / "gait10dof18musc_generic.osim", GAIT / MOTION)
    with pytest.raises(DataFileError, match="model file of the motion given to build_problem"):
        build_problem(spec, generic)
    with pytest.raises(TypeError, match="build_problem.*expected a Motion, got str"):
        build_problem(spec, str(GAIT / MOTION))
    same = load_motion(GAIT / MODEL, GAIT / MOTION)
    np.testing.assert_array_equal(
        build_problem(spec, same).data.torque, build_problem(spec).data.torque
    )


@pytest.mark.parametrize("spec", ["x.osim", {"model": "x.osim"}])
def test_build_problem_refuses_what_is_no_spec(spec):
    with pytest.raises(TypeError, match=r"build_problem\(spec\): expected a ProblemSpec"):
        build_problem(spec)


# ---- solve ---------------------------------------------------------------------------


@needs_data
def test_solve_refuses_wrong_types(problem):
    with pytest.raises(TypeError, match=r"solve\(problem\): .*got ProblemSpec.*build_problem"):
        solve(problem.spec)
    with pytest.raises(TypeError, match=r"solve\(options=\.\.\.\): expected a SolverOptions"):
        solve(problem, intervals=10, options={"verbose": False})


@needs_data
def test_solve_refuses_a_guess_of_another_length(problem):
    with pytest.raises(OptionError, match=r"guess: 'an array of shape \(5,\)'.*shape \(\d+,\)"):
        solve(problem, intervals=10, guess=np.zeros(5), options=QUIET)


@needs_data
def test_a_guess_list_is_refused_in_a_short_line(problem):
    with pytest.raises(OptionError) as e:
        solve(problem, intervals=10, guess=[0.1] * 2000, options=QUIET)
    assert len(str(e.value)) < 200 and "list of 2000 values" in str(e.value)


@needs_data
def test_a_warm_start_from_a_solution_still_works(problem, solution):
    again = solve(problem, intervals=10, guess=solution.w, options=QUIET)
    assert again.converged


def test_solve_docstring_names_every_guess():
    from mrsolve.ocp.guess import GUESSES

    assert all(f"``{g}``" in solve.__doc__ for g in GUESSES)


def test_solver_options_refuse_unknown_ipopt_options():
    with pytest.raises(OptionError, match="extra: 'bad' is not allowed; expected the names of"):
        SolverOptions(extra={"bad": 1})
    with pytest.raises(OptionError, match=r"extra\['tol'\]"):
        SolverOptions(extra={"tol": "abc"})
    assert SolverOptions(extra={"mu_strategy": "adaptive"}).extra == {"mu_strategy": "adaptive"}


# ---- static optimization -------------------------------------------------------------


@needs_data
def test_static_optimization_takes_a_scalar_time(problem):
    one = static_optimization(problem, 0.7)
    array = static_optimization(problem, np.array([0.7]))
    assert one.times.shape == (1,)
    np.testing.assert_array_equal(one.activations, array.activations)
    np.testing.assert_array_equal(one.reserves, array.reserves)


@needs_data
def test_static_optimization_scalar_time_with_three_coordinates():
    p = build_problem(_spec(coordinates=("hip_flexion_r", "knee_angle_r", "ankle_angle_r")))
    one = static_optimization(p, 0.7)
    np.testing.assert_array_equal(
        one.activations, static_optimization(p, np.array([0.7])).activations
    )


@needs_data
@pytest.mark.parametrize("t", [[0.1], [2.4], [0.55, 0.3]])
def test_static_optimization_refuses_times_outside_the_data(problem, t):
    first, last = problem.data.times[0], problem.data.times[-1]
    with pytest.raises(OptionError, match=rf"times: .*{first:g} s to {last:g} s"):
        static_optimization(problem, np.array(t))


@needs_data
def test_static_optimization_checks_its_bounds(problem):
    with pytest.raises(OptionError, match="activation_bounds: .*min <= max"):
        static_optimization(problem, activation_bounds=(1.0, 0.0))
    with pytest.raises(OptionError, match="activation_bounds: .*within"):
        static_optimization(problem, activation_bounds=(-0.5, 1.0))
    times = problem.data.times[:3]
    as_array = static_optimization(problem, times, activation_bounds=np.array([0.0, 1.0]))
    as_tuple = static_optimization(problem, times, activation_bounds=(0.0, 1.0))
    np.testing.assert_array_equal(as_array.activations, as_tuple.activations)


@needs_data
def test_static_optimization_refuses_a_spec(problem):
    with pytest.raises(TypeError, match=r"static_optimization\(problem\): .*got ProblemSpec"):
        static_optimization(problem.spec)


# ---- writing -------------------------------------------------------------------------


@needs_data
def test_write_solution_refuses_extra_keys_of_the_summary(tmp_path, solution):
    with pytest.raises(OptionError, match="extra: 'converged, objective'"):
        write_solution(tmp_path / "out", solution, extra={"converged": True, "objective": 0.0})
    assert not (tmp_path / "out").exists()


@needs_data
def test_write_solution_writes_numpy_extra_entries(tmp_path, solution):
    extra = {"n": np.int64(3), "x": np.float32(0.5), "v": np.arange(2), "d": {"y": np.bool_(1)}}
    write_solution(tmp_path / "out", solution, extra=extra)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (summary["n"], summary["x"], summary["v"], summary["d"]) == (3, 0.5, [0, 1], {"y": True})
    with pytest.raises(OptionError, match=r"extra\['bad'\]"):
        write_solution(tmp_path / "out2", solution, extra={"bad": object()})


@needs_data
def test_writers_refuse_swapped_or_wrong_arguments(tmp_path, problem, solution):
    so = static_optimization(problem, problem.data.times[:3])
    with pytest.raises(TypeError, match="expected a Solution.*write_static"):
        write_solution(tmp_path / "a", so)
    with pytest.raises(TypeError, match="so: expected a StaticSolution.*MuscleRedundancyProblem"):
        write_static(tmp_path / "b", problem, so)
    with pytest.raises(TypeError, match="folder: expected a folder path"):
        write_solution(solution, tmp_path / "c")
    assert not any(tmp_path.iterdir())


# ---- kinematics ----------------------------------------------------------------------


@needs_data
def test_kinematics_functions_refuse_a_path_for_a_motion():
    with pytest.raises(TypeError, match=r"geometry_tables\(motion, \.\.\.\): expected a Motion"):
        geometry_tables(str(GAIT / MOTION))
    with pytest.raises(TypeError, match=r"inverse_dynamics_table\(motion, .*got PosixPath"):
        inverse_dynamics_table(GAIT / MOTION, GAIT / LOADS, 0.6, 0.7)


@needs_data
def test_a_reversed_window_names_the_python_arguments():
    motion = load_motion(GAIT / MODEL, GAIT / MOTION)
    with pytest.raises(DataFileError, match=r"t1 \(--t1\) 0.6 s is before t0 \(--t0\) 0.7 s"):
        geometry_tables(motion, 0.7, 0.6)
    with pytest.raises(DataFileError, match=r"t1 \(--t1\) 0.6 s is before t0 \(--t0\) 0.7 s"):
        inverse_dynamics_table(motion, GAIT / LOADS, 0.7, 0.6)


@pytest.mark.parametrize("tolerance", [-1, 0, "1e-6", float("nan"), None])
def test_inverse_kinematics_refuses_a_bad_tolerance(tolerance):
    from mrsolve.kinematics.inverse_kinematics import inverse_kinematics

    with pytest.raises(OptionError, match="tolerance: "):
        inverse_kinematics("no_model.osim", "no_markers.trc", tolerance=tolerance)


def test_fiber_width_is_read_only():
    from mrsolve.muscles import MuscleParameters

    p = MuscleParameters(("a", "b"), 1000.0, 0.1, 0.2, 0.1, 1.0)
    with pytest.raises(ValueError, match="read-only"):
        p.fiber_width[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        p.l_M0[0] = 1.0


# ---- batch and from-markers ------------------------------------------------------------


@needs_data
def test_batch_trials_take_numpy_numbers():
    from mrsolve.ocp.batch import make_trials

    defaults = {
        "model": str(GAIT / MODEL),
        "ik": str(GAIT / MOTION),
        "coordinates": ["knee_angle_r"],
    }
    entries = [
        {"name": "plain", "t0": 0.618, "t1": 1.0, "intervals": 20},
        {
            "name": "numpy",
            "t0": np.float64(0.618),
            "t1": np.float32(1.0),
            "intervals": np.int64(20),
        },
    ]
    plain, numpy = make_trials(entries, defaults)
    assert type(numpy).__name__ == "Trial", numpy
    assert numpy.settings.intervals == plain.settings.intervals == 20
    assert numpy.spec.t0 == plain.spec.t0


def test_marker_trial_takes_one_setup_as_a_string():
    from mrsolve.ocp.from_markers import MarkerTrial

    trial = MarkerTrial("x.xml", "m.trc", None, None, "ankle_angle_r")
    assert trial.scale_setups == ("x.xml",) and trial.coordinates == ("ankle_angle_r",)


@needs_data
@pytest.mark.parametrize(
    "bad, message",
    [
        ({"n_intervals": 20}, "solve option: 'n_intervals' is not allowed; expected one of"),
        ({"intervals": 0}, "intervals: 0"),
        ({"formulation": 7}, "formulation: 7"),
        ({"guess": "cold"}, "guess: 'cold'"),
        ({"transcription": "euler"}, "transcription: 'euler'"),
    ],
)
def test_run_from_markers_checks_solve_options_first(tmp_path, monkeypatch, bad, message):
    from mrsolve.ocp import from_markers

    def no_stage(*args, **kwargs):
        raise AssertionError("a stage ran before the solve options were checked")

    monkeypatch.setattr(from_markers, "scale_model", no_stage)
    g, r = DATA / "rajagopal2016", DATA / "rajagopal2016" / "setups"
    trial = from_markers.MarkerTrial(
        scale_setups=str(r / "scale_setup_walk_scaleOnly.xml"),
        markers=str(g / "motion_capture_walk.trc"),
        ik_setup=str(r / "ik_setup_walk.xml"),
        loads=str(g / "grf_walk.xml"),
        coordinates=("ankle_angle_r",),
        t0=0.4,
        t1=0.7,
    )
    with pytest.raises(OptionError, match=message):
        from_markers.run_from_markers(trial, tmp_path / "out", solve_options=bad)
    assert not (tmp_path / "out").exists()
    assert os.listdir(tmp_path) == []
