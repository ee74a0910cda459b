"""The geometry and the joint torques of a time window of a motion: what a
muscle redundancy problem is made of (computed before the optimization, as in
De Groote et al. 2016).

:func:`window_data` takes the motion's frames within [t0, t1], extended by a
few frames at each end where the motion has them, low-passes and splines the
coordinates as OpenSim's inverse dynamics does, and returns at those frames
every muscle's l_MT and v_MT, the moment arms about the chosen coordinates,
and the generalized forces of those coordinates, from inverse dynamics with
the external loads or from an inverse dynamics file.

With coordinate couplers (e.g. the patella's ``knee_angle_r_beta`` set by
``knee_angle_r``) the chosen coordinates must be independent ones: their
moment arms are those on the constraint manifold (``-(dl/dq_i + dl/dq_d
dq_d/dq_i)``, as OpenSim's computeMomentArm), and their generalized force
takes in the dependent coordinate's, ``tau_i + tau_d dq_d/dq_i`` (the
virtual work of the coupled motion; OpenSim's inverse dynamics reports the
two separately).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from mrsolve.models.exceptions import DataFileError, OptionError

from .couplers import coupler_jacobian, independent_coordinates
from .cubic_spline import cubic_spline
from .external_loads import loads_span, read_external_loads
from .filtering import cutoff_frequency
from .motion import Motion
from .storage import read_table

__all__ = ["MIN_WINDOW_FRAMES", "WindowData", "window_data"]

#: The fewest motion frames a window (padded) is made of: its geometry and
#: torques are splined through them, which takes two.
MIN_WINDOW_FRAMES = 2
#: Inverse dynamics may miss the window's ends by this fraction of its own
#: frame spacing (OpenSim writes its ID times rounded, e.g. -5e-07 s and
#: 2.4999985 s for 0 s to 2.5 s): the ends are then clipped onto the file's.
ID_TIME_TOLERANCE = 1e-3
#: A column of an inverse dynamics file named after a rotational coordinate
#: and within this of the coordinate's range everywhere looks like angles
#: [rad] (moments of a real trial leave the range somewhere).
ANGLE_RANGE_MARGIN = 0.1


@dataclass(frozen=True, eq=False)
class WindowData:
    """Geometry and torques at the frames of a window.

    Attributes:
        times: (n,) frame times [s].
        muscles: The model's muscle names (M), in model order.
        coordinates: The chosen coordinates (K).
        length: (n, M) muscle-tendon lengths l_MT [m].
        velocity: (n, M) lengthening velocities v_MT [m/s].
        moment_arm: (n, M, K) moment arms about the chosen coordinates [m]
            (or [-] about translational ones).
        torque: (n, K) generalized forces [N m or N].
        switches: Where a wrapped path switches between frames
            (:func:`~mrsolve.kinematics.path_switches.describe_switches` rows:
            muscle, wrap object, kind, time, length and moment-arm jumps,
            about the chosen coordinates).
    """

    times: np.ndarray
    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    length: np.ndarray
    velocity: np.ndarray
    moment_arm: np.ndarray
    torque: np.ndarray
    switches: tuple[dict, ...] = ()


def window_data(
    motion: Motion,
    coordinates: tuple[str, ...],
    t0: float | None,
    t1: float | None,
    *,
    pad_frames: int = 5,
    loads: str | Path | None = None,
    id_file: str | Path | None = None,
    cutoff_hz: float | None = 6.0,
) -> WindowData:
    """The data of the frames within [t0, t1] [s] plus `pad_frames` motion
    frames at each end (fewer where the motion ends).

    Args:
        motion: From :func:`mrsolve.kinematics.pipeline.load_motion`.
        coordinates: Coordinates whose moment arms and torques are wanted.
        t0, t1: The window [s] (None: the motion's first or last frame).
        pad_frames: Motion frames added at each end.
        loads: ExternalLoads `.xml` for inverse dynamics; or
        id_file: an inverse dynamics `.sto` (columns ``<coordinate>_moment``,
            ``_force`` or the coordinate's name) sampled at the frames.
        cutoff_hz: Low-pass cutoff of the coordinates [Hz]
            (:func:`~mrsolve.kinematics.filtering.cutoff_frequency`).
    """
    # The geometry and dynamics (Pinocchio) load here, not with the module:
    # a solve whose window is cached (:mod:`.window_cache`) never needs them.
    from .inverse_dynamics import applied_loads, inverse_dynamics
    from .muscle_paths import path_geometry
    from .path_switches import describe_switches
    from .pipeline import coordinate_splines

    model = motion.model
    free = independent_coordinates(model)
    for c in coordinates:
        try:
            model.coordinate(c)
        except KeyError as e:
            raise DataFileError(model.source, str(e.args[0])) from None
        if c not in free:
            (k,) = [k for k in model.couplers if k.dependent == c]
            raise OptionError(
                "coordinates",
                c,
                f"independent coordinates: {c} is set by a coupler from "
                f"{', '.join(k.independent)}; balance that one",
            )
        if c not in motion.table.labels:
            raise DataFileError(
                motion.table.source or "motion",
                f"no column for coordinate {c}, which --coordinates balances; its motion "
                "is needed (add the column, or balance other coordinates)",
            )
    if pad_frames < 0:
        raise OptionError("pad", pad_frames, "a number of frames >= 0")
    cutoff = cutoff_frequency(cutoff_hz)
    times_all = motion.table.times
    idx = motion.window(t0, t1)
    external = None if loads is None else read_external_loads(loads)
    # The padding stops where the motion ends, and where the loads do.
    first, last = 0, times_all.size - 1
    if external is not None:
        start, end = loads_span(external)
        first = max(first, int(np.searchsorted(times_all, start, side="left")))
        last = min(last, int(np.searchsorted(times_all, end, side="right")) - 1)
    lo = max(int(idx[0]) - pad_frames, min(first, int(idx[0])))
    hi = min(int(idx[-1]) + pad_frames, max(last, int(idx[-1])))
    times = times_all[lo : hi + 1]
    _, evaluate = coordinate_splines(motion, cutoff)
    if times.size < MIN_WINDOW_FRAMES:
        raise DataFileError(
            motion.table.source or "motion",
            f"--t0 {times_all[0] if t0 is None else t0} s to --t1 "
            f"{times_all[-1] if t1 is None else t1} s holds {idx.size} frame "
            f"({', '.join(f'{t:g} s' for t in times_all[idx])}), {times.size} with --pad "
            f"{pad_frames}; the problem needs at least {MIN_WINDOW_FRAMES}: widen the time "
            "range or raise --pad",
        )
    q, qd = evaluate(times, 0), evaluate(times, 1)
    geo = path_geometry(motion.skeleton, q, qd)
    names = model.coordinate_names
    ci = [names.index(c) for c in coordinates]
    if id_file is not None:
        # The chosen coordinates' columns and those of the coordinates they drive.
        needed = [*coordinates]
        needed += [k.dependent for k in model.couplers if k.independent[0] in coordinates]
        torque = np.zeros((times.size, len(names)))
        torque[:, [names.index(c) for c in needed]] = _torques_from_file(
            motion, id_file, needed, times
        )
    else:
        qdd = evaluate(times, 2)
        applied = () if external is None else applied_loads(motion.skeleton, external, times, q)
        torque = inverse_dynamics(motion.skeleton, q, qd, qdd, applied)
    if model.couplers:
        onto_free = np.einsum("nc,nci->ni", torque, coupler_jacobian(model, q))
        torque = onto_free[:, [free.index(c) for c in coordinates]]
    else:
        torque = torque[:, ci]
    switches = [replace(s, moment_arm_jump=s.moment_arm_jump[ci]) for s in geo.switches]
    return WindowData(
        times,
        model.muscle_names,
        tuple(coordinates),
        geo.length,
        geo.velocity,
        geo.moment_arm[:, :, ci],
        torque,
        tuple(describe_switches(tuple(switches), times, tuple(coordinates))),
    )


def _torques_from_file(motion: Motion, path, coordinates, times) -> np.ndarray:
    from .pipeline import generalized_force_label

    table = read_table(path)
    cols, bare = [], []
    for c in coordinates:
        label = generalized_force_label(motion.model, c)
        if label not in table.labels and c not in table.labels:
            raise DataFileError(str(path), f"no column {label!r} (or {c!r}) for coordinate {c}")
        if label not in table.labels:
            bare.append(c)
        cols.append(table.column(label if label in table.labels else c))
    if bare:
        _refuse_motion(motion, table, bare)
    spacing = float(np.diff(table.times).min()) if table.n_rows > 1 else 0.0
    tol = max(1e-6, ID_TIME_TOLERANCE * spacing)
    if times[0] < table.times[0] - tol or times[-1] > table.times[-1] + tol:
        raise DataFileError(
            str(path),
            f"inverse dynamics cover {table.times[0]} s to {table.times[-1]} s; the problem "
            f"needs {times[0]} s to {times[-1]} s",
        )
    if table.n_rows < 2:
        raise DataFileError(str(path), "1 frame; inverse dynamics need at least 2 to spline")
    at = np.clip(times, table.times[0], table.times[-1])
    return cubic_spline(table.times, np.column_stack(cols))(at)


def _refuse_motion(motion: Motion, table, bare: list[str]) -> None:
    """Refuse an inverse dynamics file whose columns named after the
    coordinates `bare` (taken for want of ``_moment``/``_force`` columns)
    hold a motion, not generalized forces: the file is in degrees (no
    generalized force is), or every column is a coordinate of the model and
    each rotational one stays within its coordinate's range, as angles do
    (DataFileError)."""
    model = motion.model
    where = str(table.source or "inverse dynamics")
    listed = ", ".join(bare[:3]) + (" ..." if len(bare) > 3 else "")
    advice = (
        "give the inverse dynamics (generalized forces, columns <coordinate>_moment or "
        "_force) with --id"
    )
    if table.in_degrees:
        raise DataFileError(
            where,
            f"looks like a motion, not generalized forces: it is in degrees (inDegrees=yes) "
            f"and its columns {listed} are coordinate names; {advice}",
        )
    names = set(model.coordinate_names)
    rotational = [lab for lab in table.labels if lab in motion.rotational_labels()]
    if not rotational or any(lab not in names for lab in table.labels):
        return
    for lab in rotational:
        lo, hi = model.coordinate(lab).range
        v = table.column(lab)
        if v.min() < lo - ANGLE_RANGE_MARGIN or v.max() > hi + ANGLE_RANGE_MARGIN:
            return
    raise DataFileError(
        where,
        f"looks like a motion, not generalized forces: its columns are the model's "
        f"coordinates (e.g. {listed}) and every rotational one stays within its "
        f"coordinate's range, as joint angles do; {advice}",
    )
