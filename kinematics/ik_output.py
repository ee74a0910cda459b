"""Inverse kinematics results in the files OpenSim 4.6's
InverseKinematicsTool writes.

- The motion (``.mot``): header ``Coordinates``, ``version=1``, ``nRows``,
  ``nColumns``, ``inDegrees=yes``, the Kinematics analysis' description
  (a blank line, two lines on units, a blank line), ``endheader``; then
  ``time`` and every coordinate in OpenSim's CoordinateSet order (joints
  in the file's order, a CustomJoint's coordinates in the order its
  spatial transform names them); every value printed ``%16.8f``.
  Rotational coordinates are in degrees; translational ones in metres and,
  OpenSim's quirk, coupled ones (``knee_angle_r_beta``) in radians,
  whatever the header says.
- The marker errors (``<name>_marker_errors.sto``): ``Model Marker Errors
  from IK``, columns ``total_squared_error`` [m^2], ``marker_error_RMS``
  and ``marker_error_max`` [m], exactly OpenSim's four columns.
- OpenSim only logs which marker has the largest error. Its name has no
  place in a ``.sto`` of numbers, so mrsolve adds
  ``<name>_marker_errors_by_marker.sto``: one column per marker in use (in
  OpenSim's order), its distance [m] in each frame (0 where the marker is
  missing, as OpenSim counts it). The worst marker of a frame is the column
  that holds ``marker_error_max``; :attr:`IKResult.worst_marker` names it.
- With ``marker_locations``, ``<name>_model_marker_locations.sto``:
  ``Model Marker Locations from IK``, columns ``<marker>_tx``, ``_ty``,
  ``_tz`` [m], as OpenSim's ``report_marker_locations`` writes.

``<name>`` is the motion file's stem (``ik_walk.mot`` ->
``ik_walk_marker_errors.sto``), as the shared reference files are named.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import Model

from .inverse_kinematics import IKResult
from .storage import Table, write_sto_files

__all__ = [
    "opensim_coordinate_order",
    "ik_motion_table",
    "marker_errors_table",
    "marker_distances_table",
    "model_marker_table",
    "write_ik_results",
    "MOTION_DESCRIPTION",
]

#: What OpenSim's Kinematics analysis writes between ``inDegrees`` and
#: ``endheader`` of an IK motion.
MOTION_DESCRIPTION = (
    "\nUnits are S.I. units (second, meters, Newtons, ...)\n"
    "If the header above contains a line with 'inDegrees', this indicates whether "
    "rotational values are in degrees (yes) or radians (no).\n\n"
)
# OpenSim's Storage prints every number with "%16.8f".
_NUMBER = "16.8f"


def opensim_coordinate_order(model: Model) -> tuple[str, ...]:
    """The model's coordinates in OpenSim's CoordinateSet order: joints in
    the order of the file (``JointSet``, or for an OpenSim 3 document the
    ``BodySet`` bodies' joints), a CustomJoint's coordinates in the order of
    its spatial transform's axes (as OpenSim reorders them), other joints'
    as listed. The file order is the model's ``joints_in_file`` or, for a
    model not read from its ``.osim`` (a conversion), read from its source;
    model order when that cannot be read."""
    by_name = {j.name: j for j in model.joints}
    order: list[str] = []
    in_file = model.joints_in_file or _joints_in_file(model.source)
    for name in in_file or [j.name for j in model.joints]:
        joint = by_name.get(name)
        if joint is None:
            continue
        names = list(joint.coordinates)
        if joint.type == "CustomJoint":
            named = list(dict.fromkeys(a.coordinate for a in joint.axes if a.coordinate))
            names = named + [c for c in names if c not in named]
        order += [c for c in names if c not in order]
    return tuple(order) + tuple(c for c in model.coordinate_names if c not in order)


def _joints_in_file(source: str) -> list[str]:
    try:
        root = ET.parse(source).getroot()
    except (ET.ParseError, OSError):
        return []
    m = root.find("Model") if root.tag == "OpenSimDocument" else None
    if m is None:
        return []
    joints = m.find("JointSet/objects")
    if joints is not None:
        return [j.get("name", "") for j in joints]
    bodies = m.find("BodySet/objects")
    out = []
    for b in list(bodies) if bodies is not None else []:
        holder = b.find("Joint")
        if holder is not None and len(holder):
            out.append(holder[0].get("name", ""))
    return out


def ik_motion_table(result: IKResult) -> Table:
    """The motion as OpenSim writes it: OpenSim's coordinate order,
    rotational coordinates in [deg], translational [m], coupled [rad]."""
    model = result.model
    names = opensim_coordinate_order(model)
    columns = []
    for name in names:
        values = result.coordinate(name)
        if model.coordinate(name).motion_type == "rotational":
            values = np.degrees(values)
        columns.append(values)
    return Table(result.times, names, np.column_stack(columns), True, "Coordinates")


def marker_errors_table(result: IKResult) -> Table:
    """OpenSim's marker errors per frame [m^2, m, m]."""
    data = np.column_stack([result.total_squared_error, result.rms_error, result.max_error])
    return Table(
        result.times,
        ("total_squared_error", "marker_error_RMS", "marker_error_max"),
        data,
        False,
        "Model Marker Errors from IK",
    )


def marker_distances_table(result: IKResult) -> Table:
    """Each marker's distance to its measurement per frame [m] (0 where
    missing), markers in OpenSim's order."""
    return Table(
        result.times,
        result.marker_names,
        np.sqrt(result.squared_errors),
        False,
        "Model Marker Errors from IK, by marker",
    )


def model_marker_table(result: IKResult) -> Table:
    """The model markers in ground [m], OpenSim's ``_tx _ty _tz`` columns."""
    labels = tuple(f"{n}_{ax}" for n in result.marker_names for ax in ("tx", "ty", "tz"))
    n = result.times.size
    return Table(
        result.times,
        labels,
        result.model_markers.reshape(n, -1),
        False,
        "Model Marker Locations from IK",
    )


def write_ik_results(
    out_dir: str | os.PathLike[str],
    result: IKResult,
    motion_name: str = "ik.mot",
    *,
    marker_locations: bool = False,
) -> list[Path]:
    """Write the motion, the marker errors (OpenSim's and by marker) and,
    with `marker_locations`, the model markers, into `out_dir` (created if
    needed). Returns the paths written.

    Raises:
        DataFileError: The folder cannot be created or written, the
            motion name is not a plain file name, or a table holds NaN
            (nothing is written then).
    """
    out = Path(out_dir)
    if Path(motion_name).name != motion_name or not motion_name:
        raise DataFileError(
            str(out / motion_name), "the motion name must be a file name, without folders"
        )
    stem = Path(motion_name).stem
    files = [
        (motion_name, ik_motion_table(result), MOTION_DESCRIPTION),
        (f"{stem}_marker_errors.sto", marker_errors_table(result), ""),
        (f"{stem}_marker_errors_by_marker.sto", marker_distances_table(result), ""),
    ]
    if marker_locations:
        files.append((f"{stem}_model_marker_locations.sto", model_marker_table(result), ""))
    number = {"time_format": _NUMBER, "value_format": _NUMBER}
    return write_sto_files(
        out, {name: (table, {**number, "description": text}) for name, table, text in files}
    )
