"""Reading wrap objects, PathWraps and coordinate couplers from `.osim` files.

The hand-written ``tests/data/wrapping.osim`` (see its header) is read as it
is, and then copies of it, each broken in one place, must be refused with one
:class:`~mrsolve.models.exceptions.ModelFileError` naming the file, the
element and what is wrong: a wrap object on a body the model lacks, an
unknown wrap type, a PathWrap naming a missing wrap object, a coupler naming
a missing coordinate, a range outside the path, degenerate dimensions, a bad
quadrant or method, a duplicate wrap object name. A coupler of two
independent coordinates is unsupported (dropped with
``ignore_unsupported``). An OpenSim 3 document's wraps are read too, and
its wrapped length agrees with OpenSim's (in a subprocess).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from mrsolve.models.exceptions import ModelFileError, UnsupportedElementError
from mrsolve.models.functions import SimmSpline
from mrsolve.models.model import (
    PathWrap,
    WrapCylinder,
    WrapEllipsoid,
    WrapSphere,
    WrapTorus,
    rotation_body_xyz,
)
from mrsolve.models.osim import read_osim

MODEL = Path(__file__).parent / "data" / "wrapping.osim"
# Transforms composed from the file's numbers: exact up to rounding [m, -].
FRAME_TOL = 1e-15


def test_wrap_objects_as_written():
    model = read_osim(MODEL)
    names = [w.name for w in model.wrap_objects]
    assert names == [
        "elbow_ball",
        "elbow_roll",
        "shoulder_ball",
        "elbow_front",
        "ring",
        "inactive_roll",
        "forearm_roll",
        "forearm_egg",
    ]
    ball = model.wrap_object("elbow_ball")
    assert isinstance(ball, WrapSphere) and ball.body == "upper" and ball.radius == 0.035
    assert ball.quadrant == "all" and (ball.wrap_axis, ball.wrap_sign) == (0, 0)
    roll = model.wrap_object("elbow_roll")
    assert isinstance(roll, WrapCylinder) and (roll.radius, roll.length) == (0.025, 0.1)
    assert roll.quadrant == (0, -1) and (roll.wrap_axis, roll.wrap_sign) == (0, -1)
    np.testing.assert_allclose(roll.frame.translation, [0, -0.3, 0.005], rtol=0, atol=FRAME_TOL)
    np.testing.assert_allclose(
        roll.frame.rotation, rotation_body_xyz([0.1, -0.05, 0]), rtol=0, atol=FRAME_TOL
    )
    assert model.wrap_object("shoulder_ball").quadrant == (0, 1)
    ring = model.wrap_object("ring")
    assert isinstance(ring, WrapTorus) and (ring.inner_radius, ring.outer_radius) == (0.012, 0.04)
    egg = model.wrap_object("forearm_egg")
    assert isinstance(egg, WrapEllipsoid) and egg.body == "lower"
    np.testing.assert_array_equal(egg.dimensions, [0.02, 0.05, 0.025])
    assert not model.wrap_object("inactive_roll").active
    assert all(w.active for w in model.wrap_objects if w.name != "inactive_roll")
    with pytest.raises(KeyError, match="no wrap object 'nope'"):
        model.wrap_object("nope")


def test_path_wraps_and_coupler_as_written():
    model = read_osim(MODEL)
    assert model.muscle("straight").wraps == ()
    assert model.muscle("two_wraps").wraps == (
        PathWrap("two_wraps-wrap1", "elbow_ball", "hybrid", (-1, -1)),
        PathWrap("two_wraps-wrap2", "forearm_roll", "hybrid", (-1, -1)),
    )
    assert model.muscle("ranged").wraps[0].range == (2, 3)
    (coupler,) = model.couplers
    assert (coupler.name, coupler.independent, coupler.dependent) == (
        "cap_coupler",
        ("elbow_angle",),
        "cap_angle",
    )
    assert coupler.scale_factor == 0.8 and isinstance(coupler.function, SimmSpline)
    assert model.coordinate("cap_angle").motion_type == "coupled"
    assert model.coordinate("elbow_angle").motion_type == "rotational"
    assert model.ignored == ()


def _broken(tmp_path: Path, old: str, new: str, *, after: str = "") -> Path:
    """A copy of the model with the first `old` (after `after`) replaced."""
    text = MODEL.read_text()
    start = text.index(after) if after else 0
    k = text.index(old, start)
    path = tmp_path / "broken.osim"
    path.write_text(text[:k] + new + text[k + len(old) :])
    return path


OFFSET_FRAME_WITH_WRAP = (
    "<ComponentSet><objects><PhysicalOffsetFrame name='holder'>"
    "<WrapObjectSet><objects><WrapSphere name='lost_ball'><radius>0.02</radius></WrapSphere>"
    "</objects></WrapObjectSet><socket_parent>/bodyset/forearm</socket_parent>"
    "<translation>0 0 0</translation><orientation>0 0 0</orientation></PhysicalOffsetFrame>"
    "</objects></ComponentSet></Model>"
)

# name -> (old, new, after, words the one-line message must hold)
BROKEN = {
    "wrap object on a missing body": (
        "</Model>",
        OFFSET_FRAME_WITH_WRAP,
        "",
        ("<WrapSphere name='lost_ball'>", "'holder'", "/bodyset/forearm", "fixed in a body"),
    ),
    "unknown wrap type": (
        '<WrapSphere name="elbow_ball">',
        '<WrapCone name="elbow_ball">',
        "",
        ("<WrapCone name='elbow_ball'>", "unknown wrap object type", "WrapCylinder"),
    ),
    "PathWrap naming a missing wrap object": (
        "<wrap_object>elbow_roll</wrap_object>",
        "<wrap_object>elbow_rol</wrap_object>",
        "",
        (
            "<PathWrap name='over_roll-wrap1'> in muscle over_roll",
            "wrap object 'elbow_rol' is not in the model",
            "elbow_roll",
        ),
    ),
    "coupler naming a missing coordinate": (
        "<dependent_coordinate_name>cap_angle<",
        "<dependent_coordinate_name>cap_angel<",
        "",
        ("<CoordinateCouplerConstraint name='cap_coupler'>", "coordinate 'cap_angel'"),
    ),
    "coupler naming a missing independent coordinate": (
        "<independent_coordinate_names>elbow_angle<",
        "<independent_coordinate_names>elbow<",
        "",
        ("<CoordinateCouplerConstraint name='cap_coupler'>", "coordinate 'elbow'"),
    ),
    "range past the last point": (
        "<range>2 3</range>",
        "<range>2 5</range>",
        "",
        ("<PathWrap name='ranged-wrap1'> in muscle ranged", "range 2 5", "4 points"),
    ),
    "range reversed": (
        "<range>2 3</range>",
        "<range>3 2</range>",
        "",
        ("<PathWrap name='ranged-wrap1'>", "range 3 2", "first <= last"),
    ),
    "range not integers": (
        "<range>2 3</range>",
        "<range>2 2.5</range>",
        "",
        ("<PathWrap name='ranged-wrap1'>", "two integers"),
    ),
    "zero sphere radius": (
        "<radius>0.035</radius>",
        "<radius>0</radius>",
        "",
        ("<WrapSphere name='elbow_ball'>", "radius 0.0 must be positive"),
    ),
    "negative cylinder radius": (
        "<radius>0.025</radius>",
        "<radius>-0.025</radius>",
        "",
        ("<WrapCylinder name='elbow_roll'>", "radius -0.025 must be positive"),
    ),
    "zero cylinder length": (
        "<length>0.1</length>",
        "<length>0</length>",
        "",
        ("<WrapCylinder name='elbow_roll'>", "length 0.0 must be positive"),
    ),
    "torus inner radius beyond the outer": (
        "<inner_radius>0.012</inner_radius>",
        "<inner_radius>0.05</inner_radius>",
        "",
        ("<WrapTorus name='ring'>", "0 < inner < outer"),
    ),
    "flat ellipsoid": (
        "<dimensions>0.02 0.05 0.025</dimensions>",
        "<dimensions>0.02 0 0.025</dimensions>",
        "",
        ("<WrapEllipsoid name='forearm_egg'>", "must all be positive"),
    ),
    "bad quadrant": (
        "<quadrant>-x</quadrant>",
        "<quadrant>-w</quadrant>",
        "",
        ("<WrapCylinder name='elbow_roll'>", "quadrant '-w'", "+x"),
    ),
    "bad method": (
        "<method>hybrid</method>",
        "<method>geodesic</method>",
        '<Thelen2003Muscle name="over_ball">',
        ("<PathWrap name='over_ball-wrap1'>", "method 'geodesic'", "midpoint"),
    ),
    "duplicate wrap object name": (
        '<WrapCylinder name="forearm_roll">',
        '<WrapCylinder name="elbow_roll">',
        "",
        ("<WrapCylinder name='elbow_roll'>", "used on upper and on lower", "unique"),
    ),
}


@pytest.mark.parametrize("what", list(BROKEN))
def test_bad_wrap_input_is_refused(tmp_path: Path, what: str):
    old, new, after, words = BROKEN[what]
    path = _broken(tmp_path, old, new, after=after)
    if what == "unknown wrap type":
        text = path.read_text()
        k = text.index("</WrapSphere>", text.index(new))
        path.write_text(text[:k] + "</WrapCone>" + text[k + len("</WrapSphere>") :])
    with pytest.raises(ModelFileError) as info:
        read_osim(path)
    assert not isinstance(info.value, UnsupportedElementError)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message
    for word in words:
        assert word in message, f"{word!r} not in: {message}"


TWO_INDEPENDENT = (
    "<independent_coordinate_names>elbow_angle<",
    "<independent_coordinate_names>elbow_angle shoulder_angle<",
)


def test_coupler_of_two_coordinates_is_unsupported(tmp_path: Path):
    path = _broken(tmp_path, *TWO_INDEPENDENT)
    with pytest.raises(UnsupportedElementError, match="2 independent coordinates"):
        read_osim(path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = read_osim(path, ignore_unsupported=True)
    assert model.couplers == ()
    assert model.ignored == ("<CoordinateCouplerConstraint name='cap_coupler'> in ConstraintSet",)
    assert len(caught) == 1


def test_disabled_coupler_is_not_read(tmp_path: Path):
    path = _broken(tmp_path, "<isEnforced>true</isEnforced>", "<isEnforced>false</isEnforced>")
    assert read_osim(path).couplers == ()


# An OpenSim 3 document (Version 30000): a wrap cylinder under the body that
# owns it, a muscle whose wraps sit in the old MuscleWrapSet / MuscleWrap,
# path points naming their body, a coupler disabled with isDisabled.
V3 = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="30000">
<Model name="v3arm">
  <BodySet><objects>
    <Body name="ground"><mass>0</mass></Body>
    <Body name="arm">
      <mass>1</mass><mass_center>0 -0.2 0</mass_center>
      <inertia_xx>0.01</inertia_xx><inertia_yy>0.001</inertia_yy><inertia_zz>0.01</inertia_zz>
      <Joint><PinJoint name="shoulder">
        <parent_body>ground</parent_body>
        <location_in_parent>0 1 0</location_in_parent>
        <orientation_in_parent>0 0 0</orientation_in_parent>
        <location>0 0 0</location><orientation>0 0 0</orientation>
        <CoordinateSet><objects>
          <Coordinate name="theta"><motion_type>rotational</motion_type>
            <range>-2 2</range></Coordinate>
        </objects></CoordinateSet>
      </PinJoint></Joint>
      <WrapObjectSet><objects>
        <WrapCylinder name="roll">
          <xyz_body_rotation>0.1 0 0</xyz_body_rotation>
          <translation>0 0 0.002</translation>
          <active>true</active><quadrant>-x</quadrant>
          <radius>0.03</radius><length>0.1</length>
        </WrapCylinder>
      </objects></WrapObjectSet>
    </Body>
  </objects></BodySet>
  <ConstraintSet><objects>
    <CoordinateCouplerConstraint name="off">
      <isDisabled>true</isDisabled>
      <independent_coordinate_names>theta</independent_coordinate_names>
      <dependent_coordinate_name>theta</dependent_coordinate_name>
      <coupled_coordinates_function><LinearFunction><coefficients>1 0</coefficients>
      </LinearFunction></coupled_coordinates_function>
    </CoordinateCouplerConstraint>
  </objects></ConstraintSet>
  <ForceSet><objects>
    <Thelen2003Muscle name="m">
      <GeometryPath><PathPointSet><objects>
        <PathPoint name="a"><body>ground</body><location>-0.05 1.2 0.01</location></PathPoint>
        <PathPoint name="b"><body>arm</body><location>-0.04 -0.15 -0.01</location></PathPoint>
      </objects></PathPointSet>
      <MuscleWrapSet><objects>
        <MuscleWrap name="w"><wrap_object>roll</wrap_object><method>hybrid</method>
          <range>-1 -1</range></MuscleWrap>
      </objects></MuscleWrapSet></GeometryPath>
      <max_isometric_force>100</max_isometric_force>
      <optimal_fiber_length>0.1</optimal_fiber_length>
      <tendon_slack_length>0.2</tendon_slack_length>
      <pennation_angle_at_optimal>0</pennation_angle_at_optimal>
    </Thelen2003Muscle>
  </objects></ForceSet>
</Model>
</OpenSimDocument>
"""
# OpenSim against mrsolve on that file: the same algorithm [m].
V3_OPENSIM_TOL = 1e-10


def test_opensim3_document(tmp_path: Path):
    path = tmp_path / "v3.osim"
    path.write_text(V3)
    model = read_osim(path)
    (roll,) = model.wrap_objects
    assert isinstance(roll, WrapCylinder) and roll.body == "arm" and roll.quadrant == (0, -1)
    np.testing.assert_allclose(roll.frame.translation, [0, 0, 0.002], rtol=0, atol=FRAME_TOL)
    assert model.muscle("m").wraps == (PathWrap("w", "roll", "hybrid", (-1, -1)),)
    assert model.couplers == ()  # isDisabled
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("the opensim package is not installed (pip install opensim)")
    from mrsolve.kinematics.muscle_paths import path_geometry
    from mrsolve.kinematics.skeleton import Skeleton

    poses = np.linspace(-1.5, 1.5, 31)[:, None]
    geo = path_geometry(Skeleton.from_model(model), poses)
    assert geo.wrap_states["m"].wraps.any() and not geo.wrap_states["m"].wraps.all()
    spec = {"coordinates": ["theta"], "poses": poses.tolist()}
    (tmp_path / "in.json").write_text(json.dumps(spec))
    worker = Path(__file__).parent / "opensim_worker.py"
    subprocess.run(
        [sys.executable, str(worker), str(path), f"{tmp_path}/in.json", f"{tmp_path}/out.json"],
        check=True,
        capture_output=True,
    )
    ref = json.loads((tmp_path / "out.json").read_text())
    err = np.abs(np.array(ref["length"])[:, 0] - geo.length[:, 0]).max()
    print(f"\nOpenSim 3 document vs OpenSim: max |l_MT error| {err:.3g} m")
    assert err <= V3_OPENSIM_TOL
