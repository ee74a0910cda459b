"""From files to results: the kinematics layer's file-level operations, as
used by the ``mrsolve geometry``, ``id`` and ``fk`` commands and by the
optimal control problem.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.models.model import Model

from .external_loads import read_external_loads
from .filtering import cutoff_frequency, frames_needed, prepare_coordinates
from .inverse_dynamics import applied_loads, inverse_dynamics
from .motion import Motion, load_motion
from .muscle_paths import PathGeometry, body_kinematics, path_geometry
from .storage import Table

__all__ = [
    "Motion",
    "load_motion",
    "geometry_tables",
    "inverse_dynamics_table",
    "body_tables",
    "geometry_files",
    "coordinate_splines",
    "generalized_force_label",
]


def _check_motion(function: str, motion) -> None:
    """TypeError for a `motion` argument that is not a Motion."""
    if not isinstance(motion, Motion):
        raise TypeError(
            f"{function}(motion, ...): expected a Motion, got {type(motion).__name__}; "
            "load one with load_motion(model_path, motion_path)"
        )


def coordinate_splines(motion: Motion, cutoff_hz: float | None):
    """Splines of the model coordinates (all of them, model order) after
    OpenSim's ID preparation (pad, low-pass at `cutoff_hz`, natural quintic
    spline); locked coordinates held at their defaults. A motion with too
    few frames for that spline is refused (DataFileError)."""
    model, table = motion.model, motion.table
    cutoff = cutoff_frequency(cutoff_hz)
    need = frames_needed(cutoff)
    if table.n_rows < need:
        how = (
            "the quintic spline OpenSim fits through the coordinates"
            if cutoff is None
            else f"with the {cutoff:g} Hz low-pass filter, which pads them for the quintic "
            f"spline OpenSim fits; {frames_needed(None)} without the filter"
        )
        raise DataFileError(
            table.source or "motion",
            f"{table.n_rows} frame{'s' if table.n_rows > 1 else ''} in the motion; velocities "
            f"need at least {need} ({how})",
        )
    splines = prepare_coordinates(
        table.times,
        table.data,
        cutoff,
        labels=table.labels,
        rotational_labels=motion.rotational_labels(),
        in_degrees=table.in_degrees,
    )
    cols = {lab: k for k, lab in enumerate(table.labels)}

    def evaluate(times: np.ndarray, order: int) -> np.ndarray:
        values = splines.evaluate(times, order)
        out = np.zeros((times.size, len(model.coordinates)))
        for k, c in enumerate(model.coordinates):
            if c.locked or c.name not in cols:
                out[:, k] = c.default_value if order == 0 else 0.0
            else:
                out[:, k] = values[:, cols[c.name]]
        return out

    return splines, evaluate


def geometry_tables(
    motion: Motion,
    t0: float | None = None,
    t1: float | None = None,
    cutoff_hz: float | None = None,
) -> tuple[PathGeometry, np.ndarray]:
    """Muscle path geometry at the motion's frames within [t0, t1].

    Lengths and moment arms use the coordinates as the file gives them (as
    OpenSim's references do); velocities use the time derivative of the
    coordinates' natural quintic spline (low-passed first at `cutoff_hz` [Hz]
    if given). Returns the geometry and the frame times [s].
    """
    _check_motion("geometry_tables", motion)
    idx = motion.window(t0, t1)
    times = motion.table.times[idx]
    _, evaluate = coordinate_splines(motion, cutoff_hz)
    q = motion.q[idx]
    geo = path_geometry(motion.skeleton, q, evaluate(times, 1))
    return geo, times


def generalized_force_label(model: Model, coordinate: str) -> str:
    """OpenSim's ID column name: ``<coordinate>_moment`` for rotational
    coordinates, ``_force`` for all others (coupled ones included, as
    InverseDynamicsTool labels them)."""
    c = model.coordinate(coordinate)
    return f"{c.name}_{'moment' if c.motion_type == 'rotational' else 'force'}"


def inverse_dynamics_table(
    motion: Motion,
    loads_path: str | Path | None,
    t0: float | None = None,
    t1: float | None = None,
    cutoff_hz: float | None = 6.0,
) -> Table:
    """Generalized forces over [t0, t1] [s] as OpenSim's InverseDynamicsTool
    computes them: coordinates low-passed at `cutoff_hz` [Hz] (None or < 0: no
    filter), velocities and accelerations from their quintic splines, the
    external loads of `loads_path` applied. Rows at OpenSim's frame times."""
    _check_motion("inverse_dynamics_table", motion)
    motion.window(t0, t1)
    splines, evaluate = coordinate_splines(motion, cutoff_hz)
    times = splines.frame_times(
        motion.table.times[0] if t0 is None else t0, motion.table.times[-1] if t1 is None else t1
    )
    q, qd, qdd = evaluate(times, 0), evaluate(times, 1), evaluate(times, 2)
    loads = ()
    if loads_path is not None:
        loads = applied_loads(motion.skeleton, read_external_loads(loads_path), times, q)
    tau = inverse_dynamics(motion.skeleton, q, qd, qdd, loads)
    labels = tuple(generalized_force_label(motion.model, c) for c in motion.model.coordinate_names)
    return Table(times, labels, tau, name="Inverse Dynamics Generalized Forces")


def body_tables(motion: Motion, t0=None, t1=None) -> tuple[Table, Table]:
    """Body origins [m] and rotation matrices (row-major) in ground, as tables
    with OpenSim's reference column names (``<body>_x``, ``<body>_R00``)."""
    _check_motion("body_tables", motion)
    idx = motion.window(t0, t1)
    times = motion.table.times[idx]
    fk = body_kinematics(motion.skeleton, motion.q[idx], jacobians=False)
    bodies = motion.model.body_names[1:]
    origins = fk.origins[:, 1:].reshape(times.size, -1)
    rotations = fk.rotations[:, 1:].reshape(times.size, -1)
    olab = tuple(f"{b}_{ax}" for b in bodies for ax in "xyz")
    rlab = tuple(f"{b}_R{i}{j}" for b in bodies for i in range(3) for j in range(3))
    return Table(times, olab, origins, name="body_origins"), Table(
        times, rlab, rotations, name="body_rotations"
    )


def geometry_files(motion: Motion, geo: PathGeometry, times: np.ndarray) -> dict[str, Table]:
    """The geometry command's files, by name: l_MT, v_MT and one moment-arm
    file per coordinate that some muscle spans (all-zero files are left out,
    as in OpenSim's references)."""
    names = motion.model.muscle_names
    out = {
        "muscle_tendon_length.sto": Table(times, names, geo.length, name="muscle_tendon_length"),
        "muscle_tendon_velocity.sto": Table(
            times, names, geo.velocity, name="muscle_tendon_velocity"
        ),
    }
    for k, c in enumerate(motion.model.coordinate_names):
        arm = geo.moment_arm[:, :, k]
        if np.any(np.abs(arm) > 1e-9):
            out[f"moment_arm_{c}.sto"] = Table(times, names, arm, name=f"moment_arm_{c}")
    return out
