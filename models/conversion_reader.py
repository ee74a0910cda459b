"""Read a conversion (the URDF + muscle file of
:func:`mrsolve.models.convert.convert`) back into a
:class:`~mrsolve.models.model.Model` with the geometry of the `.osim` it
was made from.

The URDF gives the bodies (its links: mass [kg], centre of mass [m],
inertia [kg m^2], meshes as the URDF names them) and the joint geometry
(origins and axes, read by :func:`mrsolve.models.urdf_reader.read_urdf`);
the muscle file (format :data:`~mrsolve.models.convert.FORMAT_VERSION`)
which URDF joints make each model joint, the coordinates, the function of
the coordinate that drives each moving URDF joint, the muscles, markers,
wrap objects and couplers.

A model joint is the chain of its URDF joints,
``X = O_1 M_1(q) O_2 M_2(q) ... M_k(q) O_f``, with fixed origins ``O`` and
``M_i`` a translation along, or rotation about, the URDF axis by
``f_i(q_{c_i})``. It is rebuilt as ``parent_offset = O_1``,
``child_offset = O_f^-1`` and the moving axes, each origin between two of
them entering as constant axes (a translation by ``|v|`` along ``v/|v|``, a
rotation by its angle about its axis) and zero constants where the URDF
names show the `.osim` had constant axes, so that
:func:`mrsolve.models.chain.urdf_joints` of the model gives back the same
URDF joints: same names, the same origins to rounding (1e-16). As mrsolve
writes them, a chain's translations come before its rotations, an origin
between two translations does not turn and one between two rotations does
not move; a URDF that breaks this is refused.

Mesh files keep the URDF's names (``meshes/femur_r.stl``, relative to the
URDF's folder). ``Model.source`` is the muscle file.

Refused with :class:`~mrsolve.models.exceptions.ModelFileError` (one line
naming the file, the entry and what is wrong): a missing or malformed file,
another format version, a URDF of another model or whose joints do not
make the muscle file's joints, entries with missing or malformed values,
and names (bodies, coordinates, wrap objects) the model does not have.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .convert import FORMAT_VERSION, WRAP_DIMENSIONS
from .exceptions import ModelFileError
from .files import not_a_file
from .functions import Constant, Function, function_from_dict
from .model import (
    ConditionalPathPoint,
    Coordinate,
    CoordinateCoupler,
    Joint,
    Marker,
    Model,
    MovingPathPoint,
    Muscle,
    PathPoint,
    PathWrap,
    Quadrant,
    Transform,
    TransformAxis,
    WrapObject,
    frozen_array,
)
from .osim import WRAP_TYPES, muscle_parameter_problem
from .urdf_reader import read_urdf

__all__ = ["read_conversion", "ORIGIN_TOLERANCE"]

#: An origin between two moving URDF joints of one model joint counts as
#: not turning (not moving) when its rotation is within this of the identity
#: (its translation within this of zero) [-] ([m]): mrsolve writes exact
#: identities there, a tolerance only forgives hand edits at rounding level.
ORIGIN_TOLERANCE = 1e-12

_MOTION_TYPES = ("rotational", "translational", "coupled")
_METHODS = ("hybrid", "midpoint", "axial")
_KIND = {"revolute": "rotation", "prismatic": "translation"}
# Axes that only fill a slot (a constant axis of the .osim that was zero).
_PAD = {
    "rotation": TransformAxis("rotation", frozen_array([1.0, 0.0, 0.0]), None, Constant(0.0)),
    "translation": TransformAxis("translation", frozen_array([1.0, 0.0, 0.0]), None, Constant(0.0)),
}


def read_conversion(urdf_path: str | Path, muscles_path: str | Path) -> Model:
    """The model of a conversion.

    Args:
        urdf_path: The ``<name>.urdf`` file.
        muscles_path: The ``<name>.muscles.json`` file beside it.

    Returns:
        The model: bodies in the order of the `.osim` model's, every joint,
        coordinate, muscle (path points, PathWraps), marker, wrap object and
        coupler as the `.osim` reader gave them; the geometry (body poses,
        path lengths and moment arms) equals the `.osim` model's to rounding.

    Raises:
        ModelFileError: See the module documentation.
    """
    muscles_path = Path(muscles_path)
    if problem := not_a_file(muscles_path, "a muscle file <name>.muscles.json"):
        raise ModelFileError(str(muscles_path), "", problem)
    try:
        text = muscles_path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ModelFileError(str(muscles_path), "", f"cannot read it ({e})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ModelFileError(
            str(muscles_path), "", f"malformed JSON (line {e.lineno}: {e.msg})"
        ) from None
    if not isinstance(doc, dict) or "format_version" not in doc:
        raise ModelFileError(
            str(muscles_path), "", "not a muscle file of mrsolve convert (no format_version)"
        )
    if doc["format_version"] != FORMAT_VERSION:
        raise ModelFileError(
            str(muscles_path),
            "format_version",
            f"{doc['format_version']!r}; this mrsolve reads format {FORMAT_VERSION}: convert "
            "the .osim model again (mrsolve convert MODEL.osim --out DIR)",
        )
    robot = read_urdf(urdf_path)
    return _Reader(muscles_path, Path(urdf_path), doc, robot).read()


class _Reader:
    """One muscle file and its URDF's robot; holds the names for messages."""

    def __init__(self, path: Path, urdf: Path, doc: dict, robot: Model):
        self.path = str(path)
        self.urdf = str(urdf)
        self.doc = doc
        self.robot = robot
        self.bodies: set[str] = set()
        self.coordinates: set[str] = set()

    def err(self, element: str, problem: str) -> ModelFileError:
        return ModelFileError(self.path, element, problem)

    @contextmanager
    def entry(self, element: str) -> Iterator[None]:
        """Turn a missing key or a value of the wrong kind in `element` into
        one ModelFileError naming it."""
        try:
            yield
        except KeyError as e:
            raise self.err(element, f"missing {e.args[0]!r}") from None
        except (TypeError, ValueError) as e:
            raise self.err(element, f"malformed value ({e})") from None

    def known(self, element: str, what: str, name, names: set[str]) -> None:
        if name not in names:
            raise self.err(element, f"{what} {name!r} is not in the model")

    def function(self, element: str, d) -> Function:
        try:
            return function_from_dict(d)
        except ValueError as e:
            raise self.err(element, str(e)) from None

    def read(self) -> Model:
        doc = self.doc
        with self.entry("model"):
            name = str(doc["model"])
        if name != self.robot.name:
            raise self.err(
                "model",
                f"{name!r}, but {self.urdf} is the URDF of {self.robot.name!r}: both files "
                "must come from one conversion",
            )
        joint_entries, coordinate_entries = self._list("joints"), self._list("coordinates")
        self.bodies = {"ground"} | {self._child(j) for j in joint_entries}
        coordinates = tuple(self.coordinate(c, joint_entries) for c in coordinate_entries)
        self.coordinates = {c.name for c in coordinates}
        couplings = self.couplings()
        joints = self.joints(joint_entries, couplings)
        links = {b.name: b for b in self.robot.bodies}
        bodies = tuple(links[b] for b in ("ground", *(j.child for j in joints)))
        wrap_objects = tuple(self.wrap_object(w) for w in self._list("wrap_objects"))
        names = {w.name for w in wrap_objects}
        if len(names) < len(wrap_objects):
            raise self.err("wrap_objects", "wrap object names must be unique")
        with self.entry("version"):
            version = int(doc["version"])
        with self.entry("gravity"):
            gravity = frozen_array(doc["gravity"], (3,))
        ignored = tuple(str(s) for s in self._list("ignored"))
        return Model(
            name=name,
            source=self.path,
            version=version,
            gravity=gravity,
            bodies=bodies,
            joints=joints,
            coordinates=coordinates,
            muscles=tuple(self.muscle(m, names) for m in self._list("muscles")),
            markers=tuple(self.marker(m) for m in self._list("markers")),
            ignored=ignored,
            wrap_objects=wrap_objects,
            couplers=tuple(self.coupler(k) for k in self._list("couplers")),
        )

    def _list(self, key: str) -> list:
        value = self.doc.get(key)
        if not isinstance(value, list):
            raise self.err(key, f"expected a list, found {type(value).__name__}")
        return value

    def _name(self, d, what: str) -> str:
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            raise self.err(what, f"entry without a name: {str(d)[:60]}")
        return d["name"]

    def _child(self, d) -> str:
        element = f"joint {self._name(d, 'joint')!r}"
        with self.entry(element):
            return str(d["child"])

    # ---- joints ---------------------------------------------------------------------
    def coordinate(self, d, joint_entries: list) -> Coordinate:
        element = f"coordinate {self._name(d, 'coordinate')!r}"
        with self.entry(element):
            lo, hi = (float(v) for v in d["range"])
            c = Coordinate(
                d["name"],
                str(d["joint"]),
                d["motion_type"],
                float(d["default_value"]),
                (lo, hi),
                bool(d["locked"]),
                bool(d["clamped"]),
            )
        if c.motion_type not in _MOTION_TYPES:
            raise self.err(
                element, f"motion_type {c.motion_type!r}; expected {', '.join(_MOTION_TYPES)}"
            )
        self.known(element, "joint", c.joint, {j.get("name") for j in joint_entries})
        return c

    def couplings(self) -> dict[str, tuple[str, str, Function]]:
        """URDF joint name -> (URDF type, coordinate, function)."""
        out = {}
        for d in self._list("couplings"):
            if not isinstance(d, dict):
                raise self.err("couplings", f"entry is not an object: {str(d)[:60]}")
            element = f"coupling of URDF joint {d.get('urdf_joint')!r}"
            with self.entry(element):
                urdf_type, coordinate = d["type"], d["coordinate"]
                function = self.function(element, d["function"])
                out[str(d["urdf_joint"])] = (urdf_type, coordinate, function)
            self.known(element, "coordinate", coordinate, self.coordinates)
        return out

    def joints(self, entries: list, couplings: dict) -> tuple[Joint, ...]:
        urdf = {j.name: j for j in self.robot.joints}
        used: set[str] = set()
        out = []
        for d in entries:
            element = f"joint {self._name(d, 'joint')!r}"
            with self.entry(element):
                chain_names = [str(n) for n in d["urdf_joints"]]
                jtype, parent, child = str(d["type"]), str(d["parent"]), str(d["child"])
                coordinates = tuple(str(c) for c in d["coordinates"])
            missing = [n for n in chain_names if n not in urdf]
            if missing or not chain_names:
                raise self.err(
                    element,
                    f"URDF joint {missing[0]!r} is not in {self.urdf}"
                    if missing
                    else "no urdf_joints",
                )
            twice = used.intersection(chain_names)
            if twice:
                raise self.err(element, f"URDF joint {sorted(twice)[0]!r} is in another joint")
            used.update(chain_names)
            for c in coordinates:
                self.known(element, "coordinate", c, self.coordinates)
            chain = [urdf[n] for n in chain_names]
            out.append(
                self.joint(element, d["name"], jtype, parent, child, coordinates, chain, couplings)
            )
        unused = [j.name for j in self.robot.joints if j.name not in used]
        if unused:
            raise self.err(
                "joints",
                f"URDF joint {unused[0]!r} of {self.urdf} belongs to no joint of the muscle file",
            )
        return tuple(out)

    def joint(self, element, name, jtype, parent, child, coordinates, chain, couplings) -> Joint:
        link = parent
        for u in chain:
            if u.parent != link:
                raise self.err(
                    element,
                    f"URDF joint {u.name!r} hangs from {u.parent!r}, expected {link!r} "
                    f"(the chain from {parent!r} to {child!r})",
                )
            link = u.child
        if link != child:
            raise self.err(element, f"its URDF joints end at {link!r}, not at its child {child!r}")
        *moving, last = chain
        if last.axes or any(not u.axes for u in moving):
            raise self.err(element, "expected moving URDF joints followed by one fixed URDF joint")
        kinds = [u.axes[0].kind for u in moving]
        if kinds != sorted(kinds, key=lambda k: k == "rotation"):
            raise self.err(element, "its prismatic URDF joints must come before its revolute ones")
        if not moving:
            return Joint(name, jtype, parent, child, last.parent_offset, Transform(), (), ())
        groups: dict[str, list[TransformAxis]] = {"rotation": [], "translation": []}
        for i, u in enumerate(moving):
            kind = kinds[i]
            if i > 0:
                self.fold(element, u, kinds[i - 1], kind, groups)
            urdf_type, coordinate, function = couplings.get(u.name, (None, None, None))
            if urdf_type is None or _KIND.get(urdf_type) != kind:
                raise self.err(
                    element,
                    f"URDF joint {u.name!r} needs a coupling of type "
                    f"{'revolute' if kind == 'rotation' else 'prismatic'}",
                )
            # Zero constant axes of the .osim leave gaps in the URDF names.
            slot = re.fullmatch(rf"{re.escape(name)}_{kind}(\d+)", u.name)
            group = groups[kind]
            if slot:
                group.extend([_PAD[kind]] * max(int(slot.group(1)) - 1 - len(group), 0))
            group.append(TransformAxis(kind, u.axes[0].axis, coordinate, function))
        axes = (*groups["rotation"], *groups["translation"])
        return Joint(
            name,
            jtype,
            parent,
            child,
            moving[0].parent_offset,
            last.parent_offset.inverse(),
            axes,
            coordinates,
        )

    def fold(self, element: str, u: Joint, before: str, kind: str, groups: dict) -> None:
        """The origin of moving URDF joint `u` (after one of kind `before`) as
        constant axes."""
        o = u.parent_offset
        turns = np.abs(o.rotation - np.eye(3)).max() > ORIGIN_TOLERANCE
        moves = np.abs(o.translation).max() > ORIGIN_TOLERANCE
        if (before == kind == "translation" and turns) or (before == kind == "rotation" and moves):
            raise self.err(
                element,
                f"the origin of URDF joint {u.name!r} "
                f"{'turns' if turns else 'moves'} between two {kind}s",
            )
        if moves:
            v = np.asarray(o.translation, dtype=float)
            size = float(np.linalg.norm(v))
            groups["translation"].append(
                TransformAxis("translation", frozen_array(v / size), None, Constant(size))
            )
        if turns:
            r = Rotation.from_matrix(o.rotation).as_rotvec()
            angle = float(np.linalg.norm(r))
            groups["rotation"].append(
                TransformAxis("rotation", frozen_array(r / angle), None, Constant(angle))
            )

    # ---- muscles, markers, wrap objects, couplers ----------------------------------------
    def point(self, element: str, d) -> PathPoint:
        element = f"{element} path point {d.get('name') if isinstance(d, dict) else d!r}"
        with self.entry(element):
            kind = d["type"]
            common = dict(
                name=str(d["name"]),
                body=str(d["body"]),
                location=frozen_array(d["location"], (3,)),
            )
            if kind == "conditional":
                lo, hi = (float(v) for v in d["range"])
                p = ConditionalPathPoint(**common, coordinate=str(d["coordinate"]), range=(lo, hi))
                used = [p.coordinate]
            elif kind == "moving":
                coords = tuple(None if c is None else str(c) for c in d["coordinates"])
                functions = tuple(self.function(element, f) for f in d["functions"])
                if len(coords) != 3 or len(functions) != 3:
                    raise self.err(element, "expected 3 coordinates and 3 functions (x, y, z)")
                p = MovingPathPoint(**common, functions=functions, coordinates=coords)
                used = [c for c in coords if c is not None]
            elif kind == "fixed":
                p, used = PathPoint(**common), []
            else:
                raise self.err(element, f"type {kind!r}; expected fixed, conditional or moving")
        self.known(element, "body", p.body, self.bodies)
        for c in used:
            self.known(element, "coordinate", c, self.coordinates)
        return p

    def muscle(self, d, wrap_objects: set[str]) -> Muscle:
        element = f"muscle {self._name(d, 'muscle')!r}"
        with self.entry(element):
            path = tuple(self.point(element, p) for p in d["path"])
            wraps = tuple(self.path_wrap(element, w, len(path), wrap_objects) for w in d["wraps"])
            optional = {
                k: None if d[k] is None else float(d[k])
                for k in ("activation_time_constant", "deactivation_time_constant")
            }
            m = Muscle(
                name=d["name"],
                type=str(d["type"]),
                max_isometric_force=float(d["max_isometric_force"]),
                optimal_fiber_length=float(d["optimal_fiber_length"]),
                tendon_slack_length=float(d["tendon_slack_length"]),
                pennation_angle_at_optimal=float(d["pennation_angle_at_optimal"]),
                max_contraction_velocity=float(d["max_contraction_velocity"]),
                **optional,
                path=path,
                properties={str(k): float(v) for k, v in d["properties"].items()},
                wraps=wraps,
                ignore_tendon_compliance=bool(d["ignore_tendon_compliance"]),
            )
        if len(path) < 2:
            raise self.err(element, f"its path has {len(path)} points, needs at least 2")
        # The .osim reader's checks (a hand-edited muscle file could break them).
        for f in fields(m):
            value = getattr(m, f.name)
            if isinstance(value, float) and (problem := muscle_parameter_problem(f.name, value)):
                raise self.err(element, problem)
        return m

    def path_wrap(self, element: str, d, n_points: int, wrap_objects: set[str]) -> PathWrap:
        element = f"{element} PathWrap {d.get('name') if isinstance(d, dict) else d!r}"
        with self.entry(element):
            first, last = (int(v) for v in d["range"])
            w = PathWrap(str(d["name"]), str(d["wrap_object"]), d["method"], (first, last))
        self.known(element, "wrap object", w.wrap_object, wrap_objects)
        if w.method not in _METHODS:
            raise self.err(element, f"method {w.method!r}; expected {', '.join(_METHODS)}")
        if max(first, last) > n_points or (first >= 1 and last >= 1 and first > last):
            raise self.err(
                element,
                f"range {first} {last}: expected 1-based first <= last <= {n_points} "
                "(or -1 for the first/last point)",
            )
        return w

    def marker(self, d) -> Marker:
        element = f"marker {self._name(d, 'marker')!r}"
        with self.entry(element):
            mk = Marker(d["name"], str(d["body"]), frozen_array(d["location"], (3,)))
        self.known(element, "body", mk.body, self.bodies)
        return mk

    def wrap_object(self, d) -> WrapObject:
        element = f"wrap object {self._name(d, 'wrap object')!r}"
        with self.entry(element):
            kind = d["type"]
            if kind not in WRAP_DIMENSIONS:
                raise self.err(element, f"type {kind!r}; expected {', '.join(WRAP_DIMENSIONS)}")
            frame = Transform(
                frozen_array(d["frame"]["rotation"], (3, 3)),
                frozen_array(d["frame"]["translation"], (3,)),
            )
            dims = {
                k: frozen_array(d[k], (3,)) if k == "dimensions" else float(d[k])
                for k in WRAP_DIMENSIONS[kind]
            }
            w = WRAP_TYPES[kind](
                name=d["name"],
                body=str(d["body"]),
                frame=frame,
                quadrant=self.quadrant(element, d["quadrant"]),
                active=bool(d["active"]),
                **dims,
            )
        self.known(element, "body", w.body, self.bodies)
        if not all(np.all(np.asarray(v) > 0) for v in dims.values()):
            raise self.err(element, f"dimensions {dims} must be positive [m]")
        return w

    def quadrant(self, element: str, name) -> Quadrant:
        if name == "all":
            return "all"
        if isinstance(name, str) and re.fullmatch(r"[+-][xyz]", name):
            return ("xyz".index(name[1]), 1 if name[0] == "+" else -1)
        raise self.err(element, f"quadrant {name!r}; expected all, +x, -x, +y, -y, +z or -z")

    def coupler(self, d) -> CoordinateCoupler:
        element = f"coupler {self._name(d, 'coupler')!r}"
        with self.entry(element):
            k = CoordinateCoupler(
                d["name"],
                tuple(str(c) for c in d["independent"]),
                str(d["dependent"]),
                self.function(element, d["function"]),
                float(d["scale_factor"]),
            )
        for c in (*k.independent, k.dependent):
            self.known(element, "coordinate", c, self.coordinates)
        if len(k.independent) != 1:
            raise self.err(element, f"{len(k.independent)} independent coordinates; expected 1")
        if not (np.isfinite(k.scale_factor) and k.scale_factor != 0):
            raise self.err(element, f"scale_factor {k.scale_factor}; expected a nonzero number")
        return k
