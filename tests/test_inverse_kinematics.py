"""Marker inverse kinematics (:mod:`mrsolve.kinematics.inverse_kinematics`).

On the small leg of ``data/ik_leg.osim`` (clamped hip and knee, a locked
ankle, a coupled patella, SimmSpline knee translations), without shared data:

- the analytic derivatives (residual Jacobian, second-order Hessian term)
  against central differences, and the tabulated joint functions against
  the exact ones;
- a motion whose markers come from the model (zero residual) is recovered,
  with and without gaps in the markers, and a bound holds where the markers
  ask for more;
- coordinate tasks (default, manual, from file) and the objective's
  normalization, and everything together against OpenSim's
  InverseKinematicsTool run to accuracy 1e-10 (when OpenSim is installed).

On the shared data: gait10dof18musc against OpenSim 4.6's reference, and
Rajagopal 2016 against the shared ``ik_walk.mot`` (made with accuracy 1e-5)
and against OpenSim run to accuracy 1e-9 on a window.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from ik_data import (
    LEG,
    leg_motion,
    model_markers,
    needs_opensim,
    run_opensim_ik,
    write_setup,
    write_trc,
)
from mrsolve.kinematics.coupling_table import CouplingTable
from mrsolve.kinematics.ik_setup import IKSetup, read_ik_setup
from mrsolve.kinematics.ik_tracking import PoseMap
from mrsolve.kinematics.inverse_kinematics import (
    GRADIENT_TOLERANCE,
    _Problem,
    _problem,
    inverse_kinematics,
)
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import read_table, write_sto
from mrsolve.kinematics.trc import read_trc
from mrsolve.models.osim import read_osim
from shared_data import DATA, needs_data

# Central differences with step 1e-6 of functions of size ~1 (markers [m],
# joint angles [rad]) are good to ~1e-9; the analytic values must agree to
# this, relative to the largest entry.
FD_STEP = 1e-6
FD_TOL = 1e-6
# The tables reproduce the joint functions' values to ~1e-12 (cubic Hermite
# on 1e-3 steps, exact for SimmSpline pieces) and slopes to ~1e-5 (cells
# holding a knot); measured on the leg below 1e-13 and 2e-6.
TABLE_VALUE_TOL = 1e-9
TABLE_SLOPE_TOL = 1e-4
# A motion whose markers lie on the model is recovered to the solver's
# tolerance: gradient 1e-10 on a problem of curvature >= ~1e-3 leaves
# < 1e-7 rad (m) and marker errors of ~1e-9 m.
RECOVERY_Q_TOL = 1e-6
RECOVERY_MARKER_TOL = 1e-7
# OpenSim run with accuracy 1e-10 on the leg: the same optimum up to its
# convergence and 8-decimal printing; measured 3.1e-5 deg, 9e-9 m, marker
# errors within 7e-9 m. (At its default accuracy 1e-5 OpenSim is up to
# 1.7 deg away.)
LEG_OPENSIM_DEG_TOL = 2e-4
LEG_OPENSIM_M_TOL = 1e-7
LEG_OPENSIM_ERROR_TOL = 1e-7  # marker errors [m]


@pytest.fixture(scope="module")
def leg():
    return read_osim(LEG)


@pytest.fixture(scope="module")
def synthetic(leg, tmp_path_factory):
    """The leg's smooth motion and a .trc of its markers [mm]."""
    times, q = leg_motion(leg)
    names = [m.name for m in leg.markers]
    path = tmp_path_factory.mktemp("ik") / "markers.trc"
    write_trc(path, times, names, model_markers(leg, q))
    return times, q, path


def _build(model, markers, setup=None, t0=None, t1=None):
    return _problem(model, markers, setup or IKSetup(), t0, t1)[0]


# ---- derivatives -----------------------------------------------------------------------


def _random_x(problem, rng, n):
    lo = np.where(np.isfinite(problem.layout.lower), problem.layout.lower, -1.0)
    hi = np.where(np.isfinite(problem.layout.upper), problem.layout.upper, 1.0)
    return rng.uniform(lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo), (n, lo.size))


def _check_derivatives(problem, x, frames):
    evaluate = problem.evaluator(exact=True)
    r, jac, h2 = evaluate(x, frames, 2)
    n, nx = x.shape
    fd_jac = np.empty_like(jac)
    fd_hess = np.empty((n, nx, nx))
    for k in range(nx):
        dx = np.zeros(nx)
        dx[k] = FD_STEP
        rp, jp, _ = evaluate(x + dx, frames, 1)
        rm, jm, _ = evaluate(x - dx, frames, 1)
        fd_jac[:, :, k] = (rp - rm) / (2 * FD_STEP)
        gp = (rp[:, None, :] @ jp)[:, 0]
        gm = (rm[:, None, :] @ jm)[:, 0]
        fd_hess[:, :, k] = (gp - gm) / (2 * FD_STEP)
    assert np.abs(jac - fd_jac).max() <= FD_TOL * np.abs(jac).max()
    hess = jac.transpose(0, 2, 1) @ jac + h2
    assert np.abs(hess - fd_hess).max() <= FD_TOL * np.abs(hess).max()
    # The second-order term matters here: without it the check fails.
    assert np.abs(h2).max() > 100 * FD_TOL * np.abs(hess).max()


def test_derivatives_match_finite_differences(leg, synthetic):
    _, _, path = synthetic
    markers = read_trc(path)
    noisy = np.array(markers.positions) + np.random.default_rng(1).normal(0, 0.02, (51, 10, 3))
    problem = _build(leg, markers)
    problem = _Problem(
        problem.layout,
        problem.kin,
        problem.table,
        problem.names,
        noisy,  # residuals of centimetres, so that the second-order term counts
        problem.scale,
        problem.task_index,
        problem.task_scale,
        problem.task_target,
    )
    x = _random_x(problem, np.random.default_rng(0), 4)
    _check_derivatives(problem, x, np.array([0, 10, 20, 30]))


def test_coordinate_task_derivatives(leg, synthetic, tmp_path):
    """Tasks on a dependent (coupled) coordinate and a free one."""
    _, _, path = synthetic
    setup = read_ik_setup(
        write_setup(
            tmp_path / "setup.xml",
            {m.name: 1.0 for m in leg.markers},
            [
                {"name": "knee_beta", "weight": 0.5, "value_type": "manual_value", "value": 0.7},
                {"name": "hip_flexion", "weight": 2.0, "value_type": "default_value"},
            ],
        )
    )
    problem = _build(leg, read_trc(path), setup)
    x = _random_x(problem, np.random.default_rng(2), 3)
    _check_derivatives(problem, x, np.array([0, 5, 50]))


def test_coupling_table_matches_exact_functions(leg):
    skel = Skeleton.from_model(leg)
    table = CouplingTable.from_skeleton(skel)
    rng = np.random.default_rng(3)
    pin_coordinate = np.empty(skel.pin_model.nv, dtype=int)
    pin_coordinate[skel.q_index] = skel.coordinate_index
    for _ in range(200):
        q = np.array(
            [rng.uniform(*c.range) if c.clamped else rng.uniform(-1, 1) for c in leg.coordinates]
        )
        qp, d1, d2 = table.evaluate(q)
        conf = skel.configuration(q[None], np.ones((1, q.size)), np.zeros((1, q.size)))
        exact_d1 = conf.coupling[0, np.arange(qp.size), pin_coordinate]
        assert np.abs(qp - conf.q[0]).max() <= TABLE_VALUE_TOL
        assert np.abs(d1 - exact_d1).max() <= TABLE_SLOPE_TOL
        assert np.all(np.isfinite(d2))


def test_tracking_pose_matches_the_exact_evaluator(leg, synthetic):
    """The tracking pass's one-pose markers and Jacobian (table joint
    functions) are the exact evaluator's (checked against finite
    differences above), to the table's accuracy."""
    problem = _build(leg, read_trc(synthetic[2]))
    layout = problem.layout
    pose_map = PoseMap.build(layout.free, layout.fixed, layout.couplers, problem.table, problem.kin)
    frames = np.array([0, 5, 50])
    x = _random_x(problem, np.random.default_rng(4), frames.size)
    r, jac, _ = problem.evaluator(exact=True)(x, frames, 1)
    m = 3 * len(problem.names)
    for k, t in enumerate(frames):
        pose = pose_map(x[k])
        s = np.repeat(problem.scale[t], 3)
        observed = np.nan_to_num(problem.observed[t]).ravel()
        assert np.abs(s * (pose.p - observed) - r[k, :m]).max() <= TABLE_VALUE_TOL
        slope_tol = TABLE_SLOPE_TOL * np.abs(jac).max()
        assert np.abs(s[:, None] * pose.dp - jac[k, :m]).max() <= slope_tol


# ---- recovering known motions -----------------------------------------------------------


def test_recovers_a_motion_from_its_markers(leg, synthetic):
    times, q, path = synthetic
    seen = []
    result = inverse_kinematics(leg, path, progress=lambda k, n: seen.append((k, n)))
    assert seen == [(k + 1, times.size) for k in range(times.size)]
    assert result.converged.all() and result.gradient.max() <= GRADIENT_TOLERANCE
    np.testing.assert_allclose(result.times, times, atol=1e-9)
    assert np.abs(result.q - q).max() <= RECOVERY_Q_TOL
    assert result.max_error.max() <= RECOVERY_MARKER_TOL
    assert result.coordinate("ankle_angle") == pytest.approx(0.1, abs=0)  # locked
    (coupler,) = leg.couplers
    beta = coupler.scale_factor * coupler.function.value(result.coordinate("knee_angle"))
    np.testing.assert_allclose(result.coordinate("knee_beta"), beta, rtol=0, atol=1e-15)


def test_markers_missing_in_some_frames_are_left_out(leg, synthetic, tmp_path):
    times, q, _ = synthetic
    names = [m.name for m in leg.markers]
    positions = model_markers(leg, q)
    positions[5:9, names.index("TOE")] = np.nan
    positions[20, names.index("SACR")] = np.nan
    positions[20, names.index("THIGH_1")] = np.nan
    result = inverse_kinematics(leg, write_trc(tmp_path / "gaps.trc", times, names, positions))
    assert np.abs(result.q - q).max() <= RECOVERY_Q_TOL
    # OpenSim counts a missing marker as an error of 0 over all markers in use.
    assert result.squared_errors[20, names.index("SACR")] == 0
    np.testing.assert_allclose(
        result.rms_error, np.sqrt(result.total_squared_error / len(names)), rtol=1e-15
    )


def test_a_bound_holds(leg, tmp_path):
    """Markers of a knee bent backwards (-0.3 rad): the clamped knee stops at
    0 with its gradient pushing further."""
    times, q = leg_motion(leg, n=8)
    k = leg.coordinate_names.index("knee_angle")
    q[:, k] = -0.3
    (coupler,) = leg.couplers
    q[:, leg.coordinate_names.index("knee_beta")] = coupler.scale_factor * coupler.function.value(
        q[:, k]
    )
    names = [m.name for m in leg.markers]
    path = write_trc(tmp_path / "hyper.trc", times, names, model_markers(leg, q))
    result = inverse_kinematics(leg, path)
    assert np.all(result.coordinate("knee_angle") == 0.0)
    assert result.converged.all()
    assert result.max_error.min() > 1e-3  # the markers could not be reached


def test_time_range_picks_nearest_frames(leg, synthetic):
    times, _, path = synthetic
    result = inverse_kinematics(leg, path, t0=0.101, t1=0.5)
    np.testing.assert_allclose(result.times[[0, -1]], [times[5], times[25]], atol=1e-9)


# ---- coordinate tasks -----------------------------------------------------------------


def test_coordinate_task_targets(leg, synthetic, tmp_path):
    """A heavy task holds its coordinate at the target; the others follow
    the markers. Targets: the default value, a manual value [rad], a file
    (in degrees) through a natural quintic spline."""
    times, q, path = synthetic
    hip = leg.coordinate_names.index("hip_flexion")
    file_hip = 0.2 + 0.1 * times
    write_sto(
        tmp_path / "coords.mot",
        (times, ("hip_flexion",), np.degrees(file_hip)[:, None]),
        in_degrees=True,
    )
    heavy = 1e6
    for task, target in [
        ({"value_type": "default_value"}, np.zeros_like(times)),
        ({"value_type": "manual_value", "value": 0.45}, np.full_like(times, 0.45)),
        ({"value_type": "from_file"}, file_hip),
    ]:
        task = {"name": "hip_flexion", "weight": heavy, **task}
        setup = write_setup(
            tmp_path / "setup.xml",
            {m.name: 1.0 for m in leg.markers},
            [task],
            extra="<coordinate_file>coords.mot</coordinate_file>",
        )
        result = inverse_kinematics(leg, path, setup)
        assert np.abs(result.q[:, hip] - target).max() < 1e-6
        assert result.converged.all()
    assert np.abs(q[:, hip] - 0.45).max() > 0.1  # the markers wanted otherwise


# ---- against OpenSim ----------------------------------------------------------------------


@needs_opensim
def test_leg_matches_opensim(leg, synthetic, tmp_path):
    """Noisy markers with gaps, unequal weights, a weight-0 marker, a
    coordinate task on the coupled coordinate, a marker the .trc lacks, a
    time range: OpenSim's InverseKinematicsTool at accuracy 1e-10 and this
    module agree on every coordinate and every marker error."""
    times, q, _ = synthetic
    names = [m.name for m in leg.markers]
    positions = model_markers(leg, q) + np.random.default_rng(5).normal(0, 0.01, (51, 10, 3))
    positions[10:14, names.index("HEEL")] = np.nan
    trc = write_trc(tmp_path / "noisy.trc", times, names, positions)
    weights = {n: 1.0 + k for k, n in enumerate(names)}
    weights["SHANK_2"] = 0.0
    weights["NOT_IN_TRC"] = 3.0
    setup = write_setup(
        tmp_path / "setup.xml",
        weights,
        [{"name": "knee_beta", "weight": 0.01, "value_type": "manual_value", "value": 0.5}],
        time_range=(0.1, 0.8),
    )
    with pytest.warns(UserWarning, match="NOT_IN_TRC"):
        ours = inverse_kinematics(leg, trc, setup)
    done = run_opensim_ik(tmp_path / "opensim", LEG, trc, setup, accuracy=1e-10)
    theirs = read_table(done["motion"])
    np.testing.assert_allclose(theirs.times, ours.times, atol=1e-8)
    for c in leg.coordinates:
        v = theirs.column(c.name)
        if c.motion_type == "rotational":
            assert np.abs(np.degrees(ours.coordinate(c.name)) - v).max() <= LEG_OPENSIM_DEG_TOL
        else:  # translational [m], coupled [rad] (OpenSim writes it unconverted)
            assert np.abs(ours.coordinate(c.name) - v).max() <= LEG_OPENSIM_M_TOL
    errors = read_table(done["errors"])
    np.testing.assert_allclose(
        errors.column("marker_error_RMS"), ours.rms_error, atol=LEG_OPENSIM_ERROR_TOL
    )
    np.testing.assert_allclose(
        errors.column("marker_error_max"), ours.max_error, atol=LEG_OPENSIM_ERROR_TOL
    )
    np.testing.assert_allclose(
        errors.column("total_squared_error"), ours.total_squared_error, atol=LEG_OPENSIM_ERROR_TOL
    )


# ---- shared data ------------------------------------------------------------------------

# gait10dof18musc against OpenSim 4.6's reference (accuracy 1e-5): per
# coordinate RMS over the frames, the brief's bounds; measured 0.0104 deg and
# 0.009 mm (OpenSim's own convergence error).
GAIT_RMS_DEG_TOL = 0.02
GAIT_RMS_M_TOL = 1e-4
# Marker errors per frame [m]: measured RMS within 0.005 mm, max within
# 0.025 mm.
GAIT_MARKER_RMS_TOL = 1e-4
GAIT_MARKER_MAX_TOL = 1e-4
# OpenSim's objective is never below ours by more than rounding: we are at
# its optimum, or a better point of the same basin.
OBJECTIVE_REL_TOL = 1e-9
# Rajagopal 2016 against OpenSim run with accuracy 1e-9 (0 to 0.3 s): same
# optimum; measured 0.016 deg RMS at pro_sup (IPOPT's barrier keeps it
# 0.01 deg inside its bound), 2e-4 deg elsewhere.
RAJAGOPAL_TIGHT_DEG_TOL = 0.02
RAJAGOPAL_TIGHT_M_TOL = 1e-5
# ... and against the shared ik_walk.mot (accuracy 1e-5), for the legs,
# pelvis and back only: OpenSim stops with gradients ~1e-5, which leaves its
# leg angles ~0.2 deg RMS from the optimum (0.23 deg measured, knee); the
# arms' pronation sits tens of degrees off (see the module docstring of
# inverse_kinematics). Marker RMS per frame: measured within 0.46 mm.
RAJAGOPAL_LOOSE_DEG_TOL = 0.5
RAJAGOPAL_LOOSE_M_TOL = 1e-3
RAJAGOPAL_MARKER_RMS_TOL = 1e-3
ARMS = ("arm_", "elbow_", "pro_sup", "wrist_")


def _shared(model_folder, model, trc, setup, reference):
    folder = DATA / model_folder
    return (
        read_osim(folder / model),
        folder / trc,
        folder / setup,
        read_table(folder / reference),
        read_table(folder / reference.replace(".mot", "_marker_errors.sto")),
    )


def _objective(problem, model, table):
    """f at the coordinates of an OpenSim motion file."""
    q = np.empty((table.n_rows, len(model.coordinates)))
    for k, c in enumerate(model.coordinates):
        v = table.column(c.name)
        q[:, k] = np.radians(v) if c.motion_type == "rotational" else v
    r = problem.evaluator(exact=True)(q[:, problem.layout.free], None, 0)[0]
    return 0.5 * np.einsum("ij,ij->i", r, r)


def _rms(a):
    return float(np.sqrt(np.mean(np.square(a))))


def _compare(result, table, columns, deg_tol, m_tol):
    model = result.model
    for name in columns:
        c = model.coordinate(name)
        v = table.column(name)
        if c.motion_type == "rotational":
            assert _rms(np.degrees(result.coordinate(name)) - v) <= deg_tol, name
        elif c.motion_type == "coupled":  # in radians in OpenSim's files
            assert _rms(np.degrees(result.coordinate(name) - v)) <= deg_tol, name
        else:
            assert _rms(result.coordinate(name) - v) <= m_tol, name


@needs_data
def test_gait10dof18musc_matches_opensim_reference():
    model, trc, setup, ref, ref_errors = _shared(
        "gait10dof18musc",
        "subject01.osim",
        "subject01_walk.trc",
        "walk_Setup_IK.xml",
        "reference_opensim/ik_opensim46.mot",
    )
    result = inverse_kinematics(model, trc, setup)
    assert result.converged.all()
    np.testing.assert_allclose(result.times, ref.times, atol=1e-8)
    _compare(result, ref, model.coordinate_names, GAIT_RMS_DEG_TOL, GAIT_RMS_M_TOL)
    rms = ref_errors.column("marker_error_RMS")
    assert np.abs(result.rms_error - rms).max() <= GAIT_MARKER_RMS_TOL
    assert np.abs(result.max_error - ref_errors.column("marker_error_max")).max() <= (
        GAIT_MARKER_MAX_TOL
    )
    problem = _build(model, read_trc(trc), read_ik_setup(setup))
    assert np.all(result.objective <= _objective(problem, model, ref) * (1 + OBJECTIVE_REL_TOL))


@needs_data
def test_rajagopal_against_the_shared_reference():
    model, trc, setup, ref, ref_errors = _shared(
        "rajagopal2016",
        "subject_scaled_walk.osim",
        "motion_capture_walk.trc",
        "setups/ik_setup_walk.xml",
        "ik_walk.mot",
    )
    result = inverse_kinematics(model, trc, setup)
    assert result.converged.all()
    np.testing.assert_allclose(result.times, ref.times, atol=1e-8)
    problem = _build(model, read_trc(trc), read_ik_setup(setup))
    assert np.all(result.objective <= _objective(problem, model, ref) * (1 + OBJECTIVE_REL_TOL))
    body = [c for c in model.coordinate_names if not c.startswith(ARMS)]
    _compare(result, ref, body, RAJAGOPAL_LOOSE_DEG_TOL, RAJAGOPAL_LOOSE_M_TOL)
    rms = ref_errors.column("marker_error_RMS")
    assert np.abs(result.rms_error - rms).max() <= RAJAGOPAL_MARKER_RMS_TOL
    # OpenSim's quirk: the coupled knee_angle_r_beta (= knee_angle_r) is in
    # radians in a file whose header says degrees.
    beta, knee = ref.column("knee_angle_r_beta"), ref.column("knee_angle_r")
    assert np.abs(beta - np.radians(knee)).max() < 1e-7


@needs_data
@needs_opensim
def test_rajagopal_matches_opensim_solved_tightly(tmp_path):
    model, trc, setup, _, _ = _shared(
        "rajagopal2016",
        "subject_scaled_walk.osim",
        "motion_capture_walk.trc",
        "setups/ik_setup_walk.xml",
        "ik_walk.mot",
    )
    done = run_opensim_ik(tmp_path, model.source, trc, setup, accuracy=1e-9, t0=0.0, t1=0.3)
    theirs = read_table(done["motion"])
    ours = inverse_kinematics(model, trc, setup, t0=0.0, t1=0.3)
    np.testing.assert_allclose(ours.times, theirs.times, atol=1e-8)
    _compare(ours, theirs, model.coordinate_names, RAJAGOPAL_TIGHT_DEG_TOL, RAJAGOPAL_TIGHT_M_TOL)


@needs_data
def test_shared_setups_are_read():
    g = read_ik_setup(DATA / "gait10dof18musc" / "walk_Setup_IK.xml")
    assert len(g.marker_tasks) == 39 and not g.coordinate_tasks
    assert sum(t.apply for t in g.marker_tasks) == 31
    assert g.time_range == (0.0, 2.5) and g.accuracy == 1e-5
    assert math.isinf(g.constraint_weight) and g.report_errors
    # Relative to the setup's folder, as OpenSim reads them (this setup's
    # paths point outside the shared folder).
    assert g.model_file == DATA / "subject01.osim"
    assert g.marker_file == DATA / "ExperimentalData" / "subject01_walk.trc"
    assert g.output_motion_file == DATA / "gait10dof18musc" / "subject01_walk_IK.mot"
    r = read_ik_setup(DATA / "rajagopal2016" / "setups" / "ik_setup_walk.xml")
    assert r.name == "walk" and r.time_range == (0.0, 2.37)
    assert r.model_file == DATA / "rajagopal2016" / "subject_scaled_walk.osim"
    assert r.marker_file == DATA / "rajagopal2016" / "motion_capture_walk.trc"
    assert r.coordinate_file is None
    assert len(r.marker_tasks) == 49
    assert {t.name: t.weight for t in r.marker_tasks}["R.ASIS"] == 50


def test_no_warning_on_clean_input(leg, synthetic):
    _, _, path = synthetic
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inverse_kinematics(leg, path, t0=0, t1=0.1)
