"""The files inverse kinematics writes (:mod:`mrsolve.kinematics.ik_output`),
laid out as OpenSim 4.6 writes them: checked against the shared reference
files' headers and against OpenSim's own output for the small leg."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ik_data import LEG, leg_motion, model_markers, needs_opensim, run_opensim_ik, write_trc
from mrsolve.kinematics.ik_output import opensim_coordinate_order, write_ik_results
from mrsolve.kinematics.inverse_kinematics import inverse_kinematics
from mrsolve.kinematics.storage import read_table
from mrsolve.models.osim import read_osim
from shared_data import DATA, needs_data

# Values are printed "%16.8f": read back they differ by up to 5e-9.
PRINTED_TOL = 5e-9


@pytest.fixture(scope="module")
def leg_run(tmp_path_factory):
    leg = read_osim(LEG)
    times, q = leg_motion(leg, n=21)
    names = [m.name for m in leg.markers]
    positions = model_markers(leg, q) + np.random.default_rng(7).normal(0, 0.005, (21, 10, 3))
    positions[3, names.index("TOE")] = np.nan
    folder = tmp_path_factory.mktemp("ik_output")
    trc = write_trc(folder / "markers.trc", times, names, positions)
    result = inverse_kinematics(leg, trc)
    paths = write_ik_results(folder / "out", result, "leg_ik.mot", marker_locations=True)
    return leg, trc, result, paths


def _header(path) -> str:
    return path.read_text().split("endheader")[0]


def test_files_and_their_names(leg_run):
    _, _, _, paths = leg_run
    assert [p.name for p in paths] == [
        "leg_ik.mot",
        "leg_ik_marker_errors.sto",
        "leg_ik_marker_errors_by_marker.sto",
        "leg_ik_model_marker_locations.sto",
    ]


def test_motion_layout(leg_run):
    leg, _, result, paths = leg_run
    motion = read_table(paths[0])
    # OpenSim's CoordinateSet order: joints as in the file (the ankle before
    # the patella), not mrsolve's tree order (patella before ankle).
    assert motion.labels == (
        "pelvis_tilt",
        "pelvis_list",
        "pelvis_tx",
        "pelvis_ty",
        "hip_flexion",
        "knee_angle",
        "ankle_angle",
        "knee_beta",
    )
    assert leg.coordinate_names.index("knee_beta") < leg.coordinate_names.index("ankle_angle")
    assert motion.in_degrees
    for name in motion.labels:
        expect = result.coordinate(name)
        if leg.coordinate(name).motion_type == "rotational":
            expect = np.degrees(expect)  # coupled knee_beta stays in radians
        assert np.abs(motion.column(name) - expect).max() <= PRINTED_TOL
    first = paths[0].read_text().split("endheader\n")[1].split("\n")[1]
    assert first.split("\t")[0] == "      0.00000000" and len(first.split("\t")[1]) == 16


def test_marker_error_files(leg_run):
    _, _, result, paths = leg_run
    errors, by_marker = read_table(paths[1]), read_table(paths[2])
    assert errors.labels == ("total_squared_error", "marker_error_RMS", "marker_error_max")
    assert np.abs(errors.column("marker_error_RMS") - result.rms_error).max() <= PRINTED_TOL
    assert by_marker.labels == result.marker_names
    # The worst marker is the column holding marker_error_max.
    worst = [by_marker.labels[k] for k in np.argmax(by_marker.data, axis=1)]
    assert worst == list(result.worst_marker)
    assert np.abs(by_marker.data.max(axis=1) - errors.column("marker_error_max")).max() <= (
        2 * PRINTED_TOL
    )
    assert by_marker.column("TOE")[3] == 0.0  # missing: OpenSim's zero
    locations = read_table(paths[3])
    assert locations.labels[:3] == ("ASIS_R_tx", "ASIS_R_ty", "ASIS_R_tz")
    assert np.abs(locations.data - result.model_markers.reshape(21, -1)).max() <= PRINTED_TOL


@needs_opensim
def test_same_layout_as_opensim(leg_run, tmp_path):
    _, trc, _, paths = leg_run
    done = run_opensim_ik(tmp_path, LEG, trc, accuracy=1e-10)
    ours, theirs = paths[0], tmp_path / "ik.mot"
    assert _header(ours) == _header(theirs)
    assert read_table(ours).labels == read_table(theirs).labels
    assert _header(paths[1]) == _header(tmp_path / done["errors"].split("/")[-1])


@needs_data
@pytest.mark.parametrize(
    "folder, model, trc, setup, reference",
    [
        (
            "gait10dof18musc",
            "subject01.osim",
            "subject01_walk.trc",
            "walk_Setup_IK.xml",
            "reference_opensim/ik_opensim46.mot",
        ),
        (
            "rajagopal2016",
            "subject_scaled_walk.osim",
            "motion_capture_walk.trc",
            "setups/ik_setup_walk.xml",
            "ik_walk.mot",
        ),
    ],
)
def test_shared_references_layout(folder, model, trc, setup, reference, tmp_path):
    """Our files of the first frames against the shared references: the
    same headers (but nRows) and columns."""
    base = DATA / folder
    result = inverse_kinematics(base / model, base / trc, base / setup, t0=0.0, t1=0.05)
    paths = write_ik_results(tmp_path, result, "ik.mot")
    ref = base / reference
    errors = ref.parent / ref.name.replace(".mot", "_marker_errors.sto")
    n, k = read_table(ref).n_rows, result.times.size
    for ours, theirs in [(paths[0], ref), (paths[1], errors)]:
        assert _header(ours) == _header(theirs).replace(f"nRows={n}", f"nRows={k}")
        assert read_table(ours).labels == read_table(theirs).labels
    assert opensim_coordinate_order(result.model) == read_table(ref).labels


@pytest.mark.parametrize(
    "model", ["gait10dof18musc/subject01.osim", "rajagopal2016/subject_scaled_walk.osim"]
)
def test_coordinate_order_from_the_parsed_model_is_the_files(model):
    """The joint order kept while parsing gives the order read again from
    the file (what a model from a conversion falls back to)."""
    parsed = read_osim(DATA / model)
    in_tree_order = tuple(j.name for j in parsed.joints)
    assert sorted(parsed.joints_in_file) == sorted(in_tree_order)
    assert parsed.joints_in_file != in_tree_order  # so the order matters here
    assert opensim_coordinate_order(parsed) == opensim_coordinate_order(
        dataclasses.replace(parsed, joints_in_file=())
    )
