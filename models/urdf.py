"""URDF text of a model: links with the bodies' inertias and meshes, joints
from :func:`mrsolve.models.chain.urdf_joints`."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from .chain import UrdfJoint, urdf_joints
from .model import Model, Transform

# Joint limits are not enforced by mrsolve (coordinate ranges are); URDF
# requires them on revolute and prismatic joints, so they are set wide.
_LIMIT = 1000.0


def _fmt(values) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.ravel(values))


def _rpy(r: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] of rotation matrix r = Rz(y) Ry(p) Rx(r)."""
    pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
    if np.hypot(r[0, 0], r[1, 0]) < 1e-12:  # gimbal lock: put everything in yaw
        return np.array([0.0, pitch, np.arctan2(-r[0, 1], r[1, 1])])
    return np.array([np.arctan2(r[2, 1], r[2, 2]), pitch, np.arctan2(r[1, 0], r[0, 0])])


def _origin(parent: ET.Element, x: Transform) -> None:
    ET.SubElement(parent, "origin", xyz=_fmt(x.translation), rpy=_fmt(_rpy(x.rotation)))


def urdf_xml(model: Model, meshes: dict[str, str] | None = None) -> str:
    """The URDF document of `model`.

    Args:
        model: The model.
        meshes: Mesh file name in the model (``femur_r.vtp``) -> file name to
            reference in the URDF (``meshes/femur_r.stl``). Meshes not in the
            mapping get no visual.
    """
    meshes = meshes or {}
    joints: tuple[UrdfJoint, ...] = urdf_joints(model)
    robot = ET.Element("robot", name=model.name)
    bodies = {b.name: b for b in model.bodies}
    for link_name in ("ground", *(j.child for j in joints)):
        link = ET.SubElement(robot, "link", name=link_name)
        body = bodies.get(link_name)
        if body is None:
            continue
        if body.mass > 0:
            inertial = ET.SubElement(link, "inertial")
            _origin(inertial, Transform(translation=body.mass_center))
            ET.SubElement(inertial, "mass", value=f"{body.mass:.17g}")
            i = body.inertia
            ET.SubElement(
                inertial,
                "inertia",
                ixx=f"{i[0, 0]:.17g}",
                ixy=f"{i[0, 1]:.17g}",
                ixz=f"{i[0, 2]:.17g}",
                iyy=f"{i[1, 1]:.17g}",
                iyz=f"{i[1, 2]:.17g}",
                izz=f"{i[2, 2]:.17g}",
            )
        for k, g in enumerate(body.meshes):
            if g.file not in meshes:
                continue
            visual = ET.SubElement(link, "visual", name=f"{link_name}_geom_{k + 1}")
            _origin(visual, g.offset)
            geometry = ET.SubElement(visual, "geometry")
            ET.SubElement(geometry, "mesh", filename=meshes[g.file], scale=_fmt(g.scale))
            material = ET.SubElement(visual, "material", name=f"{link_name}_material_{k + 1}")
            ET.SubElement(material, "color", rgba=_fmt([*g.color, g.opacity]))
    for j in joints:
        je = ET.SubElement(robot, "joint", name=j.name, type=j.type)
        _origin(je, j.origin)
        ET.SubElement(je, "parent", link=j.parent)
        ET.SubElement(je, "child", link=j.child)
        if j.type != "fixed":
            ET.SubElement(je, "axis", xyz=_fmt(j.axis))
            ET.SubElement(
                je, "limit", lower=f"{-_LIMIT}", upper=f"{_LIMIT}", effort="0", velocity="0"
            )
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
