"""``mrsolve convert`` and the conversion read back
(:func:`mrsolve.models.conversion_reader.read_conversion`).

* The muscle file holds the wrap objects, PathWraps and couplers of the
  model (rajagopal2016: 40 cylinders, 46 PathWraps, 2 couplers; the
  hand-written ``tests/data/wrapping.osim``: every wrap type, quadrants, a
  range, an inactive object, a spline coupler).
* Read back, the model is the `.osim` model: every coordinate, muscle,
  PathWrap, marker, wrap object and coupler equal; the same URDF joints
  (names, links, origins to rounding).
* The same geometry, within :data:`ROUND_TRIP_TOL`: body poses and
  path_geometry's lengths and moment arms (manifold and partial) on
  rajagopal2016 (ik_walk.mot, 40 frames), gait10dof18musc, arm26 (poses;
  paths once ellipsoid wrapping is there) and wrapping.osim.
* Bad or incompatible conversion files: one ModelFileError line naming the
  file and the entry.
"""

from __future__ import annotations

import json
import re
import warnings
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from mrsolve.kinematics.couplers import dependent_values
from mrsolve.kinematics.motion import coordinate_values
from mrsolve.kinematics.muscle_paths import body_kinematics, path_geometry
from mrsolve.kinematics.skeleton import Skeleton
from mrsolve.kinematics.storage import read_table
from mrsolve.models.chain import urdf_joints
from mrsolve.models.conversion_reader import read_conversion
from mrsolve.models.convert import FORMAT_VERSION, convert
from mrsolve.models.exceptions import ModelFileError
from mrsolve.models.functions import Constant, LinearFunction, SimmSpline
from mrsolve.models.model import (
    Body,
    Coordinate,
    Joint,
    Model,
    Muscle,
    PathPoint,
    PathWrap,
    Transform,
    TransformAxis,
    WrapCylinder,
    frozen_array,
)
from mrsolve.models.osim import read_osim
from mrsolve.viz.cli import main
from shared_data import DATA, needs_data

# The figure: the converted model gives the original's geometry to
# 1e-12 m. What it reads back differs only by rounding of the URDF's rpy
# angles (17 digits) and of constant axes rebuilt from origins: about 1e-15
# m on the models here, so 1e-12 leaves three orders of magnitude to spare.
ROUND_TRIP_TOL = 1e-12
# Origins of the URDF joints of the read-back model against the original's
# (4x4 matrices, entries in [-] and [m]): rounding of rpy and axis-angle.
ORIGIN_TOL = 1e-14

WRAPPING = Path(__file__).parent / "data" / "wrapping.osim"
MODELS = {
    "rajagopal2016": ("rajagopal2016/subject_scaled_walk.osim", "rajagopal2016/ik_walk.mot"),
    "gait10dof18musc": ("gait10dof18musc/subject01.osim", "gait10dof18musc/subject01_walk_IK.mot"),
    "arm26": ("arm26/arm26.osim", "arm26/arm26_InverseKinematics.mot"),
}


def _axis(kind: str, axis, coordinate: str | None, function) -> TransformAxis:
    return TransformAxis(kind, frozen_array(axis), coordinate, function)


def _odd_joints() -> Model:
    """Two CustomJoints with constant axes between moving ones, which the
    shared models do not have: "hip" turns by a constant 0.3 rad about x
    between its moving rotations and moves by a constant 0.05 m between its
    moving translations; "knee" has a zero and a 0.2 rad constant rotation
    before its moving one and a constant translation on either side of its
    moving one (so the origin between them both moves and turns). A muscle
    spans both over a cylinder on the thigh."""
    spline = SimmSpline((-1.0, 0.0, 0.5, 1.5), (0.0, 0.01, 0.03, 0.02))
    hip = Joint(
        "hip",
        "CustomJoint",
        "ground",
        "thigh",
        Transform.from_xyz((0.0, 1.0, 0.1), (0.1, 0.2, 0.3)),
        Transform.from_xyz((0.01, 0.02, 0.0), (0.0, -0.1, 0.05)),
        (
            _axis("rotation", (0, 0, 1), "hip_flexion", LinearFunction(1.0, 0.0)),
            _axis("rotation", (1, 0, 0), None, Constant(0.3)),
            _axis("rotation", (0, 1, 0), "hip_rotation", LinearFunction(1.0, 0.0)),
            _axis("translation", (1, 0, 0), "hip_flexion", spline),
            _axis("translation", (0, 1, 0), None, Constant(0.05)),
            _axis("translation", (0, 0, 1), "hip_rotation", LinearFunction(0.02, 0.0)),
        ),
        ("hip_flexion", "hip_rotation"),
    )
    knee = Joint(
        "knee",
        "CustomJoint",
        "thigh",
        "shank",
        Transform.from_xyz((0.0, -0.4, 0.0), (0.0, 0.0, 0.0)),
        Transform(),
        (
            _axis("rotation", (1, 0, 0), None, Constant(0.0)),
            _axis("rotation", (0, 1, 0), None, Constant(0.2)),
            _axis("rotation", (0, 0, 1), "knee_angle", LinearFunction(-1.0, 0.0)),
            _axis("translation", (1, 0, 0), None, Constant(0.003)),
            _axis("translation", (0, 1, 0), "knee_angle", spline),
            _axis("translation", (0, 0, 1), None, Constant(-0.004)),
        ),
        ("knee_angle",),
    )
    coordinates = tuple(
        Coordinate(name, joint, "rotational", 0.0, (-2.0, 2.0))
        for name, joint in (("hip_flexion", "hip"), ("hip_rotation", "hip"), ("knee_angle", "knee"))
    )
    inertia = frozen_array(np.diag([0.1, 0.02, 0.1]))
    bodies = (
        Body("ground", 0.0, frozen_array(np.zeros(3)), frozen_array(np.zeros((3, 3)))),
        Body("thigh", 8.0, frozen_array([0.0, -0.2, 0.0]), inertia),
        Body("shank", 3.0, frozen_array([0.0, -0.2, 0.0]), inertia),
    )
    path = (
        PathPoint("origin", "ground", frozen_array([0.05, 1.1, 0.1])),
        PathPoint("middle", "thigh", frozen_array([0.04, -0.2, 0.0])),
        PathPoint("insertion", "shank", frozen_array([0.03, -0.1, 0.01])),
    )
    roll = WrapCylinder(
        "roll",
        "thigh",
        Transform.from_xyz((0.0, -0.4, 0.0), (0.1, 0.0, 0.0)),
        "all",
        True,
        0.03,
        0.2,
    )
    muscle = Muscle(
        "biarticular",
        "Thelen2003Muscle",
        1000.0,
        0.1,
        0.3,
        0.1,
        10.0,
        0.015,
        0.06,
        path,
        wraps=(PathWrap("biarticular_roll", "roll"),),
    )
    return Model(
        "odd_joints",
        "odd_joints (built in tests/test_convert.py)",
        40000,
        frozen_array([0.0, -9.81, 0.0]),
        bodies,
        (hip, knee),
        coordinates,
        (muscle,),
        wrap_objects=(roll,),
    )


@cache
def _converted(name: str, folder: str):
    """(original model, read-back model, conversion) of model `name`,
    converted into `folder`."""
    if name == "odd_joints":
        original = _odd_joints()
        return original, *_read_back(original, Path(folder) / name)
    osim = WRAPPING if name == "wrapping" else DATA / MODELS[name][0]
    return read_osim(osim), *_read_back(osim, Path(folder) / name)


def _read_back(model, out: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # missing meshes
        c = convert(model, out)
    return read_conversion(c.urdf, c.muscles), c


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("conversions"))


def _poses(model, name: str, frames: int = 40) -> np.ndarray:
    """`frames` poses of the model's motion, spread over it; for
    wrapping.osim, shoulder and elbow swept with the cap coupled; for
    odd_joints, every coordinate swept."""
    if name == "odd_joints":
        return np.linspace(-1.0, 1.2, frames)[:, None] * np.array([1.0, -0.7, 1.3])
    if name == "wrapping":
        q = np.zeros((frames, len(model.coordinates)))
        q[:, 0] = np.linspace(-1.2, 1.2, frames)
        q[:, 1] = np.linspace(-0.15, 2.35, frames)
        return dependent_values(model, q)
    q = coordinate_values(model, read_table(DATA / MODELS[name][1]))
    return q[np.linspace(0, q.shape[0] - 1, frames).round().astype(int)]


LOCAL = ("wrapping", "odd_joints")


def _needs(name: str) -> list:
    return [needs_data] if name not in LOCAL else []


# Body poses need no wrap algorithm: arm26 takes part.
ALL = [pytest.param(n, marks=[] if n in LOCAL else [needs_data]) for n in (*MODELS, *LOCAL)]


# ---- the muscle file ----------------------------------------------------------------


@needs_data
def test_muscle_file_holds_wraps_and_couplers(folder):
    _, _, c = _converted("rajagopal2016", folder)
    doc = json.loads(c.muscles.read_text())
    assert doc["format_version"] == FORMAT_VERSION == 2
    kinds = {w["type"] for w in doc["wrap_objects"]}
    assert len(doc["wrap_objects"]) == 40 and kinds == {"WrapCylinder"}
    assert sum(len(m["wraps"]) for m in doc["muscles"]) == 46
    assert {k["dependent"] for k in doc["couplers"]} == {"knee_angle_r_beta", "knee_angle_l_beta"}
    assert sum(m["ignore_tendon_compliance"] for m in doc["muscles"]) == 34
    psoas = next(m for m in doc["muscles"] if m["name"] == "psoas_r")
    assert psoas["wraps"] == [
        {"name": psoas["wraps"][0]["name"], "wrap_object": "PS_at_brim_r", "method": "hybrid"}
        | {"range": [2, 3]}
    ]


def test_muscle_file_of_every_wrap_type(folder):
    _, _, c = _converted("wrapping", folder)
    doc = json.loads(c.muscles.read_text())
    by_name = {w["name"]: w for w in doc["wrap_objects"]}
    assert by_name["elbow_roll"]["quadrant"] == "-x"
    assert by_name["inactive_roll"]["active"] is False
    assert set(by_name["ring"]) >= {"inner_radius", "outer_radius"}
    assert len(by_name["forearm_egg"]["dimensions"]) == 3
    assert {w["type"] for w in doc["wrap_objects"]} == {
        "WrapCylinder",
        "WrapSphere",
        "WrapEllipsoid",
        "WrapTorus",
    }
    (coupler,) = doc["couplers"]
    assert coupler["function"]["type"] == "SimmSpline" and coupler["scale_factor"] == 0.8


# ---- the model read back --------------------------------------------------------------


def _fields(obj) -> dict:
    """Dataclass fields, arrays and functions as comparable values."""
    out = {}
    for k, v in vars(obj).items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif hasattr(v, "to_dict"):
            v = v.to_dict()
        elif isinstance(v, tuple):
            v = tuple(x.to_dict() if hasattr(x, "to_dict") else x for x in v)
        elif hasattr(v, "matrix"):
            v = v.matrix().tolist()
        out[k] = v
    return out


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=_needs(n)) for n in ("rajagopal2016", *LOCAL)]
)
def test_read_back_model_is_the_original(folder, name):
    original, back, c = _converted(name, folder)
    assert back.name == original.name and back.source == str(c.muscles)
    assert back.body_names == original.body_names
    assert back.coordinates == original.coordinates
    assert [_fields(w) for w in back.wrap_objects] == [_fields(w) for w in original.wrap_objects]
    assert [type(w) for w in back.wrap_objects] == [type(w) for w in original.wrap_objects]
    assert [_fields(k) for k in back.couplers] == [_fields(k) for k in original.couplers]
    assert [_fields(mk) for mk in back.markers] == [_fields(mk) for mk in original.markers]
    for m0, m1 in zip(original.muscles, back.muscles, strict=True):
        assert {k: v for k, v in _fields(m1).items() if k != "path"} == {
            k: v for k, v in _fields(m0).items() if k != "path"
        }
        assert [(type(p), _fields(p)) for p in m1.path] == [(type(p), _fields(p)) for p in m0.path]
    for b0, b1 in zip(original.bodies, back.bodies, strict=True):
        assert b1.mass == b0.mass
        if b0.mass > 0:
            np.testing.assert_array_equal(b1.mass_center, b0.mass_center)
            np.testing.assert_allclose(b1.inertia, b0.inertia, rtol=0, atol=1e-18)
    j0, j1 = urdf_joints(original), urdf_joints(back)
    assert [(u.name, u.type, u.parent, u.child, u.coordinate) for u in j1] == [
        (u.name, u.type, u.parent, u.child, u.coordinate) for u in j0
    ]
    for u0, u1 in zip(j0, j1, strict=True):
        np.testing.assert_allclose(u1.origin.matrix(), u0.origin.matrix(), rtol=0, atol=ORIGIN_TOL)
        np.testing.assert_array_equal(u1.axis, u0.axis)


@pytest.mark.parametrize("name", ALL)
def test_round_trip_body_poses(folder, name):
    original, back, _ = _converted(name, folder)
    q = _poses(original, name)
    f0 = body_kinematics(Skeleton.from_model(original), q)
    f1 = body_kinematics(Skeleton.from_model(back), q)
    np.testing.assert_allclose(f1.origins, f0.origins, rtol=0, atol=ROUND_TRIP_TOL)
    np.testing.assert_allclose(f1.rotations, f0.rotations, rtol=0, atol=ROUND_TRIP_TOL)
    np.testing.assert_allclose(f1.jacobians, f0.jacobians, rtol=0, atol=ROUND_TRIP_TOL)


@pytest.mark.parametrize("name", [pytest.param(n, marks=_needs(n)) for n in (*MODELS, *LOCAL)])
def test_round_trip_path_geometry(folder, name):
    original, back, _ = _converted(name, folder)
    q = _poses(original, name)
    muscles = original.muscle_names
    g0 = path_geometry(Skeleton.from_model(original), q, muscles=muscles)
    g1 = path_geometry(Skeleton.from_model(back), q, muscles=muscles)
    wrapped = sum(bool(original.muscle(m).wraps) for m in muscles)
    engaged = sum(bool(st.wraps.any()) for st in g0.wrap_states.values())
    assert engaged > 0 or name == "gait10dof18musc"  # paths do go over surfaces
    assert np.ptp(g0.length, axis=0).max() > 0.01  # the paths do change
    np.testing.assert_allclose(g1.length, g0.length, rtol=0, atol=ROUND_TRIP_TOL)
    np.testing.assert_allclose(g1.moment_arm, g0.moment_arm, rtol=0, atol=ROUND_TRIP_TOL)
    np.testing.assert_allclose(
        g1.partial_moment_arm, g0.partial_moment_arm, rtol=0, atol=ROUND_TRIP_TOL
    )
    err = max(np.abs(g1.length - g0.length).max(), np.abs(g1.moment_arm - g0.moment_arm).max())
    print(
        f"\n{name}: {len(muscles)} muscles ({wrapped} wrapped), {q.shape[0]} frames: "
        f"max |l_MT, r error| {err:.2g} m, {engaged} over their surfaces at some frame"
    )


# ---- bad conversion files ------------------------------------------------------------


def _edit(path: Path, change) -> None:
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


def _entry(doc: dict, key: str, name: str) -> dict:
    return next(e for e in doc[key] if e["name"] == name)


def _muscle_wrap(doc: dict) -> dict:
    return _entry(doc, "muscles", "over_roll")["wraps"][0]


JSON_CASES = {
    "old_format": (
        lambda d: d.update(format_version=1),
        ("format_version", "reads format 2", "mrsolve convert"),
    ),
    "missing_key": (
        lambda d: _entry(d, "muscles", "over_roll").pop("tendon_slack_length"),
        ("muscle 'over_roll'", "missing 'tendon_slack_length'"),
    ),
    "unknown_wrap_object": (
        lambda d: _muscle_wrap(d).update(wrap_object="no_roll"),
        ("muscle 'over_roll' PathWrap", "wrap object 'no_roll' is not in the model"),
    ),
    "bad_method": (
        lambda d: _muscle_wrap(d).update(method="spiral"),
        ("PathWrap", "method 'spiral'; expected hybrid, midpoint, axial"),
    ),
    "bad_quadrant": (
        lambda d: _entry(d, "wrap_objects", "elbow_roll").update(quadrant="+w"),
        ("wrap object 'elbow_roll'", "quadrant '+w'"),
    ),
    "unknown_wrap_type": (
        lambda d: _entry(d, "wrap_objects", "elbow_roll").update(type="WrapCone"),
        ("wrap object 'elbow_roll'", "type 'WrapCone'; expected WrapCylinder"),
    ),
    "negative_radius": (
        lambda d: _entry(d, "wrap_objects", "elbow_ball").update(radius=-0.01),
        ("wrap object 'elbow_ball'", "must be positive"),
    ),
    "malformed_frame": (
        lambda d: _entry(d, "wrap_objects", "elbow_ball")["frame"].update(rotation=[1, 0, 0]),
        ("wrap object 'elbow_ball'", "malformed value"),
    ),
    "unknown_body": (
        lambda d: _entry(d, "muscles", "over_roll")["path"][0].update(body="femur"),
        ("muscle 'over_roll' path point", "body 'femur' is not in the model"),
    ),
    "coupler_coordinate": (
        lambda d: d["couplers"][0].update(dependent="knee"),
        ("coupler 'cap_coupler'", "coordinate 'knee' is not in the model"),
    ),
    "bad_function": (
        lambda d: d["couplers"][0].update(function={"type": "FooSpline"}),
        ("coupler 'cap_coupler'", "not a function dict"),
    ),
    "joint_chain": (
        lambda d: _entry(d, "joints", "elbow")["urdf_joints"].reverse(),
        ("joint 'elbow'", "hangs from"),
    ),
    "missing_urdf_joint": (
        lambda d: _entry(d, "joints", "elbow")["urdf_joints"].insert(0, "elbow_extra"),
        ("joint 'elbow'", "URDF joint 'elbow_extra' is not in"),
    ),
    "not_a_list": (lambda d: d.update(couplers={}), ("couplers", "expected a list")),
}


@pytest.mark.parametrize("what", JSON_CASES)
def test_bad_muscle_file(folder, tmp_path, what):
    _, _, c = _converted("wrapping", folder)
    muscles = tmp_path / c.muscles.name
    muscles.write_text(c.muscles.read_text())
    change, words = JSON_CASES[what]
    _edit(muscles, change)
    with pytest.raises(ModelFileError) as e:
        read_conversion(c.urdf, muscles)
    line = str(e.value)
    assert "\n" not in line and line.startswith(f"{muscles}: "), line
    for w in words:
        assert w in line, line


def test_bad_files(folder, tmp_path):
    _, _, c = _converted("wrapping", folder)
    cases = {
        "missing": (tmp_path / "none.json", "file not found"),
        "malformed": (tmp_path / "bad.json", "malformed JSON (line 1"),
        "not_a_conversion": (tmp_path / "other.json", "no format_version"),
    }
    (tmp_path / "bad.json").write_text('{"format_version": 2,')
    (tmp_path / "other.json").write_text("[1, 2]")
    for path, words in cases.values():
        with pytest.raises(ModelFileError, match=re.escape(words)) as e:
            read_conversion(c.urdf, path)
        assert str(e.value).startswith(f"{path}: ")
    missing = tmp_path / "none.urdf"
    with pytest.raises(ModelFileError, match="file not found") as e:
        read_conversion(missing, c.muscles)
    assert str(e.value).startswith(f"{missing}: ")


def test_urdf_of_another_model(folder, tmp_path):
    _, _, c = _converted("wrapping", folder)
    other = tmp_path / "other.urdf"
    other.write_text(c.urdf.read_text().replace('<robot name="wrapping"', '<robot name="arm"'))
    with pytest.raises(ModelFileError, match="is the URDF of 'arm'"):
        read_conversion(other, c.muscles)


def test_urdf_joint_that_no_joint_has(folder, tmp_path):
    _, _, c = _converted("wrapping", folder)
    urdf = tmp_path / "extra.urdf"
    extra = (
        '<link name="spare"/><joint name="spare_weld" type="fixed"><parent link="upper"/>'
        '<child link="spare"/></joint></robot>'
    )
    urdf.write_text(c.urdf.read_text().replace("</robot>", extra))
    with pytest.raises(ModelFileError, match="URDF joint 'spare_weld' .* belongs to no joint"):
        read_conversion(urdf, c.muscles)


def test_urdf_joint_of_another_type(folder, tmp_path):
    _, back, c = _converted("wrapping", folder)
    revolute = next(
        u.name for u in urdf_joints(back) if u.model_joint == "cap_joint" and u.type == "revolute"
    )
    urdf = tmp_path / "slide.urdf"
    urdf.write_text(
        c.urdf.read_text().replace(
            f'<joint name="{revolute}" type="revolute">',
            f'<joint name="{revolute}" type="prismatic">',
        )
    )
    with pytest.raises(ModelFileError, match=f"joint 'cap_joint': URDF joint '{revolute}' needs"):
        read_conversion(urdf, c.muscles)


@needs_data
def test_urdf_origin_that_turns_between_translations(folder, tmp_path):
    """A chain mrsolve never writes: a turn between two prismatic joints (the
    knee's tibia translations)."""
    _, back, c = _converted("rajagopal2016", folder)
    second = [
        u.name
        for u in urdf_joints(back)
        if u.model_joint == "walker_knee_r" and u.type == "prismatic"
    ][1]
    # Its origin (the first after its name) turns by 0.1 rad about x.
    text = c.urdf.read_text()
    joint = re.compile(rf'(<joint name="{second}".*?<origin [^>]*rpy=")[^"]*"', re.DOTALL)
    urdf = tmp_path / "turn.urdf"
    urdf.write_text(joint.sub(r'\g<1>0.1 0 0"', text, count=1))
    assert urdf.read_text() != text
    with pytest.raises(ModelFileError, match=f"'{second}' turns between two translations"):
        read_conversion(urdf, c.muscles)


def test_convert_command_writes_a_readable_conversion(tmp_path, capsys):
    assert main(["convert", str(WRAPPING), "--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "wrote" in out
    model = read_conversion(
        tmp_path / "c" / "wrapping.urdf", tmp_path / "c" / "wrapping.muscles.json"
    )
    assert len(model.wrap_objects) == 8 and len(model.couplers) == 1
