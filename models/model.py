"""The immutable description of a musculoskeletal model.

One loader (:mod:`mrsolve.models.osim`) turns an `.osim` file into a
:class:`Model`; everything downstream (URDF conversion, kinematics, inverse
dynamics, muscle paths) is a function of it. SI units throughout: metres,
kilograms, newtons, seconds, radians.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .functions import Constant, Function


def frozen_array(values, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """A read-only float64 copy of `values`, optionally reshaped."""
    a = np.array(values, dtype=float)
    if shape is not None:
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


def elementary_rotations(angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rx(a), Ry(b), Rz(c) for angles (a, b, c) [rad]."""
    a, b, c = (float(v) for v in angles)
    ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx, ry, rz


def rotation_body_xyz(angles) -> np.ndarray:
    """Rotation matrix of a body-fixed (intrinsic) x-y-z sequence [rad], the
    convention of OpenSim's ``orientation`` properties: R = Rx(a) Ry(b) Rz(c)."""
    rx, ry, rz = elementary_rotations(angles)
    return rx @ ry @ rz


def breadth_first(joints, root: str = "ground") -> tuple[list[str], list]:
    """Body names and joints in tree order from `root`: breadth first, in the
    given order within a level (the order of OpenSim's mobilized bodies and
    of its inverse dynamics columns)."""
    by_parent: dict[str, list] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    order, ordered = [root], []
    queue = deque([root])
    while queue:
        for j in by_parent.get(queue.popleft(), []):
            ordered.append(j)
            order.append(j.child)
            queue.append(j.child)
    return order, ordered


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform from a child frame to its parent frame.

    Attributes:
        rotation: (3, 3) rotation matrix, child axes expressed in the parent.
        translation: (3,) child origin in the parent frame [m].
    """

    rotation: np.ndarray = field(default_factory=lambda: frozen_array(np.eye(3)))
    translation: np.ndarray = field(default_factory=lambda: frozen_array(np.zeros(3)))

    @staticmethod
    def from_xyz(translation, orientation) -> Transform:
        """From OpenSim's translation [m] and body-fixed x-y-z orientation [rad]."""
        return Transform(frozen_array(rotation_body_xyz(orientation)), frozen_array(translation))

    def compose(self, other: Transform) -> Transform:
        """``self * other``: other's child frame expressed in self's parent frame."""
        return Transform(
            frozen_array(self.rotation @ other.rotation),
            frozen_array(self.rotation @ other.translation + self.translation),
        )

    def inverse(self) -> Transform:
        rt = self.rotation.T
        return Transform(frozen_array(rt), frozen_array(-rt @ self.translation))

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m


@dataclass(frozen=True, eq=False)
class MeshGeometry:
    """A visual mesh attached to a body.

    Attributes:
        file: The mesh file name as written in the model (e.g. ``femur_r.vtp``).
        scale: (3,) scale factors applied to the mesh vertices.
        offset: Pose of the mesh frame in the body frame.
        color: (3,) RGB in [0, 1].
        opacity: In [0, 1].
    """

    file: str
    scale: np.ndarray
    offset: Transform = field(default_factory=Transform)
    color: np.ndarray = field(default_factory=lambda: frozen_array([1.0, 1.0, 1.0]))
    opacity: float = 1.0


@dataclass(frozen=True, eq=False)
class Body:
    """A rigid body.

    Attributes:
        name: Body name (``ground`` for the inertial frame).
        mass: [kg].
        mass_center: (3,) centre of mass in the body frame [m].
        inertia: (3, 3) inertia about the centre of mass, body axes [kg m^2].
        meshes: Visual geometry.
    """

    name: str
    mass: float
    mass_center: np.ndarray
    inertia: np.ndarray
    meshes: tuple[MeshGeometry, ...] = ()


@dataclass(frozen=True)
class Coordinate:
    """A generalized coordinate of the model.

    Attributes:
        name: Coordinate name, as in IK files.
        joint: Name of the joint that owns it.
        motion_type: ``rotational`` [rad], ``translational`` [m] or
            ``coupled`` (OpenSim's Coupled: a CustomJoint coordinate that no
            axis takes through a LinearFunction of slope +-1, e.g. the
            patella's ``knee_angle_r_beta`` [rad]). OpenSim converts only
            rotational columns of a motion file in degrees, so coupled ones
            are in radians whatever its header says.
        default_value: [rad] or [m].
        range: (min, max) [rad] or [m].
        locked: Held at ``default_value`` whatever a motion file says.
        clamped: Values are clamped to ``range``.
    """

    name: str
    joint: str
    motion_type: Literal["rotational", "translational", "coupled"]
    default_value: float
    range: tuple[float, float]
    locked: bool = False
    clamped: bool = False


@dataclass(frozen=True, eq=False)
class TransformAxis:
    """One axis of a joint's spatial transform (OpenSim's ``TransformAxis``).

    Attributes:
        kind: ``rotation`` (function value in [rad]) or ``translation`` [m].
        axis: (3,) unit axis. Rotation axes are successive body-fixed axes;
            translation axes are expressed in the joint's parent frame.
        coordinate: The coordinate the function takes, or None when constant.
        function: Displacement as a function of the coordinate value.
    """

    kind: Literal["rotation", "translation"]
    axis: np.ndarray
    coordinate: str | None
    function: Function

    @property
    def is_constant(self) -> bool:
        return self.coordinate is None or isinstance(self.function, Constant)


@dataclass(frozen=True, eq=False)
class Joint:
    """A joint between a parent and a child body.

    Every supported OpenSim joint type (CustomJoint, PinJoint, SliderJoint,
    UniversalJoint, BallJoint, GimbalJoint, PlanarJoint, FreeJoint,
    WeldJoint) is expressed as OpenSim's spatial transform: up to three
    rotations followed by up to three translations, so that
    ``X_parentbody_childbody = parent_offset * X_FM(q) * child_offset^-1``
    with ``X_FM = [R1 R2 R3 | t1 + t2 + t3]``.

    Attributes:
        name: Joint name.
        type: OpenSim class name (``CustomJoint``, ``PinJoint``, ...).
        parent: Parent body name.
        child: Child body name.
        parent_offset: Joint frame F in the parent body frame.
        child_offset: Joint frame M in the child body frame.
        axes: Rotation axes first (in order), then translation axes.
        coordinates: Names of the coordinates this joint owns.
    """

    name: str
    type: str
    parent: str
    child: str
    parent_offset: Transform
    child_offset: Transform
    axes: tuple[TransformAxis, ...]
    coordinates: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class PathPoint:
    """A fixed muscle path point.

    Attributes:
        name: Point name.
        body: Body the point is fixed in.
        location: (3,) in the body frame [m].
    """

    name: str
    body: str
    location: np.ndarray


@dataclass(frozen=True, eq=False)
class ConditionalPathPoint(PathPoint):
    """A path point that is part of the path only while ``coordinate`` lies in
    ``range`` (inclusive) [rad or m], as in the file; OpenSim (and
    :mod:`mrsolve.kinematics.muscle_paths`) widen it by 1e-5 at both ends."""

    coordinate: str = ""
    range: tuple[float, float] = (-np.inf, np.inf)


@dataclass(frozen=True, eq=False)
class MovingPathPoint(PathPoint):
    """A path point whose location in its body frame is a function of one
    coordinate per axis. ``location`` holds the value at default coordinates
    and is not used for kinematics.

    Attributes:
        functions: (x, y, z) location functions [m].
        coordinates: (x, y, z) coordinate names the functions take (None where
            the function is constant).
    """

    functions: tuple[Function, Function, Function] = (Constant(0.0),) * 3
    coordinates: tuple[str | None, str | None, str | None] = (None, None, None)


# The side of a wrap object a path may pass: (axis index 0/1/2 of the wrap
# frame, sign +1/-1), or "all".
Quadrant = Literal["all"] | tuple[int, int]


@dataclass(frozen=True, eq=False)
class WrapObject:
    """A surface muscle paths wrap over, fixed in a body (OpenSim's
    ``WrapObject``; the concrete types below add their dimensions).

    Attributes:
        name: Wrap object name, as PathWraps name it.
        body: Body the wrap object is fixed in.
        frame: Pose of the wrap frame in the body frame (OpenSim's
            ``translation`` [m] and ``xyz_body_rotation`` [rad], composed with
            the offset frame the object belongs to, if any).
        quadrant: ``"all"``, or (axis, sign) of the wrap frame: the path is
            kept on the side where that coordinate has that sign.
        active: Whether paths wrap over it at all.
    """

    name: str
    body: str
    frame: Transform
    quadrant: Quadrant = "all"
    active: bool = True

    @property
    def wrap_axis(self) -> int:
        """OpenSim's ``_wrapAxis``: 0, 1, 2 (0 when the quadrant is "all")."""
        return 0 if self.quadrant == "all" else self.quadrant[0]

    @property
    def wrap_sign(self) -> int:
        """OpenSim's ``_wrapSign``: +1 or -1, 0 when the quadrant is "all"."""
        return 0 if self.quadrant == "all" else self.quadrant[1]


@dataclass(frozen=True, eq=False)
class WrapCylinder(WrapObject):
    """A cylinder along the z axis of its frame, centred on its origin.

    Attributes:
        radius: [m].
        length: Along z [m]; a path wraps only while a tangent point lies
            within +-length/2.
    """

    radius: float = 1.0
    length: float = 1.0


@dataclass(frozen=True, eq=False)
class WrapSphere(WrapObject):
    """A sphere centred on its frame's origin; radius [m]."""

    radius: float = 0.05


@dataclass(frozen=True, eq=False)
class WrapEllipsoid(WrapObject):
    """An ellipsoid centred on its frame's origin; dimensions: (3,) semi-axes
    along x, y, z [m]."""

    dimensions: np.ndarray = field(default_factory=lambda: frozen_array([0.05, 0.05, 0.05]))


@dataclass(frozen=True, eq=False)
class WrapTorus(WrapObject):
    """A torus about the z axis of its frame, centred on its origin.

    Attributes:
        inner_radius: Radius of the tube [m].
        outer_radius: Radius of the tube's centre circle [m].
    """

    inner_radius: float = 0.01
    outer_radius: float = 0.05


@dataclass(frozen=True)
class PathWrap:
    """One wrap object a muscle path may wrap over (OpenSim's ``PathWrap``).

    Attributes:
        name: PathWrap name.
        wrap_object: Name of the wrap object.
        method: ``hybrid``, ``midpoint`` or ``axial`` (ellipsoids only).
        range: (first, last) 1-based path point indices whose segments may
            wrap; a value below 1 means the first (last) point.
    """

    name: str
    wrap_object: str
    method: Literal["hybrid", "midpoint", "axial"] = "hybrid"
    range: tuple[int, int] = (-1, -1)


@dataclass(frozen=True, eq=False)
class CoordinateCoupler:
    """A CoordinateCouplerConstraint: ``q_dependent = scale_factor *
    function(q_independent)``.

    Attributes:
        name: Constraint name.
        independent: Names of the independent coordinates (one: the function
            types mrsolve reads take one argument).
        dependent: Name of the dependent coordinate.
        function: The coupling function [rad or m -> rad or m].
        scale_factor: [-].
    """

    name: str
    independent: tuple[str, ...]
    dependent: str
    function: Function
    scale_factor: float = 1.0


@dataclass(frozen=True, eq=False)
class Muscle:
    """A Hill-type muscle-tendon actuator.

    Attributes:
        name: Muscle name.
        type: OpenSim class name (Millard2012EquilibriumMuscle, ...).
        max_isometric_force: F_M^0 [N].
        optimal_fiber_length: l_M^0 [m].
        tendon_slack_length: l_T^s [m].
        pennation_angle_at_optimal: alpha_0 [rad].
        max_contraction_velocity: v_M^max [optimal fiber lengths / s].
        activation_time_constant: [s], None when the file has none.
        deactivation_time_constant: [s], None when the file has none.
        path: Path points from origin to insertion.
        wraps: The path's PathWraps, in the order they are applied.
        properties: Other numeric properties of the file (curve parameters,
            tendon strain, ...), by OpenSim property name.
        ignore_tendon_compliance: OpenSim's property of that name: the
            tendon is rigid (Millard2012EquilibriumMuscle, DeGrooteFregly2016Muscle).
    """

    name: str
    type: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float
    max_contraction_velocity: float
    activation_time_constant: float | None
    deactivation_time_constant: float | None
    path: tuple[PathPoint, ...]
    properties: dict[str, float] = field(default_factory=dict)
    wraps: tuple[PathWrap, ...] = ()
    ignore_tendon_compliance: bool = False


@dataclass(frozen=True, eq=False)
class Marker:
    """A model marker fixed in a body, location [m] in the body frame."""

    name: str
    body: str
    location: np.ndarray


@dataclass(frozen=True, eq=False)
class Model:
    """A whole model, as read from one `.osim` file.

    Attributes:
        name: Model name.
        source: Path of the file it was read from.
        version: Document version (30000 or 40000 style integers).
        gravity: (3,) gravity in ground [m/s^2].
        bodies: Ground first, then the bodies in tree order (parents first).
        joints: One per non-ground body, in the same order as ``bodies[1:]``.
        coordinates: All coordinates, in the order of the joints.
        muscles: Muscles in file order.
        markers: Markers in file order.
        ignored: Descriptions of unsupported elements dropped on request.
        wrap_objects: Every wrap object of every body, in file order.
        couplers: The enforced CoordinateCouplerConstraints, in file order.
        joints_in_file: Joint names in the order of the ``.osim`` file
            (OpenSim's JointSet order, or for an OpenSim 3 document its
            BodySet's); empty for a model not read from one.
    """

    name: str
    source: str
    version: int
    gravity: np.ndarray
    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    coordinates: tuple[Coordinate, ...]
    muscles: tuple[Muscle, ...]
    markers: tuple[Marker, ...] = ()
    ignored: tuple[str, ...] = ()
    wrap_objects: tuple[WrapObject, ...] = ()
    couplers: tuple[CoordinateCoupler, ...] = ()
    joints_in_file: tuple[str, ...] = ()

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r}; bodies: {', '.join(b.name for b in self.bodies)}")

    def coordinate(self, name: str) -> Coordinate:
        for c in self.coordinates:
            if c.name == name:
                return c
        raise KeyError(f"no coordinate {name!r}; coordinates: {', '.join(self.coordinate_names)}")

    def muscle(self, name: str) -> Muscle:
        for m in self.muscles:
            if m.name == name:
                return m
        raise KeyError(f"no muscle {name!r}; muscles: {', '.join(self.muscle_names)}")

    def wrap_object(self, name: str) -> WrapObject:
        for w in self.wrap_objects:
            if w.name == name:
                return w
        names = ", ".join(w.name for w in self.wrap_objects) or "none"
        raise KeyError(f"no wrap object {name!r}; wrap objects: {names}")

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.muscles)

    @property
    def body_names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)
