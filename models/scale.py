"""Scaling an OpenSim 4 model document as OpenSim 4.6's ``Model::scale``
does, without OpenSim.

Written from a reading of opensim-core (``Model::scale``, the
``extendScale`` of ``Frame``, ``OffsetFrame``, ``Body``, ``Station``,
``PathPoint``, ``MovingPathPoint``, ``CustomJoint``/``SpatialTransform``,
``WrapObject`` and its four surfaces, ``CoordinateCouplerConstraint``;
``Body::scaleInertialProperties`` and ``scaleMass``; the muscles'
``extendPostScale``). Every component is scaled by the factors (x, y, z)
of the body its frame is fixed in (OpenSim's base frame; ground and
bodies without factors: 1), elementwise, in the frame the value is written
in:

- bodies: ``mass_center``; every frame's (body's, offset frame's)
  ``attached_geometry`` ``scale_factors``; offset frames' ``translation``
  (by their parent frame's body);
- path points and markers: ``location``; a MovingPathPoint's location
  functions of a coordinate become ``MultiplierFunction`` (or have their
  ``scale`` multiplied) by that axis' factor;
- CustomJoint translations: every translation axis' function but the
  degree-of-freedom ones (``LinearFunction`` 1, 0) is multiplied by
  ``|axis| . f`` of the joint's parent frame's body, as a
  ``MultiplierFunction``;
- wrap objects: ``translation``; with the wrap frame's axes
  ``a_i = R[:, i] * f`` (R from ``xyz_body_rotation``): cylinder radius by
  ``(|a_x| + |a_y|) / 2`` and length by ``|a_z|``, sphere radius by the
  mean of f, ellipsoid dimension i by ``|a_i|``, torus radii by
  ``(|a_x| + |a_y|) / 2``;
- a CoordinateCouplerConstraint whose dependent coordinate is
  translational: ``scale_factor`` by f_x (uniform f only, as OpenSim);
- masses and inertias (:func:`scaled_inertia`): mass by f_x f_y f_z unless
  the mass distribution is preserved; then all masses and inertias by
  ``subject mass / total mass`` when a subject mass is given.

Muscle lengths (:func:`scale_muscle_lengths`) need the path lengths at the
default pose before and after, which :mod:`mrsolve.kinematics.scaling`
computes. Everything else in the document is kept as it is, comments
included. OpenSim 3 documents are refused.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .exceptions import ModelFileError
from .model import Body, Model, rotation_body_xyz
from .osim import document_frames, read_osim_document, resolve_socket

__all__ = [
    "PATH_SCALED_MUSCLES",
    "scale_document",
    "scale_muscle_lengths",
    "scaled_inertia",
    "wrap_dimension_factors",
    "format_numbers",
]

#: Muscle types whose optimal fiber and tendon slack lengths OpenSim scales
#: by the ratio of path lengths at the default pose (``extendPostScale`` of
#: Millard2012EquilibriumMuscle, Millard2012AccelerationMuscle,
#: DeGrooteFregly2016Muscle, MeyerFregly2016Muscle and the
#: ActivationFiberLengthMuscle families), rigid tendon or not. Others
#: (RigidTendonMuscle, McKibbenActuator) keep theirs.
PATH_SCALED_MUSCLES: tuple[str, ...] = (
    "Millard2012EquilibriumMuscle",
    "Millard2012AccelerationMuscle",
    "DeGrooteFregly2016Muscle",
    "MeyerFregly2016Muscle",
    "Thelen2003Muscle",
    "Schutte1993Muscle_Deprecated",
    "Delp1990Muscle_Deprecated",
    "Thelen2003Muscle_Deprecated",
)

_ONE = np.ones(3)
# SimTK's default relative tolerance of isNumericallyEqual (SignificantReal).
_SIGNIFICANT = np.finfo(float).eps ** 0.875
# Below this mass [kg] OpenSim zeroes a body's inertia (SimTK::Eps).
_MASSLESS = np.finfo(float).eps


def format_numbers(values) -> str:
    """Numbers as an OpenSim document holds them: space separated, each
    the shortest text that reads back to the same double."""
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _numerically_equal(a: float, b: float) -> bool:
    return abs(a - b) <= max(abs(a), abs(b), 1.0) * _SIGNIFICANT


def scaled_inertia(
    inertia: np.ndarray, mass: float, factors: np.ndarray, scale_mass: bool = True
) -> tuple[float, np.ndarray]:
    """OpenSim's ``Body::scaleInertialProperties``: the mass [kg] and inertia
    (3, 3) [kg m^2] of a body of `mass` and `inertia` scaled by `factors`
    (3,); the mass by f_x f_y f_z only with `scale_mass`.

    Equal factors f scale the inertia by f^2 (and the mass ratio).
    Otherwise the body is taken for a solid cylinder along the axis of its
    smallest moment: radius and length follow from the moments
    (``I_axis = m r^2 / 2``, ``I_other = m (L^2 / 12 + r^2 / 4)``), are
    scaled (r^2 by the other two factors, L by the axis factor) and give the
    new moments; products of inertia are scaled by their two axes' factors
    (and the mass ratio). A massless body gets a zero inertia."""
    f = np.asarray(factors, dtype=float)
    i = np.array(inertia, dtype=float)
    volume = abs(f[0] * f[1] * f[2])
    ratio = volume if scale_mass else 1.0
    new_mass = mass * ratio
    if new_mass <= _MASSLESS:
        return new_mass, np.zeros((3, 3))
    if _numerically_equal(f[0], f[1]) and _numerically_equal(f[1], f[2]):
        return new_mass, i * ratio * (f[0] * f[0])
    d = np.diag(i)
    if d[0] <= d[1]:
        axis = 0 if d[0] <= d[2] else 2
    else:
        axis = 1 if d[1] <= d[2] else 2
    radius = np.sqrt(max(2.0 * d[axis] / mass, 0.0))
    other = 1 if axis == 0 else 0
    length = np.sqrt(max(12.0 * (d[other] - 0.25 * mass * radius * radius) / mass, 0.0))
    length *= f[axis]
    across = [k for k in range(3) if k != axis]
    r2 = radius * f[across[0]] * radius * f[across[1]]
    out = i * np.outer(f, f) * ratio
    moments = np.full(3, new_mass * (length * length / 12.0 + 0.25 * r2))
    moments[axis] = 0.5 * new_mass * r2
    out[np.diag_indices(3)] = moments
    return new_mass, out


def wrap_dimension_factors(rotation: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """|a_i| for the wrap frame's axes ``a_i = R[:, i] * f`` (3,): how much
    a surface stretches along its own axes when its body is scaled by
    `factors` in the body's axes; R is the wrap object's own orientation in
    its frame (OpenSim ignores the orientation of an offset frame it sits
    on)."""
    return np.linalg.norm(np.asarray(rotation) * np.asarray(factors)[:, None], axis=0)


class _Scaler:
    """One pass over one document (already copied)."""

    def __init__(self, root: ET.Element, factors: Mapping[str, np.ndarray], source: str):
        self.source = source
        self.m = root.find("Model")
        self.frames = document_frames(root, source)
        self.model = read_osim_document(root, source)
        self.factors = {b: np.asarray(f, dtype=float) for b, f in factors.items()}
        unknown = sorted(set(self.factors) - set(self.model.body_names))
        if unknown:
            raise ModelFileError(
                source,
                "",
                f"scale factors for {', '.join(unknown)}, which the model lacks; its bodies: "
                f"{', '.join(self.model.body_names)}",
            )

    def of(self, owner_path: str, socket: str) -> np.ndarray:
        """Factors of the body the frame `socket` (seen from `owner_path`) is fixed in."""
        path = resolve_socket(owner_path, socket)
        if path not in self.frames:
            raise ModelFileError(self.source, owner_path, f"frame {socket!r} not found")
        return self.factors.get(self.frames[path][0], _ONE)

    # ---- frames ---------------------------------------------------------------
    def frame(self, elem: ET.Element, path: str) -> None:
        """A body, ground or offset frame: its geometry and wrap objects."""
        f = self.of(path, ".")
        for g in _children(elem.find("attached_geometry")):
            _scale_vector(g, "scale_factors", f, _ONE)
        for w in _objects(elem, "WrapObjectSet"):
            self.wrap_object(w, f)

    def offset_frames(self) -> list[tuple[ET.Element, str]]:
        """Every PhysicalOffsetFrame with its component path, where OpenSim
        4 documents put them (a joint's frames, a body's components, the
        model's ComponentSet)."""
        out = []
        for j in _objects(self.m, "JointSet"):
            out += [(f, f"/jointset/{j.get('name')}") for f in _children(j.find("frames"))]
        for b in _objects(self.m, "BodySet"):
            out += [(f, f"/bodyset/{b.get('name')}") for f in _children(b.find("components"))]
        out += [(f, "/componentset") for f in _objects(self.m, "ComponentSet")]
        return [
            (f, f"{owner}/{f.get('name')}") for f, owner in out if f.tag == "PhysicalOffsetFrame"
        ]

    def wrap_object(self, w: ET.Element, f: np.ndarray) -> None:
        _scale_vector(w, "translation", f, np.zeros(3))
        obj = self.model.wrap_object(w.get("name", ""))
        rotation = rotation_body_xyz(_vector(w, "xyz_body_rotation", np.zeros(3)))
        a = wrap_dimension_factors(rotation, f)
        if w.tag == "WrapCylinder":
            _put(w, "radius", obj.radius * (a[0] + a[1]) / 2)
            _put(w, "length", obj.length * a[2])
        elif w.tag == "WrapSphere":
            _put(w, "radius", obj.radius * f.sum() / 3)
        elif w.tag == "WrapEllipsoid":
            _put(w, "dimensions", obj.dimensions * a)
        elif w.tag == "WrapTorus":
            _put(w, "inner_radius", obj.inner_radius * (a[0] + a[1]) / 2)
            _put(w, "outer_radius", obj.outer_radius * (a[0] + a[1]) / 2)

    # ---- joints and constraints -------------------------------------------------
    def custom_joint(self, j: ET.Element) -> None:
        path = f"/jointset/{j.get('name')}"
        f = self.of(path, _text(j, "socket_parent_frame"))
        for axis in j.findall("SpatialTransform/TransformAxis"):
            if not axis.get("name", "").startswith("translation"):
                continue
            fn = _function_element(axis)
            if fn is None or _is_degree_of_freedom(fn):
                continue
            a = np.abs(_vector(axis, "axis", np.array([1.0, 0.0, 0.0])))
            _multiply_function(axis, fn, float(a @ f))

    def coupler(self, c: ET.Element) -> None:
        name = _text(c, "dependent_coordinate_name")
        coordinate = self.model.coordinate(name)
        if coordinate.motion_type != "translational":
            return
        joint = next(j for j in self.model.joints if j.name == coordinate.joint)
        f = self.factors.get(joint.parent, _ONE)
        if not (f[0] == f[1] == f[2]):
            raise ModelFileError(
                self.source,
                f"<CoordinateCouplerConstraint name={c.get('name')!r}>",
                f"its translational dependent coordinate {name!r} sits in body {joint.parent!r}, "
                f"scaled non-uniformly ({format_numbers(f)}); OpenSim scales such couplers only "
                "uniformly",
            )
        _put(c, "scale_factor", _number(c, "scale_factor", 1.0) * f[0])

    # ---- stations ----------------------------------------------------------------
    def path_point(self, p: ET.Element, path: str) -> None:
        f = self.of(path, _text(p, "socket_parent_frame"))
        if p.tag != "MovingPathPoint":
            _scale_vector(p, "location", f, np.zeros(3))
            return
        for k, ax in enumerate("xyz"):
            holder = p.find(f"{ax}_location")
            if not _text(p, f"socket_{ax}_coordinate") or holder is None:
                continue  # OpenSim scales only the functions of a coordinate
            fn = _function_element(holder)
            if fn is not None:
                _multiply_function(holder, fn, f[k])

    # ---- the whole model ------------------------------------------------------------
    def scale(self, preserve_mass_distribution: bool, subject_mass: float | None) -> None:
        ground = self.m.find("Ground")
        if ground is not None:
            self.frame(ground, "/ground")
        bodies = {b.name: b for b in self.model.bodies}
        for b in _objects(self.m, "BodySet"):
            path = f"/bodyset/{b.get('name')}"
            self.frame(b, path)
            _put(b, "mass_center", bodies[b.get("name")].mass_center * self.of(path, "."))
        for f, path in self.offset_frames():
            _scale_vector(f, "translation", self.of(path, _text(f, "socket_parent")), np.zeros(3))
            self.frame(f, path)
        for j in _objects(self.m, "JointSet"):
            if j.tag == "CustomJoint":
                self.custom_joint(j)
        for force in _objects(self.m, "ForceSet"):
            for gp in force.findall("GeometryPath"):
                owner = f"/forceset/{force.get('name')}/{gp.get('name', 'geometrypath')}"
                for p in gp.findall("PathPointSet/objects/*"):
                    self.path_point(p, f"{owner}/{p.get('name')}")
        for mk in _objects(self.m, "MarkerSet"):
            f = self.of(f"/markerset/{mk.get('name')}", _text(mk, "socket_parent_frame"))
            _scale_vector(mk, "location", f, np.zeros(3))
        for c in _objects(self.m, "ConstraintSet"):
            if c.tag == "CoordinateCouplerConstraint":
                self.coupler(c)
        self.inertial(bodies, preserve_mass_distribution, subject_mass)

    def inertial(self, bodies: dict[str, Body], preserve: bool, subject_mass: float | None) -> None:
        elems = {b.get("name"): b for b in _objects(self.m, "BodySet")}
        mass, inertia = {}, {}
        for name in elems:
            body, f = bodies[name], self.factors.get(name, _ONE)
            mass[name], inertia[name] = scaled_inertia(body.inertia, body.mass, f, not preserve)
        total = sum(mass.values())
        if subject_mass is not None and subject_mass > 0 and total > 0:
            ratio = subject_mass / total
            mass = {k: v * ratio for k, v in mass.items()}
            inertia = {k: v * ratio for k, v in inertia.items()}
        for name, b in elems.items():
            _put(b, "mass", mass[name])
            i = inertia[name]
            _put(b, "inertia", [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def scale_document(
    root: ET.Element,
    factors: Mapping[str, np.ndarray],
    *,
    preserve_mass_distribution: bool = False,
    subject_mass: float | None = None,
    source: str | Path = "",
) -> ET.Element:
    """A scaled copy of an OpenSim 4 model document (see the module
    docstring); muscle lengths are left to :func:`scale_muscle_lengths`.

    Args:
        root: The ``<OpenSimDocument>`` element (not modified).
        factors: (3,) scale factors [-] by body name; bodies not named keep
            their size (OpenSim's factors 1).
        preserve_mass_distribution: Do not scale masses by the volume
            (f_x f_y f_z); inertias are still scaled to the new shape.
        subject_mass: Total mass [kg] the bodies are then scaled to; None
            or <= 0: no such scaling.
        source: The file, for error messages.

    Raises:
        ModelFileError: An OpenSim 3 document, factors for bodies the model
            lacks, a frame that cannot be found, or a translational
            coordinate coupler on a body scaled non-uniformly.
    """
    version = int(root.get("Version", "40000") or 40000)
    if version < 40000:
        raise ModelFileError(
            str(source),
            "<OpenSimDocument>",
            f"Version {version}: scaling needs an OpenSim 4 document; open the model in "
            "OpenSim 4 and save it",
        )
    out = copy.deepcopy(root)
    _Scaler(out, factors, str(source)).scale(preserve_mass_distribution, subject_mass)
    return out


def scale_muscle_lengths(root: ET.Element, model: Model, ratios: Mapping[str, float]) -> ET.Element:
    """A copy of `root` with each muscle's ``optimal_fiber_length`` and
    ``tendon_slack_length`` multiplied by its path length ratio (scaled /
    generic at the default pose) in `ratios`, for the muscle types of
    :data:`PATH_SCALED_MUSCLES`; `model` (read from `root`) gives their
    current values."""
    out = copy.deepcopy(root)
    for force in _objects(out.find("Model"), "ForceSet"):
        name = force.get("name", "")
        if force.tag not in PATH_SCALED_MUSCLES or name not in ratios:
            continue
        muscle = model.muscle(name)
        _put(force, "optimal_fiber_length", muscle.optimal_fiber_length * ratios[name])
        _put(force, "tendon_slack_length", muscle.tendon_slack_length * ratios[name])
    return out


# ---- XML helpers ---------------------------------------------------------------------


def _children(elem: ET.Element | None) -> list[ET.Element]:
    return [c for c in elem if c.tag is not ET.Comment] if elem is not None else []


def _objects(elem: ET.Element | None, set_tag: str) -> list[ET.Element]:
    return _children(elem.find(f"{set_tag}/objects")) if elem is not None else []


def _text(elem: ET.Element, tag: str) -> str:
    child = elem.find(tag)
    return (child.text or "").strip() if child is not None else ""


def _vector(elem: ET.Element, tag: str, default: np.ndarray) -> np.ndarray:
    text = _text(elem, tag)
    return np.array(text.split(), dtype=float) if text else np.array(default, dtype=float)


def _number(elem: ET.Element, tag: str, default: float) -> float:
    text = _text(elem, tag)
    return float(text) if text else default


def _put(elem: ET.Element, tag: str, values) -> None:
    child = elem.find(tag)
    if child is None:
        child = ET.SubElement(elem, tag)
    child.text = format_numbers(values)


def _scale_vector(elem: ET.Element, tag: str, f: np.ndarray, default: np.ndarray) -> None:
    _put(elem, tag, _vector(elem, tag, default) * f)


def _function_element(holder: ET.Element) -> ET.Element | None:
    """The function element a TransformAxis or a location holds (OpenSim
    4: named "function", or the one capitalised child)."""
    named = [c for c in _children(holder) if c.get("name") == "function"]
    found = named or [c for c in _children(holder) if c.tag[:1].isupper()]
    return found[0] if len(found) == 1 else None


def _is_degree_of_freedom(fn: ET.Element) -> bool:
    if fn.tag != "LinearFunction":
        return False
    coefficients = _vector(fn, "coefficients", np.array([1.0, 0.0]))
    return coefficients.size == 2 and coefficients[0] == 1.0 and coefficients[1] == 0.0


def _multiply_function(holder: ET.Element, fn: ET.Element, factor: float) -> None:
    """Multiply the function `fn` of `holder` by `factor`: a
    MultiplierFunction's ``scale``, else wrapped in a new one."""
    if fn.tag == "MultiplierFunction":
        _put(fn, "scale", _number(fn, "scale", 1.0) * factor)
        return
    index = list(holder).index(fn)
    wrapper = ET.Element("MultiplierFunction", {"name": fn.get("name", "function")})
    wrapper.text, wrapper.tail = fn.text, fn.tail
    inner = ET.SubElement(wrapper, "function")
    inner.text = fn.text
    holder.remove(fn)
    inner.append(fn)
    ET.SubElement(wrapper, "scale").text = format_numbers(factor)
    holder.insert(index, wrapper)
