"""Model coordinates from a motion file (IK `.mot`), as OpenSim sets them.

Rotational columns of a file in degrees are converted to radians (only
those: OpenSim leaves translational and Coupled ones, such as the patella's
``knee_angle_r_beta``, as they are, and its IK writes them in radians); a
coordinate the file does not name keeps its default value, unless a
coordinate coupler sets it from its independent coordinate (as OpenSim's
assembly of the pose does); a locked coordinate stays at its default value;
a clamped coordinate is clipped to its range.

:class:`Motion` holds a model and a motion of it; its Pinocchio skeleton is
built when first used (a solve whose geometry is cached never builds it).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import Model
from mrsolve.models.osim import read_osim

from .couplers import dependent_values
from .storage import Table, read_table

if TYPE_CHECKING:
    from .skeleton import Skeleton

__all__ = [
    "coordinate_labels",
    "coordinate_values",
    "check_motion",
    "Motion",
    "load_motion",
    "IMPLAUSIBLE_COORDINATE",
]

#: The largest coordinate magnitude [rad or m] taken for a pose: a value
#: beyond it (a million radians, a thousand kilometres) is an export fault,
#: and computing with it only overflows into results that name no input.
IMPLAUSIBLE_COORDINATE = 1e6
#: A rotational coordinate of a file in radians beyond this, and beyond
#: twice its own range, is in degrees [rad] (two turns: no joint turns that
#: far, while a degree column of a gait trial passes 12.6 deg somewhere).
DEGREES_LIKE_RADIANS = 4.0 * math.pi


def coordinate_labels(table: Table) -> Table:
    """`table` with OpenSim 4 state paths as coordinate names: the column
    ``/jointset/<joint>/<coordinate>/value`` (a states file of Moco or of
    a forward simulation) is the coordinate's; its other state columns
    (speeds, muscle states) are then columns of no coordinate (ignored with
    the warning :func:`check_motion` gives), as OpenSim's AnalyzeTool reads
    such files."""
    labels = tuple(
        lab.rsplit("/", 2)[1] if lab.startswith("/") and lab.endswith("/value") else lab
        for lab in table.labels
    )
    return table if labels == table.labels else replace(table, labels=labels)


def _listed(names: list[str]) -> str:
    return f"{', '.join(names[:5])}{' ...' if len(names) > 5 else ''}"


def check_motion(model: Model, table: Table) -> None:
    """Check that a motion fits the model. Columns for coordinates the model
    lacks (a model of another version: arms, knee rotations) are ignored with
    a warning naming them, and so are the model's coordinates the file lacks
    (they keep their default values); both at once look like a renamed
    column and are refused, as are a file naming none of the model's
    coordinates, non-finite values, coordinate values beyond
    :data:`IMPLAUSIBLE_COORDINATE` and rotational ones of a file in radians
    beyond :data:`DEGREES_LIKE_RADIANS` and twice their range (degrees
    labelled radians) (DataFileError)."""
    names = set(model.coordinate_names)
    unknown = [lab for lab in table.labels if lab not in names]
    where = table.source or "motion"
    if not any(lab in names for lab in table.labels):
        raise DataFileError(where, f"no column names a coordinate of model {model.name!r}")
    set_elsewhere = {k.dependent for k in model.couplers}
    missing = [
        c.name
        for c in model.coordinates
        if c.name not in table.labels and not c.locked and c.name not in set_elsewhere
    ]
    if unknown and missing:
        raise DataFileError(
            where,
            f"columns {_listed(unknown)} are not coordinates of model {model.name!r}, and "
            f"its coordinates {_listed(missing)} are not in the file (renamed columns?)",
        )
    if unknown:
        warnings.warn(
            f"{where}: columns {_listed(unknown)} are not coordinates of model "
            f"{model.name!r}; ignored",
            stacklevel=4,
        )
    if missing:
        warnings.warn(
            f"{where}: coordinates {_listed(missing)} of model {model.name!r} are not in the "
            "file; held at their default values",
            stacklevel=4,
        )
    bad = np.argwhere(~np.isfinite(table.data))
    if bad.size:
        r, c = bad[0]
        raise DataFileError(
            where, f"non-finite value in column {table.labels[c]!r} at time {table.times[r]} s"
        )
    for k, label in enumerate(table.labels):
        if label not in names:
            continue
        coordinate = model.coordinate(label)
        rotational = coordinate.motion_type == "rotational"
        if rotational and not table.in_degrees:
            limit = max(DEGREES_LIKE_RADIANS, 2.0 * max(abs(v) for v in coordinate.range))
            if (r := _first_beyond(table.data[:, k], limit)) is not None:
                raise DataFileError(
                    where,
                    f"column {label!r} reaches {table.data[r, k]:g} at time {table.times[r]} s, "
                    f"but the file says inDegrees=no: that many radians is no pose (beyond "
                    f"{limit:.3g} rad), the values look like degrees; set inDegrees=yes in "
                    "its header",
                )
        degrees = table.in_degrees and rotational
        limit = IMPLAUSIBLE_COORDINATE * (180.0 / np.pi if degrees else 1.0)
        if (r := _first_beyond(table.data[:, k], limit)) is not None:
            raise DataFileError(
                where,
                f"data row {r + 1} (time {table.times[r]} s), column {label!r}: "
                f"{table.data[r, k]:g} {'deg' if degrees else 'rad or m'} is not a pose "
                f"(coordinates beyond {IMPLAUSIBLE_COORDINATE:g} rad or m are an export "
                "fault); fix or cut that row",
            )


def _first_beyond(values: np.ndarray, limit: float) -> int | None:
    """The first row whose magnitude exceeds `limit`, or None."""
    rows = np.flatnonzero(np.abs(values) > limit)
    return int(rows[0]) if rows.size else None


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


@dataclass(frozen=True, eq=False)
class Motion:
    """A model and a motion of it.

    Attributes:
        model: The model description.
        table: The motion file as read (degrees or radians as its header says).
        q: (n, n_coord) coordinates at ``table.times`` [rad or m], with locks
            and clamps applied as OpenSim does.
    """

    model: Model
    table: Table
    q: np.ndarray

    @cached_property
    def skeleton(self) -> Skeleton:
        """The model's Pinocchio skeleton (built on first use)."""
        from .skeleton import Skeleton  # Pinocchio, loaded only when needed

        return Skeleton.from_model(self.model)

    def window(self, t0: float | None, t1: float | None) -> np.ndarray:
        """Indices of the frames within [t0, t1] [s]; a NaN time, an end
        before the start, a range outside the motion or one holding no frame
        is refused (DataFileError)."""
        times = self.table.times
        covers = f"{times[0]} s to {times[-1]} s"
        # The messages name the Python argument and the command-line option.
        for option, t in (("t0 (--t0)", t0), ("t1 (--t1)", t1)):
            if t is not None and math.isnan(t):
                raise DataFileError(
                    self.table.source,
                    f"{option} is NaN; give a time [s] within the motion, {covers}",
                )
        lo = times[0] if t0 is None else t0
        hi = times[-1] if t1 is None else t1
        tol = 1e-6
        if hi < lo:
            raise DataFileError(self.table.source, f"t1 (--t1) {hi} s is before t0 (--t0) {lo} s")
        if lo < times[0] - tol or hi > times[-1] + tol:
            raise DataFileError(
                self.table.source,
                f"time range {lo} s to {hi} s lies outside the motion, which covers {covers}",
            )
        idx = np.flatnonzero((times >= lo - tol) & (times <= hi + tol))
        if idx.size == 0:
            before, after = times[times < lo][-1], times[times > hi][0]
            raise DataFileError(
                self.table.source,
                f"t0 (--t0) {lo} s to t1 (--t1) {hi} s holds no frame of the motion (the "
                f"nearest are {before} s and {after} s; the motion covers {covers}); widen the "
                "time range",
            )
        return idx

    def rotational_labels(self) -> set[str]:
        return {c.name for c in self.model.coordinates if c.motion_type == "rotational"}


def load_motion(
    model_path: str | Path, motion_path: str | Path, *, ignore_unsupported: bool = False
) -> Motion:
    """Read a model and a motion (`.mot`/`.sto`) and check they fit."""
    model = read_osim(model_path, ignore_unsupported=ignore_unsupported)
    table = coordinate_labels(read_table(motion_path))
    q = coordinate_values(model, table)  # checks that they fit
    return Motion(model, table, q)
