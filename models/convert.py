"""Convert an `.osim` model into a folder a robotics toolchain reads:

- ``<name>.urdf``: links (the bodies, with mass, inertia and meshes) and
  one-degree-of-freedom joints (see :mod:`mrsolve.models.chain`);
- ``<name>.muscles.json``: the model's joints (which URDF joints make each
  one), the coordinates, the coupling of every URDF joint to the coordinate
  that drives it (e.g. the tibia translations as splines of the knee angle),
  the muscles with their parameters, path points (fixed, conditional and
  moving) and PathWraps, the markers, the wrap objects (type, body, frame,
  dimensions, quadrant, active) and the coordinate couplers;
- ``meshes/*.stl``: the bone meshes converted from VTP, referenced from the
  URDF visuals with their scale factors.

Every file is written to a temporary name first and renamed, so an
interrupted conversion leaves no half-written file.
:func:`mrsolve.models.conversion_reader.read_conversion` reads the two files
back into the same :class:`~mrsolve.models.model.Model` (same geometry).

Muscle file format 2 (``format_version``; SI units, angles in rad), beside
format 1's ``model``, ``source``, ``units``, ``gravity``, ``coordinates``,
``couplings``, ``muscles``, ``markers`` and ``ignored``:

- ``version``: the `.osim` document version;
- ``joints``: per model joint (model order, so ``ground`` then their child
  bodies are the model's bodies in order): ``name``, ``type`` (OpenSim class),
  ``parent``, ``child``, ``coordinates`` and ``urdf_joints``, the URDF joints
  that make it from parent to child (its moving ones, then the fixed one);
- per muscle, ``ignore_tendon_compliance`` and ``wraps``: ``name``,
  ``wrap_object``, ``method``, ``range`` (1-based path point indices);
- ``wrap_objects``: ``name``, ``type`` (``WrapCylinder``, ``WrapSphere``,
  ``WrapEllipsoid``, ``WrapTorus``), ``body``, ``frame`` (``translation``
  [m] and row-major ``rotation`` matrix of the wrap frame in the body),
  ``quadrant`` (``all``, ``+x`` ... ``-z``), ``active`` and the type's
  dimensions (:data:`WRAP_DIMENSIONS`) [m];
- ``couplers``: ``name``, ``dependent``, ``independent`` (a list),
  ``scale_factor`` and ``function`` (``Function.to_dict()``).
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .chain import urdf_joints
from .exceptions import ModelFileError
from .files import not_a_file, write_atomic
from .meshes import read_vtp, write_stl
from .model import ConditionalPathPoint, Model, MovingPathPoint, Quadrant, WrapObject
from .osim import read_osim
from .paths import cache_dir
from .urdf import urdf_xml

__all__ = [
    "Conversion",
    "FORMAT_VERSION",
    "WRAP_DIMENSIONS",
    "convert",
    "cached_conversion",
    "geometry_search_path",
    "muscle_document",
    "quadrant_name",
]

#: Version of the muscle file's layout (2: joints, wrap objects, PathWraps,
#: couplers).
FORMAT_VERSION = 2
#: The dimensions each wrap type writes, by OpenSim class name [m].
WRAP_DIMENSIONS: dict[str, tuple[str, ...]] = {
    "WrapCylinder": ("radius", "length"),
    "WrapSphere": ("radius",),
    "WrapEllipsoid": ("dimensions",),
    "WrapTorus": ("inner_radius", "outer_radius"),
}


@dataclass(frozen=True)
class Conversion:
    """What :func:`convert` wrote.

    Attributes:
        urdf: The URDF file.
        muscles: The muscle file (JSON).
        meshes: Converted mesh files.
        missing_meshes: Mesh file names of the model that were not found.
    """

    urdf: Path
    muscles: Path
    meshes: tuple[Path, ...]
    missing_meshes: tuple[str, ...]


def geometry_search_path(model_path: Path, extra: tuple[Path, ...] = ()) -> tuple[Path, ...]:
    """Folders searched for mesh files, in order: `extra`, ``$MRSOLVE_GEOMETRY``
    (``os.pathsep``-separated), then as OpenSim does, the model's folder and
    its ``Geometry``/``geometry`` subfolders and those of its parent folder."""
    env = tuple(Path(p) for p in os.environ.get("MRSOLVE_GEOMETRY", "").split(os.pathsep) if p)
    here = model_path.resolve().parent
    local = (here, here / "Geometry", here / "geometry", here.parent / "Geometry")
    return (*extra, *env, *local, here.parent / "geometry")


def _find_mesh(name: str, search: tuple[Path, ...]) -> Path | None:
    for folder in search:
        p = folder / name
        if p.is_file():
            return p
    return None


def _up_to_date(dst: Path, src: Path) -> bool:
    """Whether `dst` exists and is newer than `src`, as
    :func:`~mrsolve.models.meshes.convert_mesh` checks."""
    try:
        return dst.stat().st_mtime_ns > src.stat().st_mtime_ns
    except OSError:
        return False


def _vec(a) -> list[float]:
    return [float(v) for v in np.ravel(a)]


def quadrant_name(quadrant: Quadrant) -> str:
    """OpenSim's name of a quadrant: ``all``, ``+x``, ``-y``, ..."""
    if quadrant == "all":
        return "all"
    axis, sign = quadrant
    return f"{'+' if sign > 0 else '-'}{'xyz'[axis]}"


def _wrap_object(w: WrapObject) -> dict:
    kind = type(w).__name__
    d = {
        "name": w.name,
        "type": kind,
        "body": w.body,
        "frame": {
            "translation": _vec(w.frame.translation),
            "rotation": [_vec(row) for row in w.frame.rotation],
        },
        "quadrant": quadrant_name(w.quadrant),
        "active": w.active,
    }
    for key in WRAP_DIMENSIONS[kind]:
        value = getattr(w, key)
        d[key] = _vec(value) if np.ndim(value) else float(value)
    return d


def muscle_document(model: Model) -> dict:
    """The muscle file's content (JSON-serialisable; format in the module
    documentation)."""
    urdf = urdf_joints(model)
    chains: dict[str, list[str]] = {j.name: [] for j in model.joints}
    for u in urdf:
        chains[u.model_joint].append(u.name)
    joints = [
        {
            "name": j.name,
            "type": j.type,
            "parent": j.parent,
            "child": j.child,
            "coordinates": list(j.coordinates),
            "urdf_joints": chains[j.name],
        }
        for j in model.joints
    ]
    coords = [
        {
            "name": c.name,
            "joint": c.joint,
            "motion_type": c.motion_type,
            "default_value": c.default_value,
            "range": list(c.range),
            "locked": c.locked,
            "clamped": c.clamped,
        }
        for c in model.coordinates
    ]
    couplings = [
        {
            "urdf_joint": j.name,
            "type": j.type,
            "model_joint": j.model_joint,
            "coordinate": j.coordinate,
            "function": j.function.to_dict(),
        }
        for j in urdf
        if j.type != "fixed"
    ]
    muscles = []
    for m in model.muscles:
        points = []
        for p in m.path:
            d = {"name": p.name, "body": p.body, "location": _vec(p.location)}
            if isinstance(p, ConditionalPathPoint):
                d.update(type="conditional", coordinate=p.coordinate, range=list(p.range))
            elif isinstance(p, MovingPathPoint):
                d.update(
                    type="moving",
                    coordinates=list(p.coordinates),
                    functions=[f.to_dict() for f in p.functions],
                )
            else:
                d["type"] = "fixed"
            points.append(d)
        muscles.append(
            {
                "name": m.name,
                "type": m.type,
                "max_isometric_force": m.max_isometric_force,
                "optimal_fiber_length": m.optimal_fiber_length,
                "tendon_slack_length": m.tendon_slack_length,
                "pennation_angle_at_optimal": m.pennation_angle_at_optimal,
                "max_contraction_velocity": m.max_contraction_velocity,
                "activation_time_constant": m.activation_time_constant,
                "deactivation_time_constant": m.deactivation_time_constant,
                "properties": m.properties,
                "ignore_tendon_compliance": m.ignore_tendon_compliance,
                "path": points,
                "wraps": [
                    {
                        "name": w.name,
                        "wrap_object": w.wrap_object,
                        "method": w.method,
                        "range": list(w.range),
                    }
                    for w in m.wraps
                ],
            }
        )
    return {
        "format_version": FORMAT_VERSION,
        "model": model.name,
        "source": model.source,
        "version": model.version,
        "units": "SI: m, kg, N, s; angles in rad",
        "gravity": _vec(model.gravity),
        "joints": joints,
        "coordinates": coords,
        "couplings": couplings,
        "muscles": muscles,
        "markers": [
            {"name": mk.name, "body": mk.body, "location": _vec(mk.location)}
            for mk in model.markers
        ],
        "wrap_objects": [_wrap_object(w) for w in model.wrap_objects],
        "couplers": [
            {
                "name": k.name,
                "dependent": k.dependent,
                "independent": list(k.independent),
                "scale_factor": k.scale_factor,
                "function": k.function.to_dict(),
            }
            for k in model.couplers
        ],
        "ignored": list(model.ignored),
    }


def convert(
    model: Model | str | Path,
    out_dir: str | Path,
    *,
    geometry_dirs: tuple[Path, ...] = (),
    ignore_unsupported: bool = False,
) -> Conversion:
    """Convert a model (or `.osim` file) into `out_dir` (created if needed).

    A mesh file that cannot be found is a warning, not an error: its visual is
    left out of the URDF. A malformed mesh raises :class:`ModelFileError`
    before anything is written.
    """
    if not isinstance(model, Model):
        model = read_osim(model, ignore_unsupported=ignore_unsupported)
    out = Path(out_dir)
    search = geometry_search_path(Path(model.source), tuple(Path(p) for p in geometry_dirs))
    names = sorted({g.file for b in model.bodies for g in b.meshes})
    # Read every mesh before writing anything, so that a malformed one leaves
    # no partial conversion behind; meshes converted before and newer than
    # their source are kept as they are.
    mapping, pending, missing = {}, [], []
    for name in names:
        src = _find_mesh(name, search)
        if src is None:
            missing.append(name)
            continue
        dst = out / "meshes" / f"{src.stem}.stl"
        mesh = None if _up_to_date(dst, src) else read_vtp(src)
        mapping[name] = f"meshes/{dst.name}"
        pending.append((dst, mesh))
    urdf_text = urdf_xml(model, mapping)
    muscles_text = json.dumps(muscle_document(model), indent=1)
    try:
        (out / "meshes").mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ModelFileError(str(out), "", f"cannot create output folder ({e.strerror})") from e
    written = []
    for dst, mesh in pending:
        written.append(dst if mesh is None else write_stl(mesh, dst))
    if missing:
        warnings.warn(
            f"{model.source}: {len(missing)} mesh file(s) not found ({', '.join(missing[:6])}"
            f"{' ...' if len(missing) > 6 else ''}); searched {', '.join(map(str, search))}",
            stacklevel=2,
        )
    urdf_path = out / f"{model.name}.urdf"
    muscles_path = out / f"{model.name}.muscles.json"
    write_atomic(urdf_path, urdf_text)
    write_atomic(muscles_path, muscles_text)
    return Conversion(urdf_path, muscles_path, tuple(written), tuple(missing))


def cached_conversion(osim_path: str | Path, *, ignore_unsupported: bool = False) -> Conversion:
    """Convert on demand into the cache (:func:`mrsolve.models.paths.cache_dir`),
    keyed by the file's absolute path and content; reuse an earlier conversion."""
    p = Path(osim_path).resolve()
    if problem := not_a_file(p, "an OpenSim model .osim"):
        raise ModelFileError(str(p), "", problem)
    key = hashlib.sha1(str(p).encode() + p.read_bytes() + bytes([FORMAT_VERSION])).hexdigest()
    out = cache_dir() / "models" / f"{p.stem}-{key[:12]}"
    model = read_osim(p, ignore_unsupported=ignore_unsupported)
    urdf, muscles = out / f"{model.name}.urdf", out / f"{model.name}.muscles.json"
    if urdf.is_file() and muscles.is_file():
        return Conversion(urdf, muscles, tuple(sorted((out / "meshes").glob("*.stl"))), ())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return convert(model, out)
