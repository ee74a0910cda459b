"""Model coordinates from a motion file (IK `.mot`), as OpenSim sets them.

Rotational columns of a file in degrees are converted to radians (only
those: OpenSim leaves translational and Coupled ones, such as the patella's
``knee_angle_r_beta``, as they are, and its IK writes them in radians); a
coordinate the file does not name keeps its default value, unless a
coordinate coupler sets it from its independent coordinate (as OpenSim's
assembly of the pose does); a locked coordinate stays at its default value;
a clamped coordinate is clipped to its range.
"""

from __future__ import annotations

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import Model

from .couplers import dependent_values
from .storage import Table

__all__ = ["coordinate_values", "check_motion"]


def check_motion(model: Model, table: Table) -> None:
    """Refuse a motion whose columns are not the model's coordinates, or that
    holds non-finite values."""
    names = set(model.coordinate_names)
    unknown = [lab for lab in table.labels if lab not in names]
    where = table.source or "motion"
    if unknown:
        raise DataFileError(
            where,
            f"columns {', '.join(unknown[:5])}{' ...' if len(unknown) > 5 else ''} are not "
            f"coordinates of model {model.name!r} (its coordinates: "
            f"{', '.join(model.coordinate_names)})",
        )
    if not any(lab in names for lab in table.labels):
        raise DataFileError(where, f"no column names a coordinate of model {model.name!r}")
    bad = np.argwhere(~np.isfinite(table.data))
    if bad.size:
        r, c = bad[0]
        raise DataFileError(
            where, f"non-finite value in column {table.labels[c]!r} at time {table.times[r]} s"
        )


def coordinate_values(model: Model, table: Table, *, respect_locks: bool = True) -> np.ndarray:
    """Coordinate values (n, n_coord) [rad or m] in model order.

    Args:
        model: The model.
        table: The motion; its ``in_degrees`` flag decides the unit of the
            rotational columns.
        respect_locks: Hold locked coordinates at their default value and clamp
            clamped ones, as OpenSim's ``Coordinate.setValue`` does.
    """
    check_motion(model, table)
    n = table.n_rows
    q = np.empty((n, len(model.coordinates)))
    for k, c in enumerate(model.coordinates):
        if c.name not in table.labels:
            q[:, k] = c.default_value
            continue
        v = np.array(table.column(c.name), dtype=float)
        if table.in_degrees and c.motion_type == "rotational":
            v = np.radians(v)
        if respect_locks and c.locked:
            v = np.full(n, c.default_value)
        elif respect_locks and c.clamped:
            v = np.clip(v, *c.range)
        q[:, k] = v
    missing = {k.dependent for k in model.couplers} - set(table.labels)
    return dependent_values(model, q, only=missing) if missing else q
