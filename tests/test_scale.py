"""Scaling (OpenSim's ScaleTool) against what OpenSim 4.6 made of the
Rajagopal 2016 walking subject (``rajagopal2016/``):

* ``setups/scale_setup_walk_scaleOnly.xml`` on ``Rajagopal2016.osim``
  (measurement-based and manual scale factors, mass distribution preserved,
  the subject's mass) against ``scaled_only_walk.osim``: scale factors,
  masses, inertias, mass centres, joint frames and functions, path points,
  wrap surfaces, markers, optimal fiber and tendon slack lengths;
* ``setups/scale_setup_walk.xml`` (marker placement on
  ``static_walk_2.trc``) on that result against ``subject_scaled_walk.osim``;
* l_MT along ``ik_walk.mot`` of mrsolve's models against OpenSim's (both
  through mrsolve's path geometry).

OpenSim writes no scale factors with more than 6 digits (its scale set
file); the ones it applied are read off the scaled model's mesh
``scale_factors`` (printed with 17 digits): generic mesh scale times the
body's factors.

Marker placement: OpenSim's MarkerPlacer stops its static-pose inverse
kinematics at the assembler's default accuracy (1e-4), mrsolve solves it to
the optimum, so markers placed by mrsolve's own pose are compared with
OpenSim's only through OpenSim's pose (``scale_output_walk.mot``, the
``static_pose`` option), and the pose itself is checked to be the better
optimum; ``test_scale_opensim.py`` compares with OpenSim solved tightly.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from mrsolve.kinematics.motion import coordinate_values
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry
from mrsolve.kinematics.scale_setup import read_scale_setup
from mrsolve.kinematics.scaling import scale_model, static_pose_from_file
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import read_table
from mrsolve.models.model import MovingPathPoint
from mrsolve.models.osim import parse_xml, read_osim
from mrsolve.models.osim_writer import write_osim
from mrsolve.viz.cli import main
from scale_data import PLACEMENT, RAJ, SCALE_ONLY, SETUPS, STATIC_POSE, placement_objective
from shared_data import needs_data

pytestmark = needs_data


# The requirements (measured figures in the comments).
FACTOR_TOL = 1e-6  # scale factors [-]; measured 2.2e-16
MASS_TOL = 1e-6  # body masses [kg]; measured 0 (the same operations)
LENGTH_TOL = 1e-6  # lM0, lTs and l_MT [m]; measured 4e-16 (lM0, lTs), 1e-15 (l_MT)
MARKER_TOL = 1e-4  # marker locations [m]; measured 1.1e-8 (OpenSim's pose, 8 decimals)
# Everything else OpenSim scales is a product of the generic value and the
# factors, computed in double by the same formulas and printed with 17
# digits: agreement to rounding, a few ulps of values below 3 [m, kg m^2].
ROUNDING_TOL = 1e-12
# The static pose OpenSim writes has 8 decimals [rad or m].
POSE_DECIMALS_TOL = 1e-8
# The objective (~1e-4 m^2) summed in another order [m^2].
OBJECTIVE_ROUNDING = 1e-15


@pytest.fixture(scope="module")
def scaled():
    return scale_model(SCALE_ONLY)


@pytest.fixture(scope="module")
def opensim_scaled():
    return read_osim(RAJ / "scaled_only_walk.osim")


@pytest.fixture(scope="module")
def opensim_subject():
    return read_osim(RAJ / "subject_scaled_walk.osim")


@pytest.fixture(scope="module")
def scaled_file(scaled, tmp_path_factory):
    return write_osim(scaled.document, tmp_path_factory.mktemp("scaled") / "scaled_only.osim")


@pytest.fixture(scope="module")
def placed(scaled_file):
    """mrsolve's placement on mrsolve's scaled model, at OpenSim's pose."""
    return scale_model(PLACEMENT, scaled_file, static_pose=STATIC_POSE)


def _by_name(items):
    return {x.name: x for x in items}


def _transform(t) -> np.ndarray:
    return np.concatenate([t.rotation.ravel(), t.translation])


# ---- the setup ------------------------------------------------------------------------


def test_setup_reader_reads_what_opensim_reads():
    s = read_scale_setup(SCALE_ONLY)
    assert s.name == "subject_scale_walk_scaleOnly" and s.mass == 85.0668
    assert s.model_file == RAJ / "Rajagopal2016.osim"
    assert s.marker_set_file == SETUPS / "markerset_walk_preScale.xml"
    sc = s.scaler
    assert sc.apply and sc.scaling_order == ("manualScale", "measurements")
    assert [m.name for m in sc.measurements] == [
        "PelvisX", "PelvisY", "PelvisZ", "footX", "footY", "footZ"
    ]  # fmt: skip
    assert sc.measurements[1].pairs[0] == ("L.ASIS", "L_HJC")
    assert [(b.body, b.axes) for b in sc.measurements[4].bodies][:2] == [
        ("talus_l", (1,)),
        ("talus_r", (1,)),
    ]
    assert len(sc.manual_scales) == 13
    assert sc.manual_scales[6].segment == "torso"
    assert sc.manual_scales[6].factors == (1.21013, 1.17781, 1.21013)
    assert sc.marker_file == RAJ / "static_walk_1.trc" and sc.time_range == (0.0, 0.3)
    assert sc.preserve_mass_distribution and not s.placer.apply
    p = read_scale_setup(PLACEMENT).placer
    assert p.apply and p.marker_file == RAJ / "static_walk_2.trc" and p.time_range == (0.0, 0.1)
    assert len(p.marker_tasks) == 65 and p.max_marker_movement == -1.0
    assert not read_scale_setup(PLACEMENT).scaler.apply


# ---- scaling ---------------------------------------------------------------------------


def _mesh_scales(path) -> dict[str, np.ndarray]:
    out = {}
    for b in parse_xml(path).findall("Model/BodySet/objects/Body"):
        meshes = b.findall("attached_geometry/Mesh")
        out[b.get("name")] = np.array([m.findtext("scale_factors").split() for m in meshes], float)
    return out


def test_scale_factors_match_opensims(scaled):
    generic = _mesh_scales(RAJ / "Rajagopal2016.osim")
    applied = _mesh_scales(RAJ / "scaled_only_walk.osim")
    assert set(scaled.factors) == {"ground", *applied}
    err = 0.0
    for body, meshes in applied.items():
        assert meshes.size, f"{body} has no mesh to read its factors from"
        err = max(err, np.abs(generic[body] * scaled.factors[body] - meshes).max())
    print(f"scale factors: largest difference {err:.2e}")
    assert err < FACTOR_TOL
    # The measurements set what the manual scales do not (the setup's order).
    assert scaled.factors["torso"].tolist() == [1.21013, 1.17781, 1.21013]
    assert np.all(scaled.factors["talus_r"] == [m.factor for m in scaled.measurements[3:]])
    np.testing.assert_array_equal(scaled.factors["ground"], 1.0)


def test_masses_and_inertias_match_opensims(scaled, opensim_scaled):
    ours, ref = _by_name(scaled.model.bodies), _by_name(opensim_scaled.bodies)
    assert ours.keys() == ref.keys()
    mass = max(abs(ours[b].mass - ref[b].mass) for b in ref)
    inertia = max(np.abs(ours[b].inertia - ref[b].inertia).max() for b in ref)
    com = max(np.abs(ours[b].mass_center - ref[b].mass_center).max() for b in ref)
    print(f"mass {mass:.2e} kg, inertia {inertia:.2e} kg m^2, mass centre {com:.2e} m")
    assert mass < MASS_TOL
    assert inertia < ROUNDING_TOL and com < ROUNDING_TOL
    assert abs(sum(b.mass for b in scaled.model.bodies) - 85.0668) < MASS_TOL


def test_joints_match_opensims(scaled, opensim_scaled):
    ours, ref = _by_name(scaled.model.joints), _by_name(opensim_scaled.joints)
    err = max(
        max(
            np.abs(_transform(ours[j].parent_offset) - _transform(ref[j].parent_offset)).max(),
            np.abs(_transform(ours[j].child_offset) - _transform(ref[j].child_offset)).max(),
        )
        for j in ref
    )
    # The knees' spline translations, multiplied: body poses over random poses.
    q = np.random.default_rng(14).uniform(-0.4, 0.4, (20, len(scaled.model.coordinates)))
    fa = body_kinematics(Skeleton.from_model(scaled.model), q, jacobians=False)
    fb = body_kinematics(Skeleton.from_model(opensim_scaled), q, jacobians=False)
    poses = max(np.abs(fa.origins - fb.origins).max(), np.abs(fa.rotations - fb.rotations).max())
    print(f"joint frames {err:.2e} m, body poses {poses:.2e}")
    assert err < ROUNDING_TOL and poses < ROUNDING_TOL


def test_path_points_and_wrap_surfaces_match_opensims(scaled, opensim_scaled):
    ours = _by_name(scaled.model.muscles)
    points = 0.0
    for m in opensim_scaled.muscles:
        for p, r in zip(ours[m.name].path, m.path, strict=True):
            assert type(p) is type(r) and p.body == r.body
            if isinstance(r, MovingPathPoint):
                x = np.linspace(-1.0, 1.0, 9)
                for fp, fr in zip(p.functions, r.functions, strict=True):
                    points = max(points, np.abs(fp.value(x) - fr.value(x)).max())
            else:
                points = max(points, np.abs(p.location - r.location).max())
    wraps = _by_name(scaled.model.wrap_objects)
    surfaces = max(
        max(
            abs(wraps[w.name].radius - w.radius),
            abs(wraps[w.name].length - w.length),
            np.abs(_transform(wraps[w.name].frame) - _transform(w.frame)).max(),
        )
        for w in opensim_scaled.wrap_objects
    )
    print(f"path points {points:.2e} m, wrap surfaces {surfaces:.2e} m")
    assert len(scaled.model.wrap_objects) == 40
    assert points < ROUNDING_TOL and surfaces < ROUNDING_TOL


def test_markers_match_opensims(scaled, opensim_scaled):
    ours = _by_name(scaled.model.markers)
    assert [m.name for m in scaled.model.markers] == [m.name for m in opensim_scaled.markers]
    err = max(np.abs(ours[m.name].location - m.location).max() for m in opensim_scaled.markers)
    assert all(ours[m.name].body == m.body for m in opensim_scaled.markers)
    print(f"markers {err:.2e} m")
    assert err < MARKER_TOL and err < ROUNDING_TOL


def test_muscle_lengths_match_opensims(scaled, opensim_scaled):
    ours = _by_name(scaled.model.muscles)
    fiber = max(
        abs(ours[m.name].optimal_fiber_length - m.optimal_fiber_length)
        for m in opensim_scaled.muscles
    )
    slack = max(
        abs(ours[m.name].tendon_slack_length - m.tendon_slack_length)
        for m in opensim_scaled.muscles
    )
    generic = _by_name(read_osim(RAJ / "Rajagopal2016.osim").muscles)
    changed = sum(ours[m].optimal_fiber_length != generic[m].optimal_fiber_length for m in generic)
    rigid = [m for m in generic.values() if m.ignore_tendon_compliance]
    print(f"lM0 {fiber:.2e} m, lTs {slack:.2e} m ({changed} changed)")
    assert fiber < LENGTH_TOL and slack < LENGTH_TOL
    # Rigid tendons are scaled too (Millard2012EquilibriumMuscle::extendPostScale).
    assert len(rigid) == 34 and changed == len(generic) == 80
    assert len(scaled.length_ratios) == 80


def _lengths_along_ik(model):
    q = coordinate_values(model, read_table(RAJ / "ik_walk.mot"))
    return path_geometry(Skeleton.from_model(model), q).length


def test_lmt_along_the_walk_matches_opensims_models(
    scaled, placed, opensim_scaled, opensim_subject
):
    for ours, ref in ((scaled.model, opensim_scaled), (placed.model, opensim_subject)):
        assert ours.muscle_names == ref.muscle_names
        err = np.abs(_lengths_along_ik(ours) - _lengths_along_ik(ref)).max()
        print(f"l_MT along ik_walk.mot: {err:.2e} m")
        assert err < LENGTH_TOL


def test_the_written_model_reads_back_and_keeps_the_rest(scaled, scaled_file):
    back = read_osim(scaled_file)
    assert back.name == "subject_scale_walk_scaleOnly"
    for a, b in zip(back.bodies, scaled.model.bodies, strict=True):
        assert a.name == b.name and a.mass == b.mass
        np.testing.assert_array_equal(a.inertia, b.inertia)
    for a, b in zip(back.muscles, scaled.model.muscles, strict=True):
        assert a.optimal_fiber_length == b.optimal_fiber_length
        assert a.tendon_slack_length == b.tendon_slack_length
    text = scaled_file.read_text()
    # The generic file's comments and untouched values stay as they were.
    assert "<!--3 Axes for rotations are listed first.-->" in text
    assert "<fiber_damping>0.10000000000000001</fiber_damping>" in text
    opensims = (RAJ / "scaled_only_walk.osim").read_text().count("<MultiplierFunction")
    assert text.count("<MultiplierFunction") == opensims == 27


# ---- marker placement -------------------------------------------------------------------


def test_placement_at_opensims_pose_matches_opensims_markers(placed, opensim_subject):
    ours = _by_name(placed.model.markers)
    assert [m.name for m in placed.model.markers] == [m.name for m in opensim_subject.markers]
    err = max(np.linalg.norm(ours[m.name].location - m.location) for m in opensim_subject.markers)
    print(f"placed markers: {err:.2e} m ({len(placed.placement.moved)} moved)")
    assert err < MARKER_TOL
    assert len(placed.placement.moved) == 28 and len(placed.placement.removed) == 90
    muscles = _by_name(placed.model.muscles)
    assert all(
        abs(muscles[m.name].tendon_slack_length - m.tendon_slack_length) < LENGTH_TOL
        for m in opensim_subject.muscles
    )


def test_static_pose_file_reads_as_opensim_wrote_it(opensim_scaled):
    q = static_pose_from_file(opensim_scaled, STATIC_POSE)
    names = opensim_scaled.coordinate_names
    assert abs(q[names.index("pelvis_ty")] - 0.98379542) < POSE_DECIMALS_TOL
    assert abs(q[names.index("knee_angle_r_beta")] - q[names.index("knee_angle_r")]) < 1e-15


def test_own_static_pose_is_a_better_optimum_than_opensims(opensim_scaled, opensim_subject):
    result = scale_model(PLACEMENT, RAJ / "scaled_only_walk.osim")
    pose = result.placement.pose
    assert pose.converged.all()
    assert set(pose.marker_names) <= {
        t.name for t in read_scale_setup(PLACEMENT).placer.marker_tasks
    }
    # opensim_scaled has the markers where the pose was solved.
    ours = placement_objective(opensim_scaled, pose.q[0])
    theirs = placement_objective(opensim_scaled, static_pose_from_file(opensim_scaled, STATIC_POSE))
    moved = _by_name(result.model.markers)
    far = max(np.linalg.norm(moved[m.name].location - m.location) for m in opensim_subject.markers)
    print(
        f"static pose objective {ours:.4e} m^2 (OpenSim's {theirs:.4e}); markers up to {far:.4f} m"
    )
    assert abs(ours - pose.objective[0]) < OBJECTIVE_ROUNDING
    assert ours < 0.9 * theirs


def test_placed_document_is_opensim_4(placed, tmp_path):
    path = write_osim(placed.document, tmp_path / "subject.osim")
    root = ET.parse(path).getroot()
    assert root.get("Version") == "40000"
    markers = root.findall("Model/MarkerSet/objects/Marker")
    assert len(markers) == 41
    assert all(m.findtext("socket_parent_frame").startswith("/bodyset/") for m in markers)


def test_the_command_places_markers_at_a_given_pose(scaled_file, placed, tmp_path, capsys):
    out = tmp_path / "subject.osim"
    args = ["--model", str(scaled_file), "--setup", str(PLACEMENT), "--out", str(out)]
    assert main(["scale", *args, "--static-pose", str(STATIC_POSE)]) == 0
    shown = capsys.readouterr().out
    assert "markers: 28 moved, 90 dropped" in shown and "static pose:" not in shown
    written = _by_name(read_osim(out).markers)
    for m in placed.model.markers:
        np.testing.assert_array_equal(written[m.name].location, m.location)


def test_an_ik_motion_gives_a_static_pose(opensim_subject):
    motion = read_table(RAJ / "ik_walk.mot")
    q = static_pose_from_file(opensim_subject, RAJ / "ik_walk.mot")
    np.testing.assert_array_equal(q, coordinate_values(opensim_subject, motion)[0])
