"""Marker inverse kinematics: the problem OpenSim 4.6's InverseKinematicsTool
solves, solved to its optimum.

Written from a reading of opensim-core (``InverseKinematicsTool::run`` and
``populateReferences``, ``InverseKinematicsSolver``, ``AssemblySolver``,
``MarkersReference``) and Simbody (``Assembler``, ``Markers``, ``QValue``).
Per frame, over the free coordinates x, it minimizes Simbody's assembly goal

    f(x) = sum_i w_i |p_i(q) - o_i|^2 / (2 sum_i w_i)
           + sum_c w_c (q_c - v_c)^2 / 2                        [m^2]

- i: the markers in use (the .trc markers that have an applied
  IKMarkerTask, or all of them when no marker task applies, and that the
  model has), except those missing in that frame (NaN: left out, also
  from ``sum w_i``); p_i the model marker in ground, o_i the measured one;
- c: the applied IKCoordinateTasks with weight > 0 on unlocked
  coordinates; v_c the task's target (the default value, the manual value,
  or the ``coordinate_file`` through a natural quintic spline, as OpenSim's
  ``GCVSplineSet(5, ...)``);
- q(x): locked coordinates held at their default values, each
  CoordinateCouplerConstraint's dependent coordinate ``scale * f(q_ind)``
  (OpenSim enforces the constraints: x holds the independent coordinates
  only); bounds ``range`` on clamped independent coordinates.

The derivatives are analytic. Pinocchio's joint motions in ground give, at
each marker, ``dp/dq_pin = v_j + w_j x p`` for the joints j that move it,
chained through ``dq_pin/dq`` (the joint functions,
:mod:`mrsolve.kinematics.skeleton`) and ``dq/dx`` (locks and couplers). The
second-order part of the Hessian, ``sum_k r_k d^2 r_k/dx^2``, follows from
``d(dp/dq_j)/dq_i = w_i x dp/dq_j`` for a joint i at or above j (see
``MarkerKinematics.second_order``) and the functions' second derivatives.

How it is solved:

1. **Tracking**, frame after frame, each warm-started from the previous
   frame's solution as OpenSim does. The first frame starts from the model's
   default pose (OpenSim assembles it from there); with bounds, its first
   iterations follow an interior (log-barrier) path as IPOPT, which OpenSim
   then uses, does, so that it settles where OpenSim does rather than on the
   first bound a full step hits. Each frame: projected Gauss-Newton with
   Levenberg-Marquardt damping, the joint functions from a
   :class:`~mrsolve.kinematics.coupling_table.CouplingTable`, down to
   ``TRACK_TOLERANCE_FACTOR`` times the tolerance.
2. **Polish**, all frames at once with the exact joint functions: projected
   Newton iterations (Gauss-Newton where the full Hessian does not give a
   descent) until the projected gradient of f is below ``tolerance``
   (default :data:`GRADIENT_TOLERANCE`) in every frame.

OpenSim stops at ``accuracy`` (1e-5) in its own measure, where f's gradient
is still ~1e-5 [m^2/rad]: along directions of little curvature (the arms'
rotation and pronation, ~1e-5 m^2/rad^2 in the Rajagopal walking trial)
its coordinates are then degrees, up to tens of degrees, from the optimum,
and change by as much between machines. Run with ``accuracy`` 1e-9,
OpenSim agrees with this module to 2e-4 deg RMS, and to 0.016 deg where a
coordinate sits on a bound (IPOPT's barrier keeps it inside).

Marker errors are reported as OpenSim does: the squared distance of every
marker in use (zero where the marker is missing), their sum, the RMS over
all markers in use (missing ones included) and the largest.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from mrsolve.models.exceptions import DataFileError, ModelFileError, OptionError
from mrsolve.models.functions import Function
from mrsolve.models.model import Model
from mrsolve.models.osim import read_osim

from .coupling_table import CouplingTable
from .filtering import prepare_table
from .ik_setup import IKSetup, read_ik_setup
from .ik_tracking import FrameTerms, PoseMap, solve_frame
from .marker_kinematics import MarkerKinematics
from .skeleton import Skeleton
from .storage import read_table
from .trc import MarkerTrajectories, read_trc

__all__ = [
    "GRADIENT_TOLERANCE",
    "IKResult",
    "frames_in_range",
    "inverse_kinematics",
]

#: Largest projected gradient of f [m^2 per rad or m] at which a frame is
#: solved. f is ~1e-4 m^2 and its gradient ~1e-2 at the start of a frame;
#: the weakest curvature of the Rajagopal walking trial (arm rotation) is
#: 1.6e-5 m^2/rad^2, so 1e-10 leaves < 1e-5 rad there, far less elsewhere.
GRADIENT_TOLERANCE = 1e-10
#: The tracking pass stops at this multiple of the tolerance (of the order
#: of OpenSim's accuracy: close enough to hold the frame's basin); the
#: polish, with exact joint functions and all frames in one batch, which
#: costs far less per frame than one pose at a time, takes every frame the
#: rest of the way.
TRACK_TOLERANCE_FACTOR = 1e5
#: A time range may exceed the trial's first or last time by this [s]
#: (times printed with few decimals).
TIME_TOLERANCE = 1e-6
#: Iteration caps (per frame, per pass).
MAX_ITERATIONS = 200
_MAX_DAMPING = 1e12
# Relative rounding error of f, within which a step counts as no worse, and
# the relative size below which a step no longer changes x.
_ROUNDING = 1e-13
_STEP_ROUNDING = 4e-16
# Where IPOPT starts its barrier (mu_init) and how it lowers it
# (mu <- min(0.2 mu, mu^1.5)), and how far it pushes a start inside its
# bounds (bound_push, bound_frac): IPOPT's defaults.
_MU_START = 0.1
# The barrier path only has to lead into the right basin; below this mu the
# projected Gauss-Newton iterations finish the first frame.
_MU_END = 1e-8
_MAX_BARRIER_ITERATIONS = 50
_BOUND_PUSH = 1e-2
# Fraction-to-boundary rule of the barrier steps, and Armijo's constant.
_TO_BOUNDARY = 0.99
_ARMIJO = 1e-4

Progress = Callable[[int, int], None]


@dataclass(frozen=True, eq=False)
class IKResult:
    """Inverse kinematics of a trial.

    Attributes:
        model: The model.
        times: Frame times, shape ``(n,)`` [s].
        q: Every model coordinate at every frame, shape ``(n, n_coord)``,
            model order [rad or m].
        marker_names: The markers in use, in OpenSim's order (the .trc's).
        model_markers: Model markers in ground, shape ``(n, m, 3)`` [m].
        measured_markers: The .trc markers, shape ``(n, m, 3)`` [m]; NaN
            where missing.
        objective: f at the solution, shape ``(n,)`` [m^2].
        gradient: Largest projected gradient of f at the solution, shape
            ``(n,)`` [m^2 per rad or m].
        iterations: Iterations per frame (both passes).
        converged: Whether each frame reached the tolerance.
    """

    model: Model
    times: np.ndarray
    q: np.ndarray
    marker_names: tuple[str, ...]
    model_markers: np.ndarray
    measured_markers: np.ndarray
    objective: np.ndarray
    gradient: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray

    @property
    def squared_errors(self) -> np.ndarray:
        """Squared marker distances, shape ``(n, m)`` [m^2]; 0 where missing."""
        d = np.sum((self.model_markers - self.measured_markers) ** 2, axis=-1)
        return np.where(np.isnan(d), 0.0, d)

    @property
    def total_squared_error(self) -> np.ndarray:
        """OpenSim's ``total_squared_error`` [m^2], shape ``(n,)``."""
        return self.squared_errors.sum(axis=1)

    @property
    def rms_error(self) -> np.ndarray:
        """OpenSim's ``marker_error_RMS`` [m]: over all markers in use."""
        return np.sqrt(self.total_squared_error / len(self.marker_names))

    @property
    def max_error(self) -> np.ndarray:
        """OpenSim's ``marker_error_max`` [m]."""
        return np.sqrt(self.squared_errors.max(axis=1))

    @property
    def worst_marker(self) -> tuple[str, ...]:
        """Per frame, the marker with the largest error (the first of equal
        ones, as OpenSim logs it; "" when every error is 0)."""
        sq = self.squared_errors
        return tuple(self.marker_names[int(np.argmax(row))] if row.max() > 0 else "" for row in sq)

    def coordinate(self, name: str) -> np.ndarray:
        """One coordinate's values, shape ``(n,)`` [rad or m]."""
        return self.q[:, self.model.coordinate_names.index(name)]


def inverse_kinematics(
    model: Model | str | os.PathLike[str],
    markers: MarkerTrajectories | str | os.PathLike[str],
    setup: IKSetup | str | os.PathLike[str] | None = None,
    t0: float | None = None,
    t1: float | None = None,
    progress: Progress | None = None,
    *,
    tolerance: float = GRADIENT_TOLERANCE,
) -> IKResult:
    """Solve marker inverse kinematics frame by frame, as OpenSim's
    InverseKinematicsTool (see the module docstring).

    Args:
        model: The model, or its ``.osim`` file.
        markers: The measured markers, or their ``.trc`` file.
        setup: OpenSim IK setup (object or file): marker and coordinate
            tasks, time range. Its model and marker files are not read
            (``model`` and ``markers`` are). None: every .trc marker with
            weight 1, no coordinate task, the whole trial.
        t0, t1: Time range [s], overriding the setup's; the frames nearest
            to them are the first and last solved.
        progress: Called as ``progress(frames_done, frames_total)`` after
            each frame of the tracking pass.
        tolerance: Projected gradient of f at which a frame is solved
            [m^2 per rad or m].

    Returns:
        The :class:`IKResult`.

    Raises:
        DataFileError: Bad .trc or setup; a time range outside the trial;
            fewer markers in use than the free coordinates need; a
            coordinate task on a coordinate the model lacks or missing from
            the coordinate file; a finite constraint weight with
            constraints to enforce.
        ModelFileError: Bad model file; a coupler whose dependent is locked.
    """
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float, np.number)):
        raise OptionError("tolerance", tolerance, "a number > 0 [m^2 per rad or m], e.g. 1e-10")
    if not 0 < tolerance < math.inf:
        raise OptionError("tolerance", tolerance, "a finite number > 0 [m^2 per rad or m]")
    model = model if isinstance(model, Model) else read_osim(model)
    markers = markers if isinstance(markers, MarkerTrajectories) else read_trc(markers)
    if setup is not None and not isinstance(setup, IKSetup):
        setup = read_ik_setup(setup)
    setup = setup or IKSetup()
    problem, frames = _problem(model, markers, setup, t0, t1)
    layout, skel, names = problem.layout, problem.kin.skeleton, problem.names
    x, iterations = _track(problem, tolerance * TRACK_TOLERANCE_FACTOR, progress)
    x, gradient, more, converged = _solve(problem.evaluator(exact=True), x, layout, tolerance)
    if not converged.all():
        bad = np.flatnonzero(~converged)
        warnings.warn(
            f"inverse kinematics: {bad.size} frame(s) did not reach the tolerance {tolerance:g} "
            f"(first at t = {markers.times[frames][bad[0]]:.6g} s, largest projected gradient "
            f"{gradient[bad].max():.3g})",
            stacklevel=2,
        )
    q, _ = layout.coordinates(x)
    r = problem.evaluator(exact=True)(x, None, 0)[0]
    p = problem.kin.many(skel.configuration(q).q, jacobian=False)[0]
    return IKResult(
        model=model,
        times=markers.times[frames].copy(),
        q=q,
        marker_names=names,
        model_markers=p,
        measured_markers=problem.observed,
        objective=0.5 * np.einsum("ij,ij->i", r, r),
        gradient=gradient,
        iterations=iterations + more,
        converged=converged,
    )


# ---- the problem's pieces ---------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Layout:
    """How the optimized vector x maps onto the model coordinates.

    Attributes:
        free: (nx,) model indices of the coordinates in x.
        fixed: (nc,) locked coordinates' default values, 0 elsewhere.
        couplers: (dependent index, independent index, function, scale).
        lower, upper: (nx,) bounds of x (+-inf where not clamped).
        names: Model coordinate names.
    """

    free: np.ndarray
    fixed: np.ndarray
    couplers: tuple[tuple[int, int, Function, float], ...]
    lower: np.ndarray
    upper: np.ndarray
    names: tuple[str, ...]

    def coordinates(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q (n, nc) [rad or m] and dq/dx (n, nc, nx) at x (n, nx)."""
        n, nx = x.shape
        q = np.empty((n, self.fixed.size))
        q[:] = self.fixed
        q[:, self.free] = x
        dq = np.zeros((n, self.fixed.size, nx))
        dq[:, self.free, np.arange(nx)] = 1.0
        for dep, ind, f, scale in self.couplers:
            v = q[:, ind]
            q[:, dep] = scale * np.asarray(f.value(v))
            dq[:, dep, :] = (scale * np.asarray(f.derivative(v, 1)))[:, None] * dq[:, ind, :]
        return q, dq

    def coupler_curvatures(self, q: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
        """(dependent, independent, d^2 q_dep / d q_ind^2 (n,)) per coupler."""
        return [
            (dep, ind, scale * np.asarray(f.derivative(q[:, ind], 2)))
            for dep, ind, f, scale in self.couplers
        ]


def _layout(model: Model, setup: IKSetup) -> _Layout:
    coords = model.coordinates
    names = model.coordinate_names
    dependent = {k.dependent for k in model.couplers}
    if math.isfinite(setup.constraint_weight) and (model.couplers or any(c.locked for c in coords)):
        raise DataFileError(
            setup.source or "setup",
            f"constraint_weight {setup.constraint_weight:g}: only Inf (locked coordinates and "
            "coordinate couplers enforced exactly) is supported",
        )
    couplers = []
    for k in model.couplers:
        dep = model.coordinate(k.dependent)
        if dep.locked:
            raise ModelFileError(
                model.source,
                f"<CoordinateCouplerConstraint name={k.name!r}>",
                f"its dependent coordinate {k.dependent!r} is locked; unlock it (the coupler "
                "decides its value)",
            )
        if dep.clamped:
            warnings.warn(
                f"{model.source}: the range of {k.dependent!r} (dependent of coupler {k.name!r}) "
                "is not enforced by inverse kinematics; only independent coordinates are bounded",
                stacklevel=3,
            )
        couplers.append(
            (names.index(k.dependent), names.index(k.independent[0]), k.function, k.scale_factor)
        )
    free = np.array(
        [i for i, c in enumerate(coords) if not c.locked and c.name not in dependent], dtype=int
    )
    fixed = np.array([c.default_value if c.locked else 0.0 for c in coords])
    lower = np.array([coords[i].range[0] if coords[i].clamped else -np.inf for i in free])
    upper = np.array([coords[i].range[1] if coords[i].clamped else np.inf for i in free])
    return _Layout(free, fixed, tuple(couplers), lower, upper, names)


@dataclass(frozen=True, eq=False)
class _Problem:
    """Everything a frame's residuals need.

    Attributes:
        layout: x -> q.
        kin: Marker kinematics.
        table: Joint functions for the tracking pass.
        names: The markers in use.
        observed: (n, m, 3) measured markers [m], NaN where missing.
        scale: (n, m) sqrt(w_i / sum w) of the markers observed in each
            frame, 0 for the others.
        task_index: (k,) model indices of the coordinate tasks.
        task_scale: (k,) sqrt(w_c).
        task_target: (n, k) their targets [rad or m].
    """

    layout: _Layout
    kin: MarkerKinematics
    table: CouplingTable
    names: tuple[str, ...]
    observed: np.ndarray
    scale: np.ndarray
    task_index: np.ndarray
    task_scale: np.ndarray
    task_target: np.ndarray

    def evaluator(self, exact: bool):
        """``evaluate(x (n, nx), frames (n,) or None for all, order)`` ->
        residuals r (n, R) [m], with order >= 1 dr/dx (n, R, nx), with
        order 2 the second-order part of f's Hessian, sum_k r_k d^2 r_k/dx^2
        (n, nx, nx) [m^2 per unit x^2] (else None); with the exact joint
        functions or the table."""
        skel = self.kin.skeleton
        nv = skel.pin_model.nv
        pin_coordinate = np.empty(nv, dtype=int)
        pin_coordinate[skel.q_index] = skel.coordinate_index
        observed = np.nan_to_num(self.observed)  # missing markers have scale 0
        # The non-linear joint functions (the table's), for their curvature.
        curved_pin, curved = self.table.tabled[0], self.table.functions
        to_coordinates = np.zeros((nv, self.layout.fixed.size))  # d q_pin -> d q
        to_coordinates[np.arange(nv), pin_coordinate] = 1.0

        def joint_values(q: np.ndarray, order: int):
            """q_pin, dq_pin/dq and d^2 q_pin/dq^2, each (n, nv)."""
            if not exact:
                rows = [self.table.evaluate(row) for row in q]
                return tuple(np.array(v) for v in zip(*rows, strict=True))
            conf = skel.configuration(q)
            d1 = conf.coupling[:, np.arange(nv), pin_coordinate]
            d2 = np.zeros_like(d1)
            if order == 2:
                for k, f in zip(curved_pin, curved, strict=True):
                    d2[:, k] = f.derivative(q[:, pin_coordinate[k]], 2)
            return conf.q, d1, d2

        def pose(x, order):
            """What the residuals need of the poses x, whatever the frames:
            q, dq/dx, d q_pin / d q (first and second), the markers p and,
            with order >= 1, the joint motions and dp/dx."""
            q, dq = self.layout.coordinates(x)
            qp, d1, d2 = joint_values(q, order)
            p, motion = self.kin.many(qp, order > 0)  # (n, m, 3), (n, 6, nv)
            if not order:
                return q, dq, d1, d2, p, None, None, None
            chain = dq[:, pin_coordinate]  # d q_driving / dx (n, nv, nx)
            dpx = d1[:, :, None] * chain  # d q_pin / dx
            return q, dq, d1, d2, p, motion, dpx, self.kin.jacobian(p, motion, dpx)

        # The last pose of one frame is where the next frame starts: its
        # kinematics are kept, only the measured markers change.
        last: dict = {}

        def kept_pose(x, order):
            if x.shape[0] != 1:
                return pose(x, order)
            key = x.tobytes()
            if last.get("key") != key or last["order"] < order:
                last.update(key=key, order=order, pose=pose(x, order))
            return last["pose"]

        def evaluate(x, frames, order=1):
            frames = np.arange(x.shape[0]) if frames is None else frames
            n, nx = x.shape
            q, dq, d1, d2, p, motion, dpx, dp = kept_pose(x, order)
            s = self.scale[frames][:, :, None]
            ts = self.task_scale
            rc = ts * (q[:, self.task_index] - self.task_target[frames])
            rm = s * (p - observed[frames])
            r = np.concatenate([rm.reshape(n, -1), rc], axis=1)
            if not order:
                return r, None, None
            jc = ts[None, :, None] * dq[:, self.task_index, :]
            jac = np.concatenate([(dp * s[..., None]).reshape(n, -1, nx), jc], axis=1)
            if order == 1:
                return r, jac, None
            e = s * rm  # f = sum |rm|^2 / 2, so df/dp = s rm
            g_pin, h_pin = self.kin.second_order(p, motion, e)
            chain = dq[:, pin_coordinate]
            h2 = dpx.transpose(0, 2, 1) @ h_pin @ dpx
            h2 += (chain.transpose(0, 2, 1) * (g_pin * d2)[:, None, :]) @ chain
            if self.layout.couplers:
                g_q = (g_pin * d1) @ to_coordinates
                g_q[:, self.task_index] += ts * rc
                for dep, ind, c2 in self.layout.coupler_curvatures(q):
                    w = (g_q[:, dep] * c2)[:, None, None]
                    h2 += w * (dq[:, ind, :, None] * dq[:, ind, None, :])
            return r, jac, h2

        return evaluate


# ---- from the inputs to the problem ----------------------------------------------------


def _problem(
    model: Model, markers: MarkerTrajectories, setup: IKSetup, t0, t1
) -> tuple[_Problem, np.ndarray]:
    """The problem of the frames within the time range, and their indices
    in `markers`; checks the inputs."""
    frames = frames_in_range(markers, setup, t0, t1)
    layout = _layout(model, setup)
    skel = Skeleton.from_model(model)
    names, weights = _markers_in_use(model, markers, setup)
    tasks = _coordinate_tasks(model, setup, layout, markers.times[frames])
    if names:
        observed = np.stack([markers.marker(n) for n in names], axis=1)[frames]
    else:
        observed = np.empty((frames.size, 0, 3))
    absent = [n for n, gap in zip(names, np.isnan(observed).all(axis=(0, 2)), strict=True) if gap]
    if absent:
        warnings.warn(
            f"{markers.source}: marker(s) {', '.join(absent)} have no position in any frame "
            f"from {markers.times[frames[0]]:g} to {markers.times[frames[-1]]:g} s; they take "
            "no part",
            stacklevel=3,
        )
    _check_determined(markers, setup, names, weights, observed, frames, tasks[0].size, layout)
    problem = _Problem(
        layout,
        MarkerKinematics.build(skel, model, names),
        CouplingTable.from_skeleton(skel),
        names,
        observed,
        _marker_scales(weights, observed),
        *tasks,
    )
    return problem, frames


def frames_in_range(
    markers: MarkerTrajectories,
    setup: IKSetup | None = None,
    t0: float | None = None,
    t1: float | None = None,
) -> np.ndarray:
    """Indices (into `markers`) of the frames :func:`inverse_kinematics`
    solves: OpenSim's nearest rows to the start and end of the time range
    (`t0`, `t1` [s], else the setup's; ties to the later row).

    Raises:
        DataFileError: A range that is not two times, ends before it starts
            or reaches beyond the trial (OpenSim would clip it to the trial).
    """
    setup = setup or IKSetup()
    times = markers.times
    first, last = float(times[0]), float(times[-1])
    lo = setup.time_range[0] if t0 is None else t0
    hi = setup.time_range[1] if t1 is None else t1
    given = (
        f" (the time_range of {setup.source})"
        if setup.source and t0 is None and t1 is None and setup.time_range != (-math.inf, math.inf)
        else ""
    )
    covers = f"the trial, which covers {first:g} s to {last:g} s"
    if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf:
        raise DataFileError(markers.source, f"time range {lo} to {hi} s{given} is not two times")
    if lo > last + TIME_TOLERANCE:
        raise DataFileError(markers.source, f"time range starts at {lo:g} s{given}, after {covers}")
    if hi < first - TIME_TOLERANCE:
        raise DataFileError(markers.source, f"time range ends at {hi:g} s{given}, before {covers}")
    lo = first if lo == -math.inf else lo
    hi = last if hi == math.inf else hi
    if hi < lo:
        raise DataFileError(
            markers.source, f"time range ends ({hi:g} s) before it starts ({lo:g} s){given}"
        )
    if lo < first - TIME_TOLERANCE or hi > last + TIME_TOLERANCE:
        raise DataFileError(
            markers.source,
            f"time range {lo:g} s to {hi:g} s{given} reaches beyond {covers}; give a range "
            "within it",
        )
    return np.arange(_nearest(times, lo), _nearest(times, hi) + 1)


def _nearest(times: np.ndarray, t: float) -> int:
    i = int(np.searchsorted(times, t, side="left"))
    if i == 0:
        return 0
    if i == times.size:
        return times.size - 1
    return i if times[i] - t <= t - times[i - 1] else i - 1


def _markers_in_use(
    model: Model, markers: MarkerTrajectories, setup: IKSetup
) -> tuple[tuple[str, ...], np.ndarray]:
    """OpenSim's markers in use (in .trc order) and their weights."""
    applied = {t.name: t.weight for t in setup.marker_tasks if t.apply}
    where = setup.source or "setup"
    absent = [n for n in applied if n not in markers.names]
    if absent:
        warnings.warn(
            f"{where}: marker task(s) {', '.join(absent)} name markers {markers.source} does not "
            "have; they are left out",
            stacklevel=3,
        )
    # OpenSim's MarkersReference: no applied marker task means every marker,
    # at the default weight 1.
    tracked = [n for n in markers.names if n in applied] if applied else list(markers.names)
    in_model = {m.name for m in model.markers}
    unknown = [n for n in tracked if n not in in_model]
    if unknown:
        warnings.warn(
            f"{model.source}: the model has no marker(s) {', '.join(unknown)}; they are left out",
            stacklevel=3,
        )
    names = tuple(n for n in tracked if n in in_model)
    weights = np.array([applied.get(n, 1.0) if applied else 1.0 for n in names])
    return names, weights


def _coordinate_tasks(
    model: Model, setup: IKSetup, layout: _Layout, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(model indices, sqrt(weights), targets (n, k)) of the coordinate tasks
    that take part: applied, weight > 0, coordinate not locked."""
    where = setup.source or "setup"
    index, scale, targets = [], [], []
    # OpenSim reads a named coordinate_file whether or not a task uses it.
    table = None if setup.coordinate_file is None else read_table(setup.coordinate_file)
    splines = None
    for task in setup.coordinate_tasks:
        if not task.apply:
            continue
        if task.name not in layout.names:
            raise DataFileError(
                where,
                f"IKCoordinateTask {task.name!r}: model {model.name!r} has no such coordinate",
            )
        c = model.coordinate(task.name)
        if c.locked or task.weight == 0:
            continue  # OpenSim locks the coordinate; a zero weight is no goal
        if task.value_type == "default_value":
            target = np.full(times.size, c.default_value)
        elif task.value_type == "manual_value":
            target = np.full(times.size, task.value)
        else:
            if setup.coordinate_file is None:
                raise DataFileError(
                    where,
                    f"IKCoordinateTask {task.name!r} takes its value from_file but the setup "
                    "names no coordinate_file",
                )
            if splines is None:
                rotational = {k.name for k in model.coordinates if k.motion_type == "rotational"}
                splines = prepare_table(table, None, rotational)
            if task.name not in table.labels:
                raise DataFileError(
                    table.source,
                    f"no column {task.name!r} for the from_file IKCoordinateTask of that name",
                )
            target = splines.evaluate(times)[:, table.labels.index(task.name)]
        index.append(layout.names.index(task.name))
        scale.append(math.sqrt(task.weight))
        targets.append(target)
    n = times.size
    return (
        np.array(index, dtype=int),
        np.array(scale),
        np.array(targets).T if targets else np.zeros((n, 0)),
    )


def _check_determined(markers, setup, names, weights, observed, frames, n_tasks, layout) -> None:
    """Refuse a problem whose markers cannot fix the free coordinates: in
    use overall, and present (with weight > 0) in every frame."""
    n_free = layout.free.size

    def listed(names) -> str:
        return ", ".join(names[:6]) + (" ..." if len(names) > 6 else "") if names else "none"

    if not names or 3 * len(names) + n_tasks < n_free:
        raise DataFileError(
            markers.source,
            f"{len(names)} marker(s) in use ({listed(names)}) and {n_tasks} coordinate task(s) "
            f"cannot determine the model's {n_free} free coordinates (need 3 x markers + "
            f"coordinate tasks >= {n_free}); check the marker names of "
            f"{setup.source or 'the setup'}, the .trc and the model",
        )
    seen = ~np.isnan(observed).any(axis=2) & (weights > 0)
    short = np.flatnonzero(3 * seen.sum(axis=1) + n_tasks < n_free)
    if short.size:
        t = short[0]
        missing = [n for n, ok in zip(names, seen[t], strict=True) if not ok]
        raise DataFileError(
            markers.source,
            f"at t = {markers.times[frames[t]]:g} s (and {short.size - 1} more frame(s)) only "
            f"{seen[t].sum()} of the {len(names)} markers in use are present (missing or NaN: "
            f"{listed(missing)}), too few for the model's {n_free} free coordinates; fill the "
            "gaps or choose a time range without them",
        )


def _marker_scales(weights: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """sqrt(w_i / sum w) over the markers observed in each frame (n, m)."""
    seen = ~np.isnan(observed).any(axis=2) & (weights > 0)
    w = np.where(seen, weights, 0.0)
    total = w.sum(axis=1, keepdims=True)
    return np.sqrt(np.divide(w, total, out=np.zeros_like(w), where=total > 0))


# ---- solving ---------------------------------------------------------------------------


def _track(problem: _Problem, tol: float, progress: Progress | None):
    """The tracking pass (:mod:`mrsolve.kinematics.ik_tracking`): (x (n, nx),
    iterations (n,))."""
    layout = problem.layout
    n = problem.observed.shape[0]
    x = np.empty((n, layout.free.size))
    iterations = np.zeros(n, dtype=int)
    start = np.array([problem.kin.skeleton.model.coordinates[i].default_value for i in layout.free])
    start, its = _interior_start(problem.evaluator(exact=False), start, layout.lower, layout.upper)
    pose_map = PoseMap.build(layout.free, layout.fixed, layout.couplers, problem.table, problem.kin)
    terms = FrameTerms(
        np.nan_to_num(problem.observed).reshape(n, -1),  # missing markers have weight 0
        np.repeat(problem.scale**2, 3, axis=1),
        problem.task_index,
        problem.task_scale,
        problem.task_target,
    )
    bounded = np.isfinite(layout.lower).any() or np.isfinite(layout.upper).any()
    lower, upper = (layout.lower, layout.upper) if bounded else (None, None)
    pose = pose_map(np.clip(start, layout.lower, layout.upper))
    for t in range(n):
        pose, k = solve_frame(pose_map, terms, t, pose, lower, upper, tol, MAX_ITERATIONS)
        x[t] = pose.x
        iterations[t] = k + (its if t == 0 else 0)
        if progress is not None:
            progress(t + 1, n)
    return x, iterations


def _solve(evaluate, x0: np.ndarray, layout: _Layout, tol: float, newton: bool = True):
    """Projected Newton iterations with Levenberg-Marquardt damping on every
    row of x0 (n, nx) at once, until each row's projected gradient of
    f = |r|^2 / 2 is at most `tol`. With `newton` the Hessian is J^T J plus
    the second-order term, and a row whose Newton step is not a descent
    direction or does not lower f goes on with Gauss-Newton (J^T J alone);
    otherwise Gauss-Newton throughout. Returns x, the projected gradients
    (n,), the iterations (n,) and whether each row converged (reached `tol`,
    or a step below the rounding of x)."""
    lower, upper = layout.lower, layout.upper
    x = np.clip(x0, lower, upper)
    n = x.shape[0]
    order = 2 if newton else 1
    r, jac, h2 = evaluate(x, None, order)
    f = 0.5 * np.einsum("ij,ij->i", r, r)
    damping = np.zeros(n)
    second = np.full(n, newton)
    iterations = np.zeros(n, dtype=int)
    live = np.ones(n, dtype=bool)
    stalled = np.zeros(n, dtype=bool)

    def projected_gradient():
        g = (r[:, None, :] @ jac)[:, 0]
        # A variable on a bound that f's descent would push further out is held.
        held = ((x <= lower) & (g > 0)) | ((x >= upper) & (g < 0))
        g[held] = 0.0
        return g, held, np.abs(g).max(axis=1, initial=0.0)

    for _ in range(MAX_ITERATIONS):
        g, held, gradient = projected_gradient()
        live &= (gradient > tol) & (damping < _MAX_DAMPING)
        rows = np.flatnonzero(live)
        if rows.size == 0:
            break
        jr = jac[rows]
        a = jr.transpose(0, 2, 1) @ jr
        step = _damped_step(
            a, h2[rows] if order == 2 else None, g[rows], held[rows], damping[rows], second[rows]
        )
        uphill = second[rows] & ~(np.einsum("ij,ij->i", step, g[rows]) < 0)
        if uphill.any():
            second[rows[uphill]] = False
            step[uphill] = _damped_step(
                a[uphill],
                None,
                g[rows[uphill]],
                held[rows[uphill]],
                damping[rows[uphill]],
                second[rows[uphill]],
            )
        # A step below the rounding of x cannot improve f: the row is solved
        # as far as floating point goes (very heavy coordinate tasks).
        tiny = np.abs(step).max(axis=1) <= _STEP_ROUNDING * (1 + np.abs(x[rows]).max(axis=1))
        if tiny.any():
            stalled[rows[tiny]] = True
            live[rows[tiny]] = False
        trial = np.clip(x[rows] + step, lower, upper)
        rt, jt, ht = evaluate(trial, rows, order)
        ft = 0.5 * np.einsum("ij,ij->i", rt, rt)
        # Near the optimum a step lowers f by less than f's rounding error.
        better = ft <= f[rows] * (1 + _ROUNDING)
        acc = rows[better]
        x[acc], r[acc], jac[acc], f[acc] = trial[better], rt[better], jt[better], ft[better]
        if order == 2:
            h2[acc] = ht[better]
        iterations[rows] += 1
        damping[acc] = np.where(damping[acc] > 1e-6, damping[acc] / 10, 0.0)
        rej = rows[~better]
        gauss = rej[~second[rej]]  # Gauss-Newton failed too: damp harder
        damping[gauss] = np.maximum(damping[gauss] * 10, 1e-6)
        second[rej] = False
    gradient = projected_gradient()[2]
    return x, gradient, iterations, (gradient <= tol) | stalled


def _damped_step(a, h2, g, held, damping, second) -> np.ndarray:
    """Solve (A + H2 + damping D) dx = -g per row, A = J^T J (n, nx, nx)
    (overwritten), H2 the second-order term where `second`, D = diag(A)
    floored at 1e-12 of its largest entry (which also keeps A regular);
    held variables do not move."""
    k = np.arange(a.shape[1])
    diag = a[:, k, k]
    floor = 1e-12 * diag.max(axis=1, initial=0.0)[:, None] + 1e-300
    a[:, k, k] += damping[:, None] * np.maximum(diag, floor) + floor
    if h2 is not None and second.any():
        a[second] += h2[second]
    if held.any():
        a[held[:, :, None] | held[:, None, :]] = 0.0
        a[:, k, k] += held
    return -np.linalg.solve(a, g[..., None])[..., 0]


def _interior_start(evaluate, x: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """The first frame's start, from the default pose `x` (nx,): Newton
    steps on f - mu sum log(distance to each finite bound), with mu lowered
    as IPOPT lowers it, from IPOPT's start pushed inside the bounds. Returns
    the point (nx,) and the iterations taken; `x` itself when nothing is
    bounded."""
    has_lo, has_hi = np.isfinite(lower), np.isfinite(upper)
    if not (has_lo.any() or has_hi.any()):
        return x, 0
    lo, hi = np.where(has_lo, lower, 0.0), np.where(has_hi, upper, 0.0)
    width = np.where(has_lo & has_hi, hi - lo, np.inf)
    push_lo = np.minimum(_BOUND_PUSH * np.maximum(1.0, np.abs(lo)), _BOUND_PUSH * width)
    push_hi = np.minimum(_BOUND_PUSH * np.maximum(1.0, np.abs(hi)), _BOUND_PUSH * width)
    x = np.where(has_lo, np.maximum(x, lo + push_lo), x)
    x = np.where(has_hi, np.minimum(x, hi - push_hi), x)
    frame = np.array([0])

    def barrier(x, mu, jacobian=True):
        r, jac, _ = evaluate(x[None], frame, int(jacobian))
        dl = np.where(has_lo, x - lower, np.inf)
        dh = np.where(has_hi, upper - x, np.inf)
        phi = 0.5 * r[0] @ r[0] - mu * (np.log(dl[has_lo]).sum() + np.log(dh[has_hi]).sum())
        if not jacobian:
            return phi, None, None, dl, dh
        j = jac[0]
        g = j.T @ r[0] - mu / dl + mu / dh
        h = j.T @ j + np.diag(mu / dl**2 + mu / dh**2)
        return phi, g, h, dl, dh

    mu, iterations = _MU_START, 0
    while True:
        for _ in range(_MAX_BARRIER_ITERATIONS):
            phi, g, h, dl, dh = barrier(x, mu)
            if np.abs(g).max() <= 10 * mu:  # IPOPT's kappa_epsilon = 10
                break
            iterations += 1
            step = -np.linalg.solve(h + 1e-12 * np.trace(h) / h.shape[0] * np.eye(h.shape[0]), g)
            alpha = 1.0
            down, up = has_lo & (step < 0), has_hi & (step > 0)
            if down.any():
                alpha = min(alpha, _TO_BOUNDARY * np.min(dl[down] / -step[down]))
            if up.any():
                alpha = min(alpha, _TO_BOUNDARY * np.min(dh[up] / step[up]))
            slope = g @ step
            while alpha > 1e-12 and barrier(x + alpha * step, mu, False)[0] > phi + (
                _ARMIJO * alpha * slope
            ):
                alpha /= 2
            x = x + alpha * step
        if mu <= _MU_END:
            return x, iterations
        mu = min(0.2 * mu, mu**1.5)
