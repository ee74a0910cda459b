"""Read a robot's URDF file into a :class:`~mrsolve.models.model.Model`.

The kinematics layer (:mod:`mrsolve.kinematics`) works on the
:class:`~mrsolve.models.model.Model` description, not on OpenSim documents;
this reader shows it with the robotics format. It maps

* every ``<link>`` to a :class:`~mrsolve.models.model.Body`: mass [kg],
  centre of mass [m] (the inertial origin) and inertia about the centre of
  mass [kg m^2] in link axes (rotated as ``R I R^T`` when the inertial origin
  has an ``rpy``); mesh visuals become :class:`MeshGeometry` (file name as
  written, e.g. ``package://...``; primitive shapes are left out);
* every ``revolute`` or ``continuous`` joint to a joint with one rotation
  :class:`TransformAxis` about the (normalised) URDF axis, every
  ``prismatic`` joint to one translation axis, each the identity
  ``LinearFunction(1, 0)`` of a coordinate named after the joint; ``fixed``
  joints to ``WeldJoint``\\ s. ``parent_offset`` is the joint ``<origin>``,
  ``child_offset`` the identity, so the link frame is the joint frame as in
  URDF;
* ``<mimic joint=J multiplier=m offset=o>`` on a moving joint to an axis
  driven by J's coordinate through ``LinearFunction(m, o)``
  (``q = m q_J + o`` [rad or m]); the mimic joint owns no coordinate.
  Chains of mimics are composed;
* the root link to a body welded to ``ground`` at the identity (unless the
  root link is itself named ``ground``, which then is the ground).

Coordinates: rotational [rad] for revolute and continuous joints,
translational [m] for prismatic ones; range from ``<limit lower upper>``
(unbounded for continuous joints and for a missing bound), default value 0,
neither locked nor clamped. Gravity is (0, 0, -9.81) m/s^2. There are no
muscles and no markers. ``<dynamics>`` (damping, friction), ``<calibration>``,
``<safety_controller>``, transmissions and Gazebo elements are ignored.

Refused with :class:`~mrsolve.models.exceptions.ModelFileError` naming the
file and the element: ``floating`` and ``planar`` joints (multi-degree-of-
freedom joints have no single axis; give the robot a fixed base), unknown
joint types, a zero axis, a negative mass, a mimic of a missing or fixed
joint, mimic loops, and trees that are not one tree (a link that is the child
of two joints, links not connected to the root).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .exceptions import ModelFileError
from .functions import LinearFunction
from .model import (
    Body,
    Coordinate,
    Joint,
    MeshGeometry,
    Model,
    Transform,
    TransformAxis,
    breadth_first,
    elementary_rotations,
    frozen_array,
)
from .osim import parse_xml

__all__ = ["read_urdf", "URDF_JOINT_TYPES", "URDF_GRAVITY"]

URDF_JOINT_TYPES: tuple[str, ...] = ("revolute", "continuous", "prismatic", "fixed")
URDF_GRAVITY: tuple[float, float, float] = (0.0, 0.0, -9.81)
_REFUSED = {
    "floating": "a floating joint has six degrees of freedom and no single axis",
    "planar": "a planar joint has three degrees of freedom and no single axis",
}
_MOVING = {"revolute": "rotation", "continuous": "rotation", "prismatic": "translation"}


def rotation_rpy(rpy) -> np.ndarray:
    """Rotation matrix of URDF roll-pitch-yaw angles [rad]: fixed axes x, y, z,
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    rx, ry, rz = elementary_rotations(rpy)
    return rz @ ry @ rx


def read_urdf(path: str | Path) -> Model:
    """Read a URDF file (fixed-base robot) into a :class:`Model`.

    Args:
        path: The `.urdf` file (plain URDF; xacro must be expanded first).

    Returns:
        A model whose bodies are ``ground`` then the links in tree order
        (breadth first from the root, file order within a level), whose
        coordinates are the revolute, continuous and prismatic joints that are
        not mimics, named as the joints, in the same order.

    Raises:
        ModelFileError: The file is missing, is not well-formed XML, is not a
            ``<robot>``, or holds a joint or link mrsolve cannot model (see the
            module docstring), naming the element.
    """
    path = Path(path)
    root = parse_xml(path, what="a URDF .urdf file")
    if root.tag != "robot":
        raise ModelFileError(str(path), f"<{root.tag}>", "not a URDF: expected <robot>")
    return _Reader(path, root).read()


class _Reader:
    """One pass over one URDF document; holds the file name for error messages."""

    def __init__(self, path: Path, robot: ET.Element):
        self.path = str(path)
        self.robot = robot
        # Top-level named materials (rgba), which visuals may refer to.
        self.materials: dict[str, np.ndarray] = {}

    def err(self, elem: ET.Element | None, problem: str) -> ModelFileError:
        return ModelFileError(self.path, _describe(elem), problem)

    # ---- attribute parsing ---------------------------------------------------------
    def floats(self, elem: ET.Element, attr: str, n: int, default) -> np.ndarray:
        text = elem.get(attr)
        if text is None or not text.strip():
            return np.array(default, dtype=float)
        try:
            values = np.array(text.split(), dtype=float)
        except ValueError:
            raise self.err(elem, f"{attr}={text!r} is not {n} numbers") from None
        if values.size != n:
            raise self.err(elem, f"{attr}={text!r} has {values.size} numbers, expected {n}")
        if not np.all(np.isfinite(values)):
            raise self.err(elem, f"{attr}={text!r} holds a non-finite number")
        return values

    def number(self, elem: ET.Element, attr: str, default: float | None) -> float | None:
        text = elem.get(attr)
        if text is None or not text.strip():
            return default
        try:
            return float(text)
        except ValueError:
            raise self.err(elem, f"{attr}={text!r} is not a number") from None

    def origin(self, elem: ET.Element) -> Transform:
        """The ``<origin xyz rpy>`` child of `elem` (identity when absent)."""
        o = elem.find("origin")
        if o is None:
            return Transform()
        xyz = self.floats(o, "xyz", 3, (0.0, 0.0, 0.0))
        rpy = self.floats(o, "rpy", 3, (0.0, 0.0, 0.0))
        return Transform(frozen_array(rotation_rpy(rpy)), frozen_array(xyz))

    # ---- the document ----------------------------------------------------------------
    def read(self) -> Model:
        for m in self.robot.findall("material"):
            c = m.find("color")
            if m.get("name") and c is not None:
                self.materials[m.get("name")] = self.floats(c, "rgba", 4, (1, 1, 1, 1))
        links: dict[str, Body] = {}
        for le in self.robot.findall("link"):
            name = le.get("name")
            if not name:
                raise self.err(le, "link without a name")
            if name in links:
                raise self.err(le, "duplicate link name")
            links[name] = self.link(le, name)
        if not links:
            raise self.err(self.robot, "no <link>")
        joint_elems = self.robot.findall("joint")
        names = [j.get("name") or "" for j in joint_elems]
        for j, name in zip(joint_elems, names, strict=True):
            if not name:
                raise self.err(j, "joint without a name")
            if names.count(name) > 1:
                raise self.err(j, "duplicate joint name")
        by_name = {j.get("name"): j for j in joint_elems}
        joints = [self.joint(j, links, by_name) for j in joint_elems]
        bodies, joints = self.tree_order(links, joints)
        coordinates = tuple(self.coordinate(by_name[j.name], j) for j in joints if j.coordinates)
        return Model(
            name=self.robot.get("name") or Path(self.path).stem,
            source=self.path,
            version=0,
            gravity=frozen_array(URDF_GRAVITY),
            bodies=bodies,
            joints=joints,
            coordinates=coordinates,
            muscles=(),
            markers=(),
            ignored=(),
        )

    def link(self, le: ET.Element, name: str) -> Body:
        inertial = le.find("inertial")
        mass, com, inertia = 0.0, np.zeros(3), np.zeros((3, 3))
        if inertial is not None:
            m = inertial.find("mass")
            mass = self.number(m, "value", 0.0) if m is not None else 0.0
            if not np.isfinite(mass) or mass < 0:
                raise self.err(le, f"mass {mass} is not a non-negative number")
            x = self.origin(inertial)
            com = x.translation
            ie = inertial.find("inertia")
            if ie is not None:
                v = {k: self.number(ie, k, 0.0) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
                if not all(np.isfinite(list(v.values()))):
                    raise self.err(le, "non-finite <inertia>")
                inertia = np.array(
                    [
                        [v["ixx"], v["ixy"], v["ixz"]],
                        [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]],
                    ]
                )
                # The inertia is given in the inertial frame; express it in link axes.
                inertia = x.rotation @ inertia @ x.rotation.T
        return Body(name, float(mass), frozen_array(com), frozen_array(inertia), self.meshes(le))

    def meshes(self, le: ET.Element) -> tuple[MeshGeometry, ...]:
        out = []
        for vis in le.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None or not mesh.get("filename"):
                continue
            rgba = np.ones(4)
            mat = vis.find("material")
            if mat is not None:
                c = mat.find("color")
                if c is not None:
                    rgba = self.floats(c, "rgba", 4, (1, 1, 1, 1))
                elif mat.get("name") in self.materials:
                    rgba = self.materials[mat.get("name")]
            out.append(
                MeshGeometry(
                    mesh.get("filename"),
                    frozen_array(self.floats(mesh, "scale", 3, (1, 1, 1))),
                    self.origin(vis),
                    frozen_array(rgba[:3]),
                    float(rgba[3]),
                )
            )
        return tuple(out)

    def joint(self, j: ET.Element, links: dict[str, Body], by_name) -> Joint:
        name = j.get("name")
        jtype = j.get("type", "")
        if jtype in _REFUSED:
            raise self.err(
                j,
                f"{jtype} joints are not supported ({_REFUSED[jtype]}); supported types: "
                f"{', '.join(URDF_JOINT_TYPES)}",
            )
        if jtype not in URDF_JOINT_TYPES:
            raise self.err(
                j, f"unknown joint type {jtype!r}; supported: {', '.join(URDF_JOINT_TYPES)}"
            )
        ends = []
        for tag in ("parent", "child"):
            e = j.find(tag)
            link = e.get("link") if e is not None else None
            if not link:
                raise self.err(j, f"missing <{tag} link=...>")
            if link not in links:
                raise self.err(j, f"{tag} link {link!r} is not a link of the robot")
            ends.append(link)
        parent, child = ends
        x_parent = self.origin(j)
        if jtype == "fixed":
            return Joint(name, "WeldJoint", parent, child, x_parent, Transform(), (), ())
        axis_elem = j.find("axis")
        axis = (
            self.floats(axis_elem, "xyz", 3, (1.0, 0.0, 0.0))
            if axis_elem is not None
            else np.array([1.0, 0.0, 0.0])
        )
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise self.err(j, "zero <axis>")
        coordinate, function = self.driver(j, by_name)
        ta = TransformAxis(_MOVING[jtype], frozen_array(axis / norm), coordinate, function)
        owned = (name,) if coordinate == name else ()
        return Joint(name, "CustomJoint", parent, child, x_parent, Transform(), (ta,), owned)

    def driver(self, j: ET.Element, by_name) -> tuple[str, LinearFunction]:
        """The coordinate driving moving joint `j` and the function of it: the
        joint's own coordinate, or for a mimic joint the coordinate at the end
        of its mimic chain with the composed linear map."""
        slope, intercept = 1.0, 0.0
        seen = [j.get("name")]
        current = j
        while (mimic := current.find("mimic")) is not None:
            target = mimic.get("joint")
            if not target or target not in by_name:
                raise self.err(j, f"<mimic joint={target!r}> names no joint of the robot")
            if target in seen:
                raise self.err(j, f"mimic loop: {' -> '.join([*seen, target])}")
            if by_name[target].get("type") not in _MOVING:
                raise self.err(
                    j, f"<mimic> names joint {target!r} of type {by_name[target].get('type')!r}"
                )
            m = self.number(mimic, "multiplier", 1.0)
            o = self.number(mimic, "offset", 0.0)
            # q_current = m q_target + o, and q_j = slope q_current + intercept.
            slope, intercept = slope * m, slope * o + intercept
            seen.append(target)
            current = by_name[target]
        return current.get("name"), LinearFunction(slope, intercept)

    def coordinate(self, j: ET.Element, joint: Joint) -> Coordinate:
        jtype = j.get("type")
        lo, hi = -np.inf, np.inf
        limit = j.find("limit")
        if jtype != "continuous" and limit is not None:
            lo = self.number(limit, "lower", -np.inf)
            hi = self.number(limit, "upper", np.inf)
        return Coordinate(
            joint.name,
            joint.name,
            "translational" if jtype == "prismatic" else "rotational",
            0.0,
            (float(lo), float(hi)),
        )

    def tree_order(self, links: dict[str, Body], joints: list[Joint]):
        """Ground, then the links breadth first from the root (file order within
        a level); the root link is welded to ground unless it is ground."""
        parent_of: dict[str, Joint] = {}
        for jt in joints:
            if jt.child in parent_of:
                raise self.err(
                    None,
                    f"link {jt.child!r} is the child of joints {parent_of[jt.child].name!r} "
                    f"and {jt.name!r} (a loop)",
                )
            parent_of[jt.child] = jt
        roots = [name for name in links if name not in parent_of]
        if len(roots) != 1:
            raise self.err(
                None,
                f"a URDF must have one root link, this one has {len(roots)}"
                + (f": {', '.join(roots)}" if roots else " (the joints form a loop)"),
            )
        root = roots[0]
        if "ground" in links and root != "ground":
            raise self.err(None, "link 'ground' must be the root link (mrsolve's ground)")
        all_joints = list(joints)
        bodies = dict(links)
        if root != "ground":
            bodies = {
                "ground": Body(
                    "ground", 0.0, frozen_array(np.zeros(3)), frozen_array(np.zeros((3, 3)))
                ),
                **links,
            }
            weld = Joint(
                f"ground_{root}", "WeldJoint", "ground", root, Transform(), Transform(), (), ()
            )
            all_joints.insert(0, weld)
        order, ordered = breadth_first(all_joints)
        unreached = [b for b in bodies if b not in order]
        if unreached:
            raise self.err(
                None, f"links not connected to the root by joints: {', '.join(unreached)}"
            )
        return tuple(bodies[b] for b in order), tuple(ordered)


def _describe(elem: ET.Element | None) -> str:
    if elem is None:
        return ""
    name = elem.get("name")
    return f"<{elem.tag} name={name!r}>" if name else f"<{elem.tag}>"
