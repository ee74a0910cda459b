"""Direct collocation of a :class:`~mrsolve.ocp.problem.MuscleRedundancyProblem`:
the NLP of one formulation and transcription.

The per-instant function of the formulation (SX) is mapped over all control
points inside an MX graph, so the NLP has the sparse, banded structure of
collocation. Its layout (which entry of w and g is what) is one
:class:`~mrsolve.ocp.layout.Layout`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError

from .formulations import (
    Formulation,
    bounds,
    data_vector,
    path_bounds,
    point_function,
    theta_bounds,
    theta_stack,
)
from .layout import Layout
from .problem import MuscleRedundancyProblem
from .transcription import Transcription

__all__ = ["PointGraph", "Transcribed", "check_reported_mesh", "check_size", "transcribe"]

#: Memory an NLP takes per variable while IPOPT solves it, about [bytes]
#: (gait10dof18musc's right leg, 9 muscles, formulation 3, LGR, 117
#: variables per interval: 0.44 GB at 1000 intervals, 1.17 GB at 4000, i.e.
#: 2.1 kB per variable more; rounded up).
BYTES_PER_VARIABLE = 2500
#: The memory assumed where the machine's cannot be read [bytes].
ASSUMED_MEMORY = 16 * 2**30
#: Results are reported at the mesh points within the reported window
#: (:class:`~mrsolve.ocp.solution.Solution`); a time series needs two.
MIN_REPORTED_POINTS = 2


@dataclass(frozen=True, eq=False)
class PointGraph:
    """What the NLP is built from, for assembling its derivatives
    (:mod:`mrsolve.ocp.derivatives`).

    Attributes:
        function: The formulation's per-instant (x, u, p, theta) -> (xdot,
            path, cost) (SX).
        states: The NLP's state matrix X (nx, ns) (MX symbol).
        controls: The control matrix U (nu, nc) (MX symbol).
        theta: The static parameters (n_theta, 1) (MX symbol).
        data: Per-point data p (n_data, nc).
        step: Mesh step h [s].
    """

    function: ca.Function
    states: ca.MX
    controls: ca.MX
    theta: ca.MX
    data: np.ndarray
    step: float


@dataclass(frozen=True, eq=False)
class Transcribed:
    """The NLP of one problem, formulation and transcription.

    Attributes:
        problem, form, transcription: What it was made from.
        layout: Positions of every variable and constraint in w and g.
        w, f, g: The NLP's variables, objective and constraints (MX).
        lbx, ubx: Bounds of w.
        lbg, ubg: Bounds of g (0 but for the EMG band).
        state_times, control_times: Grids [s].
        graph: The per-instant function and symbols the NLP is built from.
        free_start: Whether the initial state is left free (see
            :func:`transcribe`).
    """

    problem: MuscleRedundancyProblem
    form: Formulation
    transcription: Transcription
    layout: Layout
    w: ca.MX
    f: ca.MX
    g: ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    state_times: np.ndarray
    control_times: np.ndarray
    graph: PointGraph
    lbg: np.ndarray
    ubg: np.ndarray
    free_start: bool = True

    @property
    def nlp(self) -> dict:
        """CasADi's NLP dict (x, f, g)."""
        return {"x": self.w, "f": self.f, "g": self.g}

    @property
    def segments(self) -> tuple[Transcribed, ...]:
        """The transcribed trials the NLP is made of (this one), in w's
        order (:mod:`mrsolve.ocp.estimation` joins several)."""
        return (self,)

    @property
    def n_w(self) -> int:
        return self.layout.n_w

    @property
    def n_g(self) -> int:
        return self.layout.n_g

    def violation(self, g: np.ndarray) -> np.ndarray:
        """How far each constraint value of `g` lies outside its bounds
        (signed; 0 inside)."""
        g = np.asarray(g, dtype=float).ravel()
        return g - np.clip(g, self.lbg, self.ubg)

    @property
    def step(self) -> float:
        """Mesh step h [s]."""
        return self.graph.step

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (nx, ns) and controls (nu, nc) from an NLP vector."""
        return self.layout.split(w)

    def join(self, x: np.ndarray, u: np.ndarray, theta: np.ndarray | None = None) -> np.ndarray:
        return self.layout.join(x, u, theta)


def transcribe(
    problem: MuscleRedundancyProblem,
    form: Formulation,
    transcription: Transcription,
    free_start: bool = True,
    theta: ca.MX | None = None,
) -> Transcribed:
    """Build the NLP. With `free_start` (the initial state left to the
    optimizer) the initial slopes of the states whose derivative is a
    control are held (:meth:`Transcription.initial_slopes`); with the initial
    state imposed there is no such freedom to remove. `theta`: the static
    parameters' symbol, when several trials share it (default: a new one)."""
    x_stack, u_stack, path_stack = form.stacks(problem)
    check_size(problem, x_stack.size, u_stack.size, transcription)
    check_reported_mesh(problem, transcription)
    fn = point_function(problem, form)
    t0, t1 = problem.solve_t0, problem.solve_t1
    h = (t1 - t0) / transcription.intervals
    ts = transcription.state_times(t0, t1)
    tc = transcription.control_times(t0, t1)
    ns, nc = ts.size, tc.size
    xs = ca.MX.sym("X", x_stack.size, ns)
    us = ca.MX.sym("U", u_stack.size, nc)
    t_stack = theta_stack(problem)
    if theta is None:
        theta = ca.MX.sym("theta", t_stack.size)
    p = data_vector(problem, tc)
    xc = xs[:, transcription.control_state_index()]
    xdot, path, cost = fn.map(nc)(xc, us, ca.DM(p), ca.repmat(theta, 1, nc))
    defects = transcription.defects(xs, xdot, h)
    held = (
        form.control_derivative_rows(x_stack)
        if free_start and not transcription.collocates_start
        else np.arange(0)
    )
    initial = transcription.initial_slopes(xs, xdot, h, held)
    layout = Layout(
        x_stack,
        u_stack,
        path_stack,
        state_points=ns,
        control_points=nc,
        defect_points=int(defects.numel()) // x_stack.size,
        held=held,
        theta=t_stack,
    )
    g = ca.vertcat(ca.vec(defects), ca.vec(path), initial)
    w = ca.vertcat(ca.vec(xs), ca.vec(us), theta)
    lbx, ubx = layout.bounds(*bounds(problem, form), theta_bounds(problem))
    path_lo, path_hi = path_bounds(problem, form)
    lbg = np.concatenate(
        [np.zeros(layout.n_defects), np.tile(path_lo, nc), np.zeros(layout.n_initial)]
    )
    ubg = np.concatenate(
        [np.zeros(layout.n_defects), np.tile(path_hi, nc), np.zeros(layout.n_initial)]
    )
    return Transcribed(
        problem,
        form,
        transcription,
        layout,
        w,
        transcription.quadrature(cost, h),
        g,
        lbx,
        ubx,
        ts,
        tc,
        PointGraph(fn, xs, us, theta, p, h),
        lbg,
        ubg,
        free_start,
    )


def _memory() -> int:
    """The machine's physical memory [bytes] (ASSUMED_MEMORY if unknown)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return ASSUMED_MEMORY


def check_size(
    problem: MuscleRedundancyProblem, nx: int, nu: int, transcription: Transcription
) -> None:
    """Refuse a mesh whose NLP (nx states and nu controls per point) would
    need more memory than the machine has (OptionError naming the most
    intervals that fit), before anything of that size is allocated."""
    ns, nc = transcription.point_counts()
    need = (nx * ns + nu * nc) * BYTES_PER_VARIABLE
    have = _memory()
    if need <= have:
        return
    per_interval = need / transcription.intervals
    fit = max(1, int(have // per_interval))
    raise OptionError(
        "intervals",
        transcription.intervals,
        f"at most {fit} intervals: the NLP of {problem.n_muscles} muscles and "
        f"{problem.n_coordinates} coordinates over {transcription.intervals} intervals would "
        f"need about {need / 2**30:.3g} GB of memory, and this machine has "
        f"{have / 2**30:.3g} GB (the paper's 100 intervals resolve a gait cycle)",
    )


def _reported_points(problem: MuscleRedundancyProblem, transcription: Transcription) -> int:
    """How many mesh points with controls lie within the reported window (as
    :meth:`~mrsolve.ocp.solution.Solution.times` picks them)."""
    si = transcription.mesh_state_index()
    times = transcription.state_times(problem.solve_t0, problem.solve_t1)[si]
    inside = (times >= problem.t0 - 1e-9) & (times <= problem.t1 + 1e-9)
    return int(np.count_nonzero(inside & np.isin(si, transcription.control_state_index())))


def check_reported_mesh(problem: MuscleRedundancyProblem, transcription: Transcription) -> None:
    """Refuse a mesh too coarse to report results: fewer than
    MIN_REPORTED_POINTS mesh points (with controls) within the reported
    window [t0, t1] (OptionError naming the fewest intervals that give
    them)."""
    found = _reported_points(problem, transcription)
    if found >= MIN_REPORTED_POINTS:
        return
    # The fewest intervals that report enough; a step of at most 1 / (MIN + 1)
    # of the reported window surely does.
    width = problem.t1 - problem.t0
    span = problem.solve_t1 - problem.solve_t0
    n = transcription.intervals + 1
    surely = math.ceil(span * (MIN_REPORTED_POINTS + 1) / width) if width > 0 else n
    while n < surely and (
        _reported_points(problem, replace(transcription, intervals=n)) < MIN_REPORTED_POINTS
    ):
        n += 1
    raise OptionError(
        "intervals",
        transcription.intervals,
        f"at least {n} intervals: a {transcription.name} mesh of {transcription.intervals} "
        f"interval{'' if transcription.intervals == 1 else 's'} over the solved window "
        f"{problem.solve_t0:g} s to {problem.solve_t1:g} s has {found} mesh "
        f"point{'' if found == 1 else 's'} within {problem.t0:g} s to {problem.t1:g} s, "
        f"where the results are reported; they need {MIN_REPORTED_POINTS}",
    )
