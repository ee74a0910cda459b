"""Read OpenSim `.osim` documents (format 30000 and 40000) into a :class:`Model`,
without the OpenSim library.

It reads the wrap objects of every frame (WrapCylinder, WrapSphere,
WrapEllipsoid, WrapTorus), each muscle's PathWraps and the enforced
CoordinateCouplerConstraints. It refuses up front what it cannot model: an
unknown joint, function or wrap object type, and (:data:`UNSUPPORTED`)
kinematic constraints other than coordinate couplers of one independent
coordinate and force elements other than muscles that act on the skeleton.
Those can be dropped on request (``ignore_unsupported=True``); a warning then
names each one.
"""

from __future__ import annotations

import math
import posixpath
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .exceptions import ModelFileError, UnsupportedElementError
from .files import not_a_file
from .function_xml import find_function, parse_function
from .functions import Constant, Function, LinearFunction
from .model import (
    Body,
    ConditionalPathPoint,
    Coordinate,
    CoordinateCoupler,
    Joint,
    Marker,
    MeshGeometry,
    Model,
    MovingPathPoint,
    Muscle,
    PathPoint,
    PathWrap,
    Transform,
    TransformAxis,
    WrapCylinder,
    WrapEllipsoid,
    WrapObject,
    WrapSphere,
    WrapTorus,
    breadth_first,
    frozen_array,
)

__all__ = [
    "read_osim",
    "read_osim_document",
    "muscle_parameter_problem",
    "document_frames",
    "parse_xml",
    "resolve_socket",
    "JOINT_TYPES",
    "MUSCLE_TYPES",
    "WRAP_TYPES",
    "UNSUPPORTED",
]

_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)

# Joint types with fixed axes, as (kind, axis) in coordinate order; every one
# maps onto OpenSim's spatial transform (rotations, then translations in F).
_FIXED_AXES: dict[str, tuple[tuple[str, tuple[float, float, float]], ...]] = {
    "WeldJoint": (),
    "PinJoint": (("rotation", _Z),),
    "SliderJoint": (("translation", _X),),
    "UniversalJoint": (("rotation", _X), ("rotation", _Y)),
    "BallJoint": (("rotation", _X), ("rotation", _Y), ("rotation", _Z)),
    "GimbalJoint": (("rotation", _X), ("rotation", _Y), ("rotation", _Z)),
    "PlanarJoint": (("rotation", _Z), ("translation", _X), ("translation", _Y)),
    "FreeJoint": (
        ("rotation", _X),
        ("rotation", _Y),
        ("rotation", _Z),
        ("translation", _X),
        ("translation", _Y),
        ("translation", _Z),
    ),
}
JOINT_TYPES: tuple[str, ...] = ("CustomJoint", *_FIXED_AXES)

MUSCLE_TYPES: tuple[str, ...] = (
    "Millard2012EquilibriumMuscle",
    "Millard2012AccelerationMuscle",
    "Thelen2003Muscle",
    "DeGrooteFregly2016Muscle",
    "RigidTendonMuscle",
    "Schutte1993Muscle_Deprecated",
    "Delp1990Muscle_Deprecated",
    "Thelen2003Muscle_Deprecated",
    "McKibbenActuator",
)
# Force elements that add forces of their own and so change inverse dynamics.
_PASSIVE_FORCES = (
    "CoordinateLimitForce",
    "SpringGeneralizedForce",
    "PointToPointSpring",
    "BushingForce",
    "FunctionBasedBushingForce",
    "ExpressionBasedBushingForce",
    "ExpressionBasedCoordinateForce",
    "ExpressionBasedPointToPointForce",
    "ExpressionBasedPathForce",
    "PathSpring",
    "ElasticFoundationForce",
    "HuntCrossleyForce",
    "SmoothSphereHalfSpaceForce",
    "ExponentialContactForce",
    "MeyerFregly2016Force",
    "Ligament",
    "Blankevoort1991Ligament",
    "PrescribedForce",
    "ClutchedPathSpring",
)
# Actuators: no force at zero control (the reserves, point actuators), skipped.
_ACTUATORS = (
    "CoordinateActuator",
    "ActivationCoordinateActuator",
    "PointActuator",
    "TorqueActuator",
    "BodyActuator",
    "PointToPointActuator",
    "PathActuator",
)
# OpenSim's kinematic constraints other than CoordinateCouplerConstraint.
_CONSTRAINTS = (
    "WeldConstraint",
    "PointConstraint",
    "ConstantDistanceConstraint",
    "PointOnLineConstraint",
    "RollingOnSurfaceConstraint",
)
# What ``ignore_unsupported`` drops (everything else unknown is an error):
# these constraints, a CoordinateCouplerConstraint of several independent
# coordinates (the function types read here take one argument), and these
# force elements.
UNSUPPORTED: tuple[str, ...] = (*_CONSTRAINTS, "CoordinateCouplerConstraint", *_PASSIVE_FORCES)

WRAP_TYPES: dict[str, type[WrapObject]] = {
    "WrapCylinder": WrapCylinder,
    "WrapSphere": WrapSphere,
    "WrapEllipsoid": WrapEllipsoid,
    "WrapTorus": WrapTorus,
}
# OpenSim's WrapObject quadrant names -> (axis, sign).
_QUADRANTS: dict[str, tuple[int, int]] = {
    f"{sign}{axis}": (k, -1 if sign == "-" else 1)
    for k, axes in enumerate(("xX", "yY", "zZ"))
    for axis in axes
    for sign in ("", "+", "-")
}
_ALL_QUADRANTS = ("all", "ALL", "All", "Unassigned", "")
_WRAP_METHODS = {
    name: name.lower()
    for m in ("hybrid", "midpoint", "axial")
    for name in (m, m.capitalize(), m.upper())
}
_MUSCLE_PARAMETERS = (
    "max_isometric_force",
    "optimal_fiber_length",
    "tendon_slack_length",
    "pennation_angle_at_optimal",
    "max_contraction_velocity",
)
# OpenSim's defaults where a file leaves the property out.
_MUSCLE_DEFAULTS = {"pennation_angle_at_optimal": 0.0, "max_contraction_velocity": 10.0}
# What a muscle's numbers must satisfy (those of MuscleParameters, so that a
# model read is a model solved): (test, the requirement in words).
_MUSCLE_RANGES = {
    "max_isometric_force": (lambda v: v > 0, "a finite number > 0 [N]"),
    "optimal_fiber_length": (lambda v: v > 0, "a finite number > 0 [m]"),
    "tendon_slack_length": (lambda v: v > 0, "a finite number > 0 [m]"),
    "pennation_angle_at_optimal": (lambda v: 0 <= v < math.pi / 2, "in [0, pi/2) [rad]"),
    "max_contraction_velocity": (
        lambda v: v > 0,
        "a finite number > 0 [optimal fiber lengths / s]",
    ),
    "activation_time_constant": (lambda v: v > 0, "a finite number > 0 [s]"),
    "deactivation_time_constant": (lambda v: v > 0, "a finite number > 0 [s]"),
}
_COORDINATES_V4 = "./JointSet/objects/*/coordinates/Coordinate"
_COORDINATES_V3 = "./BodySet/objects/Body/Joint/*/CoordinateSet/objects/Coordinate"
# OpenSim's bool properties (SimTK::String::tryConvertToBool: true or false
# in any case, or an integer streamed as a bool, i.e. 1 or 0).
_BOOLEANS = {"true": True, "false": False, "1": True, "0": False}


def muscle_parameter_problem(parameter: str, value: float) -> str | None:
    """What is wrong with `value` of the muscle property `parameter`
    (``optimal_fiber_length``, ...) as mrsolve's muscle model needs it, or
    None when it is right (as is any property mrsolve does not use). The
    conditions :class:`mrsolve.muscles.parameters.MuscleParameters` sets,
    checked when the file is read."""
    if parameter not in _MUSCLE_RANGES:
        return None
    ok, requirement = _MUSCLE_RANGES[parameter]
    if not math.isfinite(value) or not ok(value):
        return f"<{parameter}> is {value}; expected {requirement}"
    return None


def read_osim(path: str | Path, *, ignore_unsupported: bool = False) -> Model:
    """Read an OpenSim model file.

    Args:
        path: The `.osim` file (OpenSim 3 or 4 document format).
        ignore_unsupported: Drop the elements of :data:`UNSUPPORTED` with a
            warning instead of raising.

    Raises:
        ModelFileError: The file is missing, is not well-formed XML, uses an
            unknown joint, function, wrap object or muscle path element,
            names a body, coordinate or wrap object it lacks, gives two
            bodies, joints, coordinates or muscles one name, or holds a value
            mrsolve cannot use (a number that is not finite, a muscle
            parameter :func:`muscle_parameter_problem` refuses, a coupler's
            zero scale_factor, a flag other than true, false, 1 or 0).
        UnsupportedElementError: An element of :data:`UNSUPPORTED` is present
            and ``ignore_unsupported`` is false.
    """
    path = Path(path)
    root = parse_xml(path, what="an OpenSim model .osim")
    return read_osim_document(root, path, ignore_unsupported=ignore_unsupported)


def read_osim_document(
    root: ET.Element, source: str | Path, *, ignore_unsupported: bool = False
) -> Model:
    """The :class:`Model` of an `.osim` document already parsed (its root
    ``<OpenSimDocument>``; XML comments are skipped), as :func:`read_osim`
    reads it; `source` names it in errors and becomes ``Model.source``."""
    return _document_reader(root, source, ignore_unsupported).read()


def document_frames(root: ET.Element, source: str | Path) -> dict[str, tuple[str, Transform]]:
    """Every physical frame of an OpenSim 4 document by component path
    (``/ground``, ``/bodyset/femur_r``, ``/jointset/hip_r/pelvis_offset``):
    the body it is fixed in (its base frame) and its pose in that body."""
    reader = _document_reader(root, source, False)
    if not reader.v4:
        raise ModelFileError(
            str(source), "<OpenSimDocument>", "frames are read from OpenSim 4 documents only"
        )
    reader.read_bodies_v4()
    return dict(reader.frames)


def _document_reader(root: ET.Element, source: str | Path, ignore: bool) -> _Reader:
    path = Path(source)
    model_elem = root.find("Model") if root.tag == "OpenSimDocument" else None
    if model_elem is None:
        raise ModelFileError(
            str(path), f"<{root.tag}>", "not an OpenSim model: expected <OpenSimDocument><Model>"
        )
    try:
        version = int(root.get("Version", "40000"))
    except ValueError:
        raise ModelFileError(str(path), "<OpenSimDocument>", "Version is not an integer") from None
    return _Reader(path, _without_comments(model_elem), version, ignore)


def _without_comments(elem: ET.Element) -> ET.Element:
    """`elem` itself when it holds no XML comment, else a copy without them
    (the reader takes every child for an element)."""
    if not any(e.tag is ET.Comment for e in elem.iter()):
        return elem

    def copy(e: ET.Element) -> ET.Element:
        out = ET.Element(e.tag, e.attrib)
        out.text, out.tail = e.text, e.tail
        out.extend(copy(c) for c in e if c.tag is not ET.Comment)
        return out

    return copy(elem)


class _Reader:
    """One pass over one document; holds the file name for error messages."""

    def __init__(self, path: Path, model: ET.Element, version: int, ignore: bool):
        self.path = str(path)
        self.m = model
        self.v4 = version >= 40000
        self.version = version
        self.ignore = ignore
        self.ignored: list[str] = []
        # Component path -> (body name, transform of the frame in the body).
        self.frames: dict[str, tuple[str, Transform]] = {}
        self.joint_coordinates: dict[str, tuple[Coordinate, ...]] = {}

    # ---- small parsing helpers -------------------------------------------------
    def err(self, elem: ET.Element | None, problem: str) -> ModelFileError:
        return ModelFileError(self.path, _describe(elem), problem)

    def floats(self, elem: ET.Element, tag: str, n: int, default=None) -> np.ndarray:
        child = elem.find(tag)
        if child is None or not (child.text or "").strip():
            if default is None:
                raise self.err(elem, f"missing <{tag}> ({n} numbers)")
            return np.array(default, dtype=float)
        try:
            values = np.array(child.text.split(), dtype=float)
        except ValueError:
            raise self.err(elem, f"<{tag}> is not {n} numbers: {child.text.strip()!r}") from None
        if values.size != n:
            raise self.err(elem, f"<{tag}> has {values.size} numbers, expected {n}")
        if not np.all(np.isfinite(values)):
            raise self.err(elem, f"<{tag}> holds a non-finite number")
        return values

    def number(self, elem: ET.Element, tag: str, default: float | None = None) -> float | None:
        child = elem.find(tag)
        if child is None or not (child.text or "").strip():
            return default
        try:
            value = float(child.text)
        except ValueError:
            raise self.err(elem, f"<{tag}> is not a number: {child.text.strip()!r}") from None
        if not math.isfinite(value):
            raise self.err(elem, f"<{tag}> is {child.text.strip()!r}; expected a finite number")
        return value

    def flag(self, elem: ET.Element, tag: str, default: bool) -> bool:
        """A bool property as OpenSim reads it (an empty or absent one is
        `default`); anything else is refused rather than read as false."""
        text = _text(elem, tag)
        if not text:
            return default
        value = _BOOLEANS.get(text.lower())
        if value is None:
            raise self.err(elem, f"<{tag}> is {text!r}; expected true or false")
        return value

    def refuse_duplicates(self, names, what: str, where: str) -> None:
        """Names are how components are found (sockets, results' columns):
        a second one of a name is refused, not shadowed."""
        seen = set()
        for name in names:
            if name in seen:
                raise self.err(
                    None, f"{what} name {name!r} appears twice in {where}; names must be unique"
                )
            seen.add(name)

    def unsupported(self, elem: ET.Element, owner: str, why: str) -> None:
        what = f"{_describe(elem)} in {owner}"
        if not self.ignore:
            raise UnsupportedElementError(
                self.path, what, f"{why}; pass --ignore-unsupported to drop it"
            )
        self.ignored.append(what)
        warnings.warn(f"{self.path}: ignored {what}: {why}", stacklevel=4)

    def function(self, parent: ET.Element, owner: str) -> Function:
        return find_function(parent, self.path, owner)

    # ---- the model -------------------------------------------------------------
    def read(self) -> Model:
        gravity = self.floats(self.m, "gravity", 3, default=(0.0, -9.80665, 0.0))
        # Before the joints are read: a joint's axes name its coordinates.
        self.refuse_duplicates(
            (
                c.get("name", "")
                for c in self.m.iterfind(_COORDINATES_V4 if self.v4 else _COORDINATES_V3)
            ),
            "coordinate",
            "the joints' coordinates",
        )
        if self.v4:
            bodies, joints = self.read_bodies_v4()
        else:
            bodies, joints = self.read_bodies_v3()
        joints_in_file = tuple(j.name for j in joints)
        bodies, joints = self.tree_order(bodies, joints)
        coordinates = tuple(c for j in joints for c in self.joint_coordinates[j.name])
        wrap_objects = self.read_wrap_objects()
        coord_names = {c.name for c in coordinates}
        muscles = self.read_muscles(
            coord_names, {b.name for b in bodies}, {w.name for w in wrap_objects}
        )
        markers = self.read_markers()
        couplers = self.read_constraints(coord_names)
        return Model(
            name=self.m.get("name", Path(self.path).stem),
            source=self.path,
            version=self.version,
            gravity=frozen_array(gravity),
            bodies=bodies,
            joints=joints,
            coordinates=coordinates,
            muscles=muscles,
            markers=markers,
            ignored=tuple(self.ignored),
            wrap_objects=wrap_objects,
            couplers=couplers,
            joints_in_file=joints_in_file,
        )

    def tree_order(self, bodies: dict[str, Body], joints: list[Joint]):
        """Bodies and joints breadth first from ground, file order within a
        level: the order of OpenSim's mobilized bodies (and of its inverse
        dynamics output columns)."""
        for j in joints:
            if j.parent not in bodies:
                raise self.err(None, f"joint {j.name!r} names parent {j.parent!r}, no such body")
        children = [j.child for j in joints]
        for name in set(children):
            if children.count(name) > 1:
                raise self.err(None, f"body {name!r} is the child of more than one joint (a loop)")
        order, ordered_joints = breadth_first(joints)
        unreached = [b for b in bodies if b not in order]
        if unreached:
            raise self.err(
                None, f"bodies not connected to ground by joints: {', '.join(unreached)}"
            )
        return tuple(bodies[b] for b in order), tuple(ordered_joints)

    # ---- OpenSim 4 -------------------------------------------------------------
    def read_bodies_v4(self):
        bodies: dict[str, Body] = {}
        ground = self.m.find("Ground")
        self.frames["/ground"] = ("ground", Transform())
        bodies["ground"] = Body(
            "ground",
            0.0,
            frozen_array(np.zeros(3)),
            frozen_array(np.zeros((3, 3))),
            self.meshes_v4(ground, "ground") if ground is not None else (),
        )
        self.refuse_duplicates(
            ["ground", *(b.get("name", "") for b in _objects(self.m, "BodySet"))],
            "body",
            "<BodySet>",
        )
        joint_elems = list(_objects(self.m, "JointSet"))
        self.refuse_duplicates((j.get("name", "") for j in joint_elems), "joint", "<JointSet>")
        for b in _objects(self.m, "BodySet"):
            name = b.get("name", "")
            if b.tag != "Body":
                raise self.err(b, "unsupported body type; expected <Body>")
            self.frames[f"/bodyset/{name}"] = (name, Transform())
            bodies[name] = self.body(b, name, self.inertia_v4(b))
        # Offset frames owned by joints or by the model's components.
        pending = []
        for j in joint_elems:
            frames = j.find("frames")
            for f in frames if frames is not None else ():
                pending.append((f"/jointset/{j.get('name')}", f))
        for owner in self.m.findall("./BodySet/objects/Body"):
            comps = owner.find("components")
            for f in comps if comps is not None else ():
                pending.append((f"/bodyset/{owner.get('name')}", f))
        comps = self.m.find("./ComponentSet/objects")
        for f in comps if comps is not None else ():
            pending.append(("/componentset", f))
        self.resolve_offset_frames(pending)
        # Frames that may own wrap objects (OpenSim: any PhysicalFrame).
        self.wrap_owners = [("/ground", ground)] if ground is not None else []
        self.wrap_owners += [
            (f"/bodyset/{b.get('name', '')}", b) for b in _objects(self.m, "BodySet")
        ]
        self.wrap_owners += [
            (f"{owner}/{f.get('name')}", f)
            for owner, f in pending
            if f.tag == "PhysicalOffsetFrame"
        ]
        joints = [self.joint_v4(j) for j in joint_elems]
        return bodies, joints

    def resolve_offset_frames(self, pending):
        """Offset frames may name each other as parents, in any order."""
        while pending:
            progress = []
            for owner_path, f in pending:
                if f.tag != "PhysicalOffsetFrame":
                    progress.append((owner_path, f))
                    continue
                fpath = f"{owner_path}/{f.get('name')}"
                parent_path = resolve_socket(fpath, _text(f, "socket_parent"))
                if parent_path not in self.frames:
                    continue
                body, x_parent = self.frames[parent_path]
                x = Transform.from_xyz(
                    self.floats(f, "translation", 3, (0, 0, 0)),
                    self.floats(f, "orientation", 3, (0, 0, 0)),
                )
                self.frames[fpath] = (body, x_parent.compose(x))
                progress.append((owner_path, f))
            if not progress:
                owner_path, f = pending[0]
                parent = _text(f, "socket_parent")
                wraps = _wrap_elements(f)
                if wraps:
                    raise self.err(
                        wraps[0],
                        f"on frame {f.get('name')!r}, whose parent {parent!r} is not a body or "
                        "frame of the model: a wrap object must be fixed in a body",
                    )
                raise self.err(f, f"parent frame {parent!r} not found")
            pending = [p for p in pending if p not in progress]

    def frame(self, owner_path: str, socket: str, elem: ET.Element) -> tuple[str, Transform]:
        path = resolve_socket(owner_path, socket)
        if path not in self.frames:
            raise self.err(elem, f"frame {socket!r} not found (resolved to {path})")
        return self.frames[path]

    def inertia_v4(self, b: ET.Element) -> np.ndarray:
        xx, yy, zz, xy, xz, yz = self.floats(b, "inertia", 6, (0, 0, 0, 0, 0, 0))
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])

    def body(self, b: ET.Element, name: str, inertia: np.ndarray) -> Body:
        mass = self.number(b, "mass", 0.0)
        if mass < 0:
            raise self.err(b, f"negative mass {mass}")
        meshes = self.meshes_v4(b, name) if self.v4 else self.meshes_v3(b)
        return Body(
            name,
            mass,
            frozen_array(self.floats(b, "mass_center", 3, (0, 0, 0))),
            frozen_array(inertia),
            meshes,
        )

    def meshes_v4(self, b: ET.Element, name: str) -> tuple[MeshGeometry, ...]:
        out = []
        for g in b.findall("./attached_geometry/Mesh"):
            file = _text(g, "mesh_file")
            if not file:
                continue
            socket = _text(g, "socket_frame") or ".."
            frame_path = resolve_socket(f"/bodyset/{name}/{g.get('name')}", socket)
            offset = self.frames.get(frame_path, (name, Transform()))[1]
            out.append(
                MeshGeometry(
                    file,
                    frozen_array(self.floats(g, "scale_factors", 3, (1, 1, 1))),
                    offset,
                    frozen_array(self.floats(g, "Appearance/color", 3, (1, 1, 1))),
                    self.number(g, "Appearance/opacity", 1.0),
                )
            )
        return tuple(out)

    def joint_v4(self, j: ET.Element) -> Joint:
        name = j.get("name", "")
        jpath = f"/jointset/{name}"
        parent, x_parent = self.frame(jpath, _text(j, "socket_parent_frame"), j)
        child, x_child = self.frame(jpath, _text(j, "socket_child_frame"), j)
        coord_elems = j.findall("./coordinates/Coordinate")
        return self.joint(j, name, parent, child, x_parent, x_child, coord_elems)

    # ---- OpenSim 3 -------------------------------------------------------------
    def read_bodies_v3(self):
        bodies: dict[str, Body] = {}
        joints = []
        self.wrap_owners = [
            (f"/bodyset/{b.get('name', '')}", b) for b in _objects(self.m, "BodySet")
        ]
        self.refuse_duplicates(
            (b.get("name", "") for b in _objects(self.m, "BodySet")), "body", "<BodySet>"
        )
        for b in _objects(self.m, "BodySet"):
            name = b.get("name", "")
            xx, yy, zz, xy, xz, yz = (
                self.number(b, f"inertia_{k}", 0.0) for k in ("xx", "yy", "zz", "xy", "xz", "yz")
            )
            inertia = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            bodies[name] = self.body(b, name, inertia)
            self.frames[f"/bodyset/{name}"] = (name, Transform())
            jelem = b.find("Joint")
            jelem = jelem[0] if jelem is not None and len(jelem) else None
            if jelem is None:
                if name != "ground":
                    raise self.err(b, "body has no joint")
                continue
            if self.flag(jelem, "reverse", False):
                raise self.err(jelem, "reversed joints are not supported; set <reverse>false")
            parent = _text(jelem, "parent_body")
            x_parent = Transform.from_xyz(
                self.floats(jelem, "location_in_parent", 3, (0, 0, 0)),
                self.floats(jelem, "orientation_in_parent", 3, (0, 0, 0)),
            )
            x_child = Transform.from_xyz(
                self.floats(jelem, "location", 3, (0, 0, 0)),
                self.floats(jelem, "orientation", 3, (0, 0, 0)),
            )
            coord_elems = jelem.findall("./CoordinateSet/objects/Coordinate")
            joints.append(
                self.joint(
                    jelem, jelem.get("name", ""), parent, name, x_parent, x_child, coord_elems
                )
            )
        if "ground" not in bodies:
            raise self.err(self.m, "no body named ground")
        self.refuse_duplicates((j.name for j in joints), "joint", "the bodies' <Joint>s")
        return bodies, joints

    def meshes_v3(self, b: ET.Element) -> tuple[MeshGeometry, ...]:
        vis = b.find("VisibleObject")
        if vis is None:
            return ()
        body_scale = self.floats(vis, "scale_factors", 3, (1, 1, 1))
        out = []
        for g in vis.findall("./GeometrySet/objects/DisplayGeometry"):
            file = _text(g, "geometry_file")
            if not file:
                continue
            t = self.floats(g, "transform", 6, (0, 0, 0, 0, 0, 0))
            out.append(
                MeshGeometry(
                    file,
                    frozen_array(body_scale * self.floats(g, "scale_factors", 3, (1, 1, 1))),
                    Transform.from_xyz(t[3:], t[:3]),
                    frozen_array(self.floats(g, "color", 3, (1, 1, 1))),
                    self.number(g, "opacity", 1.0),
                )
            )
        for file in (_text(vis, "geometry_files") or "").split():
            out.append(MeshGeometry(file, frozen_array(body_scale)))
        return tuple(out)

    # ---- joints and coordinates (both formats) -----------------------------------
    def joint(self, j, name, parent, child, x_parent, x_child, coord_elems) -> Joint:
        jtype = j.tag
        if jtype not in JOINT_TYPES:
            raise self.err(j, f"unsupported joint type; supported: {', '.join(JOINT_TYPES)}")
        coord_names = [c.get("name", "") for c in coord_elems]
        if jtype == "CustomJoint":
            axes = self.spatial_transform(j, name, set(coord_names))
        else:
            spec = _FIXED_AXES[jtype]
            if len(coord_names) != len(spec):
                raise self.err(
                    j, f"{jtype} needs {len(spec)} coordinates, the file lists {len(coord_names)}"
                )
            axes = tuple(
                TransformAxis(kind, frozen_array(axis), c, LinearFunction(1.0, 0.0))
                for (kind, axis), c in zip(spec, coord_names, strict=True)
            )
        coords = []
        for c in coord_elems:
            cname = c.get("name", "")
            motion = _motion_type(axes, cname)
            rng = self.floats(c, "range", 2, (-np.inf, np.inf))
            coords.append(
                Coordinate(
                    cname,
                    name,
                    motion,
                    self.number(c, "default_value", 0.0),
                    (float(rng[0]), float(rng[1])),
                    self.flag(c, "locked", False),
                    self.flag(c, "clamped", False),
                )
            )
        self.joint_coordinates[name] = tuple(coords)
        return Joint(name, jtype, parent, child, x_parent, x_child, axes, tuple(coord_names))

    def spatial_transform(self, j: ET.Element, jname: str, coords: set[str]):
        st = j.find("SpatialTransform")
        if st is None:
            raise self.err(j, "CustomJoint without <SpatialTransform>")
        axes = []
        for ta in st.findall("TransformAxis"):
            tname = ta.get("name", "")
            kind = "rotation" if tname.startswith("rotation") else "translation"
            if not (tname.startswith("rotation") or tname.startswith("translation")):
                raise self.err(ta, "TransformAxis name must be rotation1..3 or translation1..3")
            names = (_text(ta, "coordinates") or "").split()
            if len(names) > 1:
                raise self.err(ta, "functions of more than one coordinate are not supported")
            unknown = [n for n in names if n not in coords]
            if unknown:
                raise self.err(ta, f"names coordinate {unknown[0]!r}, not one of joint {jname!r}'s")
            axis = self.floats(ta, "axis", 3)
            norm = np.linalg.norm(axis)
            if norm == 0:
                raise self.err(ta, "zero axis")
            fn = self.function(ta, f"joint {jname} {tname}")
            coord = names[0] if names else None
            if coord is None and not isinstance(fn, Constant):
                fn = Constant(float(fn.value(0.0)))
            axes.append(TransformAxis(kind, frozen_array(axis / norm), coord, fn))
        kinds = [a.kind for a in axes]
        if kinds != sorted(kinds):  # "rotation" < "translation"
            raise self.err(st, "rotation axes must come before translation axes")
        return tuple(axes)

    # ---- muscles -----------------------------------------------------------------
    def read_muscles(
        self, coords: set[str], bodies: set[str], wrap_objects: set[str]
    ) -> tuple[Muscle, ...]:
        muscles = []
        seen = set()
        for f in _objects(self.m, "ForceSet"):
            name = f.get("name", "")
            if f.tag in _PASSIVE_FORCES:
                self.unsupported(f, "ForceSet", "passive force elements change inverse dynamics")
                continue
            if f.tag in _ACTUATORS:
                continue
            if f.tag not in MUSCLE_TYPES:
                if f.tag.endswith("Muscle"):
                    raise self.err(
                        f,
                        f"muscle type {f.tag} is not one mrsolve reads; it reads "
                        f"{', '.join(MUSCLE_TYPES)}",
                    )
                self.unsupported(
                    f,
                    "ForceSet",
                    f"{f.tag} is no force element mrsolve knows (it reads muscles, skips "
                    "actuators at zero control and refuses passive forces)",
                )
                continue
            if name in seen:
                raise self.err(
                    None, f"muscle name {name!r} appears twice in <ForceSet>; names must be unique"
                )
            seen.add(name)
            params = {}
            for p in _MUSCLE_PARAMETERS:
                v = self.number(f, p, _MUSCLE_DEFAULTS.get(p))
                if v is None:
                    raise self.err(f, f"missing <{p}>")
                params[p] = v
            # Read for their check only: a malformed flag is refused (what a
            # disabled muscle means for the problem is not decided here).
            self.flag(f, "appliesForce", True)
            self.flag(f, "isDisabled", False)
            props = {}
            for child in f:
                if len(child) == 0 and child.tag not in _MUSCLE_PARAMETERS:
                    try:
                        props[child.tag] = float(child.text)
                    except (TypeError, ValueError):
                        pass
            for p, v in (*params.items(), *props.items()):
                if problem := muscle_parameter_problem(p, v):
                    raise self.err(f, problem)
            path = self.path_points(f, name, coords, bodies)
            muscles.append(
                Muscle(
                    name,
                    f.tag,
                    **params,
                    activation_time_constant=props.pop("activation_time_constant", None),
                    deactivation_time_constant=props.pop("deactivation_time_constant", None),
                    path=path,
                    properties=props,
                    wraps=self.path_wraps(f, name, len(path), wrap_objects),
                    ignore_tendon_compliance=self.flag(f, "ignore_tendon_compliance", False),
                )
            )
        return tuple(muscles)

    def path_points(self, f: ET.Element, muscle: str, coords: set[str], bodies: set[str]):
        gp = f.find("GeometryPath")
        if gp is None:
            raise self.err(f, "muscle without <GeometryPath>")
        points = []
        owner = f"/forceset/{muscle}/{gp.get('name', 'geometrypath')}"
        for p in gp.findall("PathPointSet/objects/*"):
            pname = p.get("name", "")
            if self.v4:
                body, x = self.frame(f"{owner}/{pname}", _text(p, "socket_parent_frame"), p)
            else:
                body, x = _text(p, "body"), Transform()
                if body not in bodies:
                    raise self.err(p, f"body {body!r} not in the model")
            loc = self.floats(p, "location", 3, (0, 0, 0))
            loc = frozen_array(x.rotation @ loc + x.translation)
            if p.tag == "PathPoint":
                points.append(PathPoint(pname, body, loc))
            elif p.tag == "ConditionalPathPoint":
                c = _socket_name(_text(p, "socket_coordinate" if self.v4 else "coordinate"))
                if c not in coords:
                    raise self.err(p, f"coordinate {c!r} not in the model")
                rng = self.floats(p, "range", 2)
                points.append(
                    ConditionalPathPoint(pname, body, loc, c, (float(rng[0]), float(rng[1])))
                )
            elif p.tag == "MovingPathPoint":
                fns, cs = [], []
                for ax in "xyz":
                    loc_elem = p.find(f"{ax}_location")
                    tag = f"socket_{ax}_coordinate" if self.v4 else f"{ax}_coordinate"
                    c = _socket_name(_text(p, tag)) or None
                    if loc_elem is None:
                        fns.append(Constant(float(loc["xyz".index(ax)])))
                        cs.append(None)
                        continue
                    if c is not None and c not in coords:
                        raise self.err(p, f"coordinate {c!r} not in the model")
                    fn = self.function_in(loc_elem, f"muscle {muscle} point {pname}")
                    fns.append(fn)
                    cs.append(c)
                if x.translation.any() or not np.allclose(x.rotation, np.eye(3)):
                    raise self.err(p, "moving path points must be defined in a body frame")
                points.append(
                    MovingPathPoint(pname, body, loc, functions=tuple(fns), coordinates=tuple(cs))
                )
            else:
                raise self.err(
                    p,
                    "unsupported path point type; supported: PathPoint, "
                    "ConditionalPathPoint, MovingPathPoint",
                )
        if len(points) < 2:
            raise self.err(f, f"muscle path has {len(points)} points, needs at least 2")
        return tuple(points)

    def path_wraps(
        self, f: ET.Element, muscle: str, n_points: int, wrap_objects: set[str]
    ) -> tuple[PathWrap, ...]:
        """The muscle's PathWraps (OpenSim 3 files may call them MuscleWrap)."""
        out = []
        gp = f.find("GeometryPath")
        for w in gp.findall("PathWrapSet/objects/*") + gp.findall("MuscleWrapSet/objects/*"):
            what = f"{_describe(w)} in muscle {muscle}"
            if w.tag not in ("PathWrap", "MuscleWrap"):
                raise ModelFileError(self.path, what, "expected <PathWrap>")
            obj = _text(w, "wrap_object")
            if obj not in wrap_objects:
                known = ", ".join(sorted(wrap_objects)) or "none"
                raise ModelFileError(
                    self.path, what, f"wrap object {obj!r} is not in the model (it has: {known})"
                )
            method = _text(w, "method") or "hybrid"
            if method == "Unassigned":
                method = "hybrid"
            if method not in _WRAP_METHODS:
                raise ModelFileError(
                    self.path, what, f"method {method!r}; expected hybrid, midpoint or axial"
                )
            rng = self.floats(w, "range", 2, (-1, -1))
            if np.any(rng != np.round(rng)):
                raise ModelFileError(self.path, what, f"range {rng} must be two integers")
            first, last = (int(v) for v in rng)
            if max(first, last) > n_points or (first >= 1 and last >= 1 and first > last):
                raise ModelFileError(
                    self.path,
                    what,
                    f"range {first} {last} lies outside the path's {n_points} points: expected "
                    f"1-based first <= last <= {n_points} (or -1 for the first/last point)",
                )
            out.append(PathWrap(w.get("name", ""), obj, _WRAP_METHODS[method], (first, last)))
        return tuple(out)

    def function_in(self, container: ET.Element, owner: str) -> Function:
        """The single function element inside ``container`` (e.g. <x_location>)."""
        if len(container) != 1:
            raise self.err(container, f"expected one function element in {owner}")
        return parse_function(container[0], self.path, owner)

    # ---- markers and constraints --------------------------------------------------
    def read_markers(self) -> tuple[Marker, ...]:
        out = []
        for mk in _objects(self.m, "MarkerSet"):
            name = mk.get("name", "")
            if self.v4:
                body, x = self.frame(f"/markerset/{name}", _text(mk, "socket_parent_frame"), mk)
            else:
                body, x = _text(mk, "body"), Transform()
            loc = self.floats(mk, "location", 3, (0, 0, 0))
            out.append(Marker(name, body, frozen_array(x.rotation @ loc + x.translation)))
        return tuple(out)

    # ---- wrap objects ---------------------------------------------------------------
    def read_wrap_objects(self) -> tuple[WrapObject, ...]:
        out: list[WrapObject] = []
        seen: dict[str, str] = {}
        for frame_path, owner in self.wrap_owners:
            for w in _wrap_elements(owner):
                if frame_path not in self.frames:
                    raise self.err(w, f"its frame {frame_path} is not in the model")
                body, x_frame = self.frames[frame_path]
                obj = self.wrap_object(w, body, x_frame)
                if obj.name in seen:
                    raise self.err(
                        w,
                        f"wrap object name {obj.name!r} is used on {seen[obj.name]} and on {body}; "
                        "PathWraps name wrap objects, so names must be unique",
                    )
                seen[obj.name] = body
                out.append(obj)
        return tuple(out)

    def wrap_object(self, w: ET.Element, body: str, x_frame: Transform) -> WrapObject:
        cls = WRAP_TYPES.get(w.tag)
        if cls is None:
            raise self.err(w, f"unknown wrap object type; supported: {', '.join(WRAP_TYPES)}")
        frame = x_frame.compose(
            Transform.from_xyz(
                self.floats(w, "translation", 3, (0, 0, 0)),
                self.floats(w, "xyz_body_rotation", 3, (0, 0, 0)),
            )
        )
        name = _text(w, "quadrant")
        if name in _ALL_QUADRANTS:
            quadrant = "all"
        elif name in _QUADRANTS:
            quadrant = _QUADRANTS[name]
        else:
            raise self.err(w, f"quadrant {name!r}; expected all, +x, -x, +y, -y, +z or -z")
        common = dict(
            name=w.get("name", ""),
            body=body,
            frame=frame,
            quadrant=quadrant,
            active=self.flag(w, "active", True),
        )
        if cls is WrapEllipsoid:
            dims = self.floats(w, "dimensions", 3, (0.05, 0.05, 0.05))
            if np.any(dims <= 0):
                raise self.err(w, f"dimensions {dims} must all be positive [m]")
            return WrapEllipsoid(**common, dimensions=frozen_array(dims))
        if cls is WrapTorus:
            inner, outer = (
                self.number(w, "inner_radius", 0.01),
                self.number(w, "outer_radius", 0.05),
            )
            if not 0 < inner < outer:
                raise self.err(
                    w,
                    f"inner_radius {inner}, outer_radius {outer}: expected 0 < inner < outer [m]",
                )
            return WrapTorus(**common, inner_radius=inner, outer_radius=outer)
        # OpenSim's defaults: cylinder radius and length 1 m, sphere radius 0.05 m.
        radius = self.number(w, "radius", 1.0 if cls is WrapCylinder else 0.05)
        if not radius > 0:
            raise self.err(w, f"radius {radius} must be positive [m]")
        if cls is WrapSphere:
            return WrapSphere(**common, radius=radius)
        length = self.number(w, "length", 1.0)
        if not length > 0:
            raise self.err(w, f"length {length} must be positive [m]")
        return WrapCylinder(**common, radius=radius, length=length)

    # ---- constraints ----------------------------------------------------------------
    def read_constraints(self, coords: set[str]) -> tuple[CoordinateCoupler, ...]:
        couplers: list[CoordinateCoupler] = []
        for c in _objects(self.m, "ConstraintSet"):
            if not self.flag(c, "isEnforced", True) or self.flag(c, "isDisabled", False):
                continue
            if c.tag != "CoordinateCouplerConstraint":
                self.unsupported(c, "ConstraintSet", "kinematic constraints are not modeled")
                continue
            coupler = self.coupler(c, coords)
            if coupler is not None:
                couplers.append(coupler)
        dependents = [k.dependent for k in couplers]
        for k in couplers:
            if dependents.count(k.dependent) > 1:
                raise self.err(
                    None, f"coordinate {k.dependent!r} is the dependent of several couplers"
                )
            if k.independent[0] in dependents:
                raise self.err(
                    None,
                    f"CoordinateCouplerConstraint {k.name!r}: its independent coordinate "
                    f"{k.independent[0]!r} is another coupler's dependent; chains of couplers "
                    "are not supported",
                )
        return tuple(couplers)

    def coupler(self, c: ET.Element, coords: set[str]) -> CoordinateCoupler | None:
        independent = tuple((_text(c, "independent_coordinate_names")).split())
        dependent = _text(c, "dependent_coordinate_name")
        for name in (*independent, dependent):
            if name not in coords:
                raise self.err(c, f"coordinate {name!r} is not in the model")
        if len(independent) != 1:
            self.unsupported(
                c,
                "ConstraintSet",
                f"{len(independent)} independent coordinates; only couplers of one are modeled",
            )
            return None
        if dependent in independent:
            raise self.err(c, f"coordinate {dependent!r} is both independent and dependent")
        holder = c.find("coupled_coordinates_function")
        if holder is None:
            raise self.err(c, "missing <coupled_coordinates_function>")
        owner = f"CoordinateCouplerConstraint {c.get('name', '')}"
        function = self.function(holder, owner)
        scale = self.number(c, "scale_factor", 1.0)
        if scale == 0:
            raise self.err(
                c,
                f"<scale_factor> is 0, which would hold {dependent!r} at 0 whatever "
                f"{independent[0]!r} (no moment arms through the coupler); expected a nonzero "
                "number",
            )
        return CoordinateCoupler(c.get("name", ""), independent, dependent, function, scale)


def _motion_type(axes: tuple[TransformAxis, ...], coordinate: str) -> str:
    """OpenSim 4's motion type of a coordinate, from the joint's axes (as
    ``CustomJoint::constructCoordinates`` decides, whatever an OpenSim 3 file's
    ``motion_type`` says): an axis taking it through a LinearFunction of slope
    +-1 makes it rotational or translational (the last such axis wins); axes
    that take it otherwise make it coupled, unless a pure axis does; a
    coordinate no axis takes is Undefined in OpenSim, which converts and labels
    it as it does coupled ones."""
    motion = ""
    for a in axes:
        if a.coordinate != coordinate:
            continue
        if isinstance(a.function, LinearFunction) and abs(a.function.slope) == 1.0:
            motion = "rotational" if a.kind == "rotation" else "translational"
        elif not motion:
            motion = "coupled"
    return motion or "coupled"


def parse_xml(path: Path, *, comments: bool = False, what: str = "an XML model file") -> ET.Element:
    """The root element of an XML model file (with its comments, if asked: to
    write the document back); a missing, unreadable or malformed file (or a
    folder) raises :class:`ModelFileError` naming it and `what` it should be."""
    if problem := not_a_file(path, what):
        raise ModelFileError(str(path), "", problem)
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=comments))
        return ET.parse(path, parser=parser).getroot()
    except ET.ParseError as e:
        raise ModelFileError(str(path), "", f"malformed XML ({e})") from None
    except OSError as e:
        raise ModelFileError(str(path), "", f"cannot read ({e.strerror})") from None


def _wrap_elements(frame: ET.Element) -> list[ET.Element]:
    return frame.findall("WrapObjectSet/objects/*")


def _objects(model: ET.Element, set_tag: str):
    objs = model.find(f"{set_tag}/objects")
    return list(objs) if objs is not None else []


def _text(elem: ET.Element, tag: str) -> str:
    child = elem.find(tag)
    return (child.text or "").strip() if child is not None else ""


def _describe(elem: ET.Element | None) -> str:
    if elem is None:
        return ""
    name = elem.get("name")
    return f"<{elem.tag} name={name!r}>" if name else f"<{elem.tag}>"


def resolve_socket(owner_path: str, socket: str) -> str:
    """OpenSim component path of a socket's target: absolute, or relative to
    the component that owns the socket."""
    if socket.startswith("/"):
        return posixpath.normpath(socket)
    return posixpath.normpath(posixpath.join(owner_path, socket))


def _socket_name(socket: str) -> str:
    """The last element of a component path (``/jointset/knee_r/knee_angle_r``)."""
    return socket.rstrip("/").rsplit("/", 1)[-1] if socket else ""
