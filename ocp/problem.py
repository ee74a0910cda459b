"""The muscle redundancy problem, declared apart from its transcription and
its solution (De Groote et al. 2016, eqs. 8-17).

A :class:`MuscleRedundancyProblem` holds everything the optimal control
problem needs, as functions of time sampled on demand: muscle-tendon
lengths and velocities, moment arms and inverse dynamics torques, computed
beforehand from the kinematics layer (geometry and dynamics are not part of
the optimization, as in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from mrsolve.kinematics.external_loads import read_external_loads
from mrsolve.kinematics.inverse_dynamics import applied_loads, inverse_dynamics
from mrsolve.kinematics.muscle_paths import path_geometry
from mrsolve.kinematics.pipeline import Motion, coordinate_splines, generalized_force_label
from mrsolve.kinematics.storage import Table, read_table
from mrsolve.models.exceptions import DataFileError, MrsolveError
from mrsolve.muscles import MuscleParameters
from scipy.interpolate import CubicSpline

__all__ = ["Bounds", "MuscleRedundancyProblem", "ProblemData", "build_problem"]

#: A muscle spans a coordinate when its moment arm exceeds this anywhere [m].
MOMENT_ARM_THRESHOLD = 1e-4


@dataclass(frozen=True)
class Bounds:
    """Bounds and constants of the paper (its defaults).

    Attributes:
        excitation: (min, max) of muscle excitations e [-].
        reserve: (min, max) of reserve inputs e_T [-].
        activation: (min, max) of activations a [-] (0.01 in Tables 1-2,
            0 in Tables 3-4).
        tendon_force: (min, max) of normalized tendon force [-].
        fiber_length: (min, max) of normalized fiber length [-].
        u_f: (min, max) of u_F, the scaled derivative of normalized tendon
            force (formulation 3) [-].
        u_v: (min, max) of u_v, normalized fiber velocity (formulation 4) [-].
    """

    excitation: tuple[float, float] = (0.0, 1.0)
    reserve: tuple[float, float] = (-1.0, 1.0)
    activation: tuple[float, float] = (0.01, 1.0)
    tendon_force: tuple[float, float] = (0.0, 5.0)
    fiber_length: tuple[float, float] = (0.2, 1.8)
    u_f: tuple[float, float] = (-50.0, 50.0)
    u_v: tuple[float, float] = (-1.0, 1.0)


@dataclass(frozen=True, eq=False)
class ProblemData:
    """Time series the problem is made of, on the motion's frames, with cubic
    splines for sampling at any time.

    Attributes:
        times: (n,) frame times [s] of the solved window.
        length: (n, M) muscle-tendon lengths l_MT [m].
        velocity: (n, M) lengthening velocities v_MT [m/s].
        moment_arm: (n, M, K) moment arms about the balanced coordinates [m].
        torque: (n, K) inverse dynamics generalized forces [N m or N].
    """

    times: np.ndarray
    length: np.ndarray
    velocity: np.ndarray
    moment_arm: np.ndarray
    torque: np.ndarray

    def sample(self, t: np.ndarray) -> ProblemData:
        """The data at times `t` [s] (cubic splines through the frames)."""
        t = np.asarray(t, dtype=float)

        def s(y):
            return CubicSpline(self.times, y, axis=0)(t)

        return ProblemData(t, s(self.length), s(self.velocity), s(self.moment_arm), s(self.torque))


@dataclass(frozen=True, eq=False)
class MuscleRedundancyProblem:
    """One problem: which muscles balance which coordinates over which window.

    Attributes:
        muscles: Muscle parameters (names, F_M0, l_M0, ...).
        coordinates: Names of the balanced coordinates (K).
        data: Geometry and torques over the solved window.
        t0, t1: The reported window [s]; the data extend past it.
        weight: w of eq. 8, the weight of squared reserve inputs.
        max_reserve: T_max of eq. 11 [N m].
        tendon_force_scale: s_F of eq. 14 [1/s].
        bounds: Variable bounds.
        source: Where the problem came from (model, motion, loads files), for
            the record and the viewer.
    """

    muscles: MuscleParameters
    coordinates: tuple[str, ...]
    data: ProblemData
    t0: float
    t1: float
    weight: float = 1000.0
    max_reserve: float = 150.0
    tendon_force_scale: float = 10.0
    bounds: Bounds = field(default_factory=Bounds)
    source: dict = field(default_factory=dict)

    @property
    def n_muscles(self) -> int:
        return len(self.muscles.names)

    @property
    def n_coordinates(self) -> int:
        return len(self.coordinates)

    @property
    def solve_t0(self) -> float:
        return float(self.data.times[0])

    @property
    def solve_t1(self) -> float:
        return float(self.data.times[-1])

    def with_(self, **changes) -> MuscleRedundancyProblem:
        """A copy with some fields changed (e.g. ``bounds=...``)."""
        return replace(self, **changes)


def _select_muscles(motion: Motion, coords: list[int], names, arms: np.ndarray) -> list[str]:
    if names is not None:
        for n in names:
            motion.model.muscle(n)
        return list(names)
    spans = np.abs(arms[:, :, coords]).max(axis=(0, 2)) > MOMENT_ARM_THRESHOLD
    return [m for m, s in zip(motion.model.muscle_names, spans, strict=True) if s]


def build_problem(
    motion: Motion,
    coordinates: tuple[str, ...],
    t0: float,
    t1: float,
    *,
    loads: str | Path | None = None,
    id_file: str | Path | None = None,
    muscles: tuple[str, ...] | None = None,
    extend_frames: int = 5,
    cutoff_hz: float | None = 6.0,
    curves: str = "paper",
    **options,
) -> MuscleRedundancyProblem:
    """Declare the problem from a model and motion.

    Args:
        motion: From :func:`mrsolve.kinematics.pipeline.load_motion`.
        coordinates: Coordinates whose generalized forces the muscles produce.
        t0, t1: Reported window [s]; the solved window extends it by
            `extend_frames` motion frames at each end (the paper's 5).
        loads: ExternalLoads `.xml` for inverse dynamics; or
        id_file: an inverse dynamics `.sto` to use instead.
        muscles: Muscle names (default: every muscle whose moment arm about
            a chosen coordinate exceeds 0.1 mm somewhere in the window).
        cutoff_hz: Low-pass cutoff of the coordinates [Hz] (None: none).
        curves: ``paper`` or ``opensim`` muscle curves.
        **options: Other :class:`MuscleRedundancyProblem` fields (weight,
            max_reserve, bounds, ...) and MuscleParameters options (tau_a,
            tau_d, kT, fiber_damping) passed to :meth:`MuscleParameters.from_model`.
    """
    model = motion.model
    for c in coordinates:
        try:
            model.coordinate(c)
        except KeyError as e:
            raise DataFileError(model.source, str(e.args[0])) from None
    times_all = motion.table.times
    idx = motion.window(t0, t1)
    lo = max(int(idx[0]) - extend_frames, 0)
    hi = min(int(idx[-1]) + extend_frames, times_all.size - 1)
    times = times_all[lo : hi + 1]
    _, evaluate = coordinate_splines(motion, cutoff_hz)
    q, qd = evaluate(times, 0), evaluate(times, 1)
    geo = path_geometry(motion.skeleton, q, qd)
    ci = [model.coordinate_names.index(c) for c in coordinates]
    names = _select_muscles(motion, ci, muscles, geo.moment_arm)
    if not names:
        raise MrsolveError(f"no muscle spans {', '.join(coordinates)}")
    mi = [model.muscle_names.index(m) for m in names]
    if id_file is not None:
        torque = _torques_from_file(model, id_file, coordinates, times)
    else:
        qdd = evaluate(times, 2)
        al = ()
        if loads is not None:
            al = applied_loads(motion.skeleton, read_external_loads(loads), times, q)
        torque = inverse_dynamics(motion.skeleton, q, qd, qdd, al)[:, ci]
    param_opts = {
        k: options.pop(k) for k in ("tau_a", "tau_d", "kT", "fiber_damping") if k in options
    }
    params = MuscleParameters.from_model(model, names, curves=curves, **param_opts)
    data = ProblemData(
        times, geo.length[:, mi], geo.velocity[:, mi], geo.moment_arm[:, mi][:, :, ci], torque
    )
    source = {
        "model": str(Path(model.source).resolve()),
        "motion": str(Path(motion.table.source).resolve()) if motion.table.source else "",
        "loads": str(Path(loads).resolve()) if loads else "",
        "id": str(Path(id_file).resolve()) if id_file else "",
        "cutoff_hz": cutoff_hz,
        "curves": curves,
    }
    return MuscleRedundancyProblem(
        params, tuple(coordinates), data, float(t0), float(t1), source=source, **options
    )


def _torques_from_file(model, path, coordinates, times) -> np.ndarray:
    table: Table = read_table(path)
    cols = []
    for c in coordinates:
        label = generalized_force_label(model, c)
        cols.append(table.column(label if label in table.labels else c))
    if times[0] < table.times[0] - 1e-6 or times[-1] > table.times[-1] + 1e-6:
        raise DataFileError(
            str(path),
            f"inverse dynamics cover {table.times[0]} s to {table.times[-1]} s; the problem "
            f"needs {times[0]} s to {times[-1]} s",
        )
    return CubicSpline(table.times, np.column_stack(cols), axis=0)(times)
