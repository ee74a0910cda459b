"""Direct collocation of a :class:`MuscleRedundancyProblem` and its solution
with IPOPT (exact first and second derivatives).

The per-instant function of the formulation (SX) is mapped over all
control points inside an MX graph, so the NLP has the sparse, banded
structure of collocation; IPOPT solves it with MUMPS unless told otherwise.
The exact Jacobian and Hessian are assembled from per-instant ones
(:mod:`mrsolve.ocp.derivatives`); ``SolverOptions(derivatives="casadi")``
lets CasADi differentiate the whole NLP graph instead (the same derivatives,
slower: gait10dof18musc both legs, 18 muscles, 100 intervals, F3, 44
iterations: 6.2 s against 8.3 s; gait2392, 43 muscles, 95 iterations:
30.7 s against 74.6 s, with the MUMPS settings below).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .blocks import blocks, constraint_index, subproblem, variable_index
from .derivatives import assemble, compiled, point_derivatives
from .formulations import Formulation, bounds, data_vector, formulation, point_function
from .guess import initial_guess
from .problem import MuscleRedundancyProblem
from .solution import SUCCESS, Solution
from .transcription import Transcription, make

__all__ = [
    "SolverOptions",
    "Transcribed",
    "transcribe",
    "nlpsol_options",
    "solve",
    "start_violation",
    "BADLY_SCALED_START",
]

#: A start whose largest constraint value exceeds this gets MUMPS's
#: row/column scaling (``SolverOptions.mumps_scaling="auto"``): the paper's
#: guesses give 1e1-2e3 for formulations 3 and 4 on gait10dof18musc and 3
#: (and 4 hot) on gait2392, ~6e12 for formulation 4 from the arbitrary guess on
#: gait2392 and 1e6-1e137 in the explicit formulations' defects.
BADLY_SCALED_START = 1e6


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings (the paper's: tolerance 1e-6, at most 2000 iterations).

    Attributes:
        tolerance: IPOPT ``tol``.
        max_iterations: IPOPT ``max_iter``.
        linear_solver: ``mumps`` (bundled) or another IPOPT linear solver
            available in the CasADi build (e.g. ``ma57``, ``spral``).
        verbose: Print IPOPT's iterations.
        expand: Expand the NLP to one SX graph (with ``derivatives="casadi"``:
            slower to build, faster iterations).
        derivatives: ``assembled`` (exact Jacobian and Hessian assembled
            from the per-instant ones, :mod:`mrsolve.ocp.derivatives`) or
            ``casadi`` (CasADi differentiates the whole NLP graph). Both
            give the same derivatives.
        codegen: Compile the per-instant functions to C (with
            ``derivatives="assembled"``; built once, cached under
            :func:`mrsolve.models.paths.cache_dir`). Needs a C compiler;
            without one the functions stay interpreted.
        threads: Evaluate the per-instant functions over the mesh in this
            many threads (``Function.map`` "thread").
        scale_objective: Give IPOPT the objective divided by the mesh step
            h (``obj_scaling_factor`` 1/h): the quadrature of the cost then
            has gradients of order one per instant on every mesh, so IPOPT's
            tolerance means the same whatever the number of intervals.
        mumps_scaling: ``auto`` (MUMPS's row/column scaling only when the
            start's largest constraint value exceeds
            :data:`BADLY_SCALED_START`), ``on`` or ``off``.
        decompose: Solve the independent blocks of the problem
            (:mod:`mrsolve.ocp.blocks`: e.g. the two legs) one after the
            other instead of all at once (same optimum).
        extra: More IPOPT options by name.
    """

    tolerance: float = 1e-6
    max_iterations: int = 2000
    linear_solver: str = "mumps"
    verbose: bool = True
    expand: bool = False
    derivatives: str = "assembled"
    codegen: bool = False
    threads: int = 1
    scale_objective: bool = True
    decompose: bool = True
    mumps_scaling: str = "auto"
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Transcribed:
    """The NLP of one problem, formulation and transcription.

    Attributes:
        problem, form, transcription: What it was made from.
        nlp: CasADi NLP dict (x, f, g).
        x_shape, u_shape: (rows, columns) of the state and control matrices.
        state_times, control_times: Grids [s].
        lbx, ubx: Variable bounds (flattened like ``nlp['x']``).
        n_defects: Number of defect constraints (they come first in g, then
            the path constraints, then the initial-slope constraints).
        held: State rows whose initial slope is held (one constraint each,
            the last rows of g;
            :meth:`~mrsolve.ocp.transcription.Transcription.initial_slopes`).
        free_start: Whether the initial state is left free (see
            :func:`transcribe`).
        parts: What :func:`nlpsol_options` needs to assemble the derivatives:
            the per-instant function, the state and control symbols, the
            per-point data and the mesh step.
    """

    problem: MuscleRedundancyProblem
    form: Formulation
    transcription: Transcription
    nlp: dict
    x_shape: tuple[int, int]
    u_shape: tuple[int, int]
    state_times: np.ndarray
    control_times: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    n_defects: int
    held: np.ndarray = field(default_factory=lambda: np.arange(0))
    free_start: bool = True
    parts: dict = field(default_factory=dict)

    @property
    def n_initial(self) -> int:
        """Number of initial-slope constraints."""
        return int(self.held.size)

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States (nx, ns) and controls (nu, nc) from the NLP vector."""
        nx, ns = self.x_shape
        nu, nc = self.u_shape
        w = np.asarray(w).ravel()
        x = w[: nx * ns].reshape(ns, nx).T
        u = w[nx * ns :].reshape(nc, nu).T
        return x, u

    def join(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(x).T.ravel(), np.asarray(u).T.ravel()])


def transcribe(
    problem: MuscleRedundancyProblem,
    form: Formulation,
    transcription: Transcription,
    free_start: bool = True,
) -> Transcribed:
    """Build the NLP. With `free_start` (the initial state left to the
    optimizer) the initial slopes of the states whose derivative is a
    control are held (:meth:`Transcription.initial_slopes`); with the initial
    state imposed there is no such freedom to remove."""
    fn = point_function(problem, form)
    t0, t1 = problem.solve_t0, problem.solve_t1
    h = (t1 - t0) / transcription.intervals
    ts = transcription.state_times(t0, t1)
    tc = transcription.control_times(t0, t1)
    nx, nu = fn.size1_in(0), fn.size1_in(1)
    ns, nc = ts.size, tc.size
    xs = ca.MX.sym("X", nx, ns)
    us = ca.MX.sym("U", nu, nc)
    p = ca.DM(data_vector(problem, tc))
    mapped = fn.map(nc)
    xdot, path, cost = mapped(xs[:, transcription.control_state_index()], us, p)
    defects = transcription.defects(xs, xdot, h)
    held = (
        form.control_derivative_rows(problem.n_muscles)
        if free_start and not transcription.collocates_start
        else np.arange(0)
    )
    initial = transcription.initial_slopes(xs, xdot, h, held)
    g = ca.vertcat(ca.vec(defects), ca.vec(path), initial)
    f = transcription.quadrature(cost, h)
    w = ca.vertcat(ca.vec(xs), ca.vec(us))
    x_lo, x_hi, u_lo, u_hi = bounds(problem, form)
    lbx = np.concatenate([np.tile(x_lo, ns), np.tile(u_lo, nc)])
    ubx = np.concatenate([np.tile(x_hi, ns), np.tile(u_hi, nc)])
    return Transcribed(
        problem,
        form,
        transcription,
        {"x": w, "f": f, "g": g},
        (nx, ns),
        (nu, nc),
        ts,
        tc,
        lbx,
        ubx,
        int(defects.numel()),
        held,
        free_start,
        {"fn": fn, "xs": xs, "us": us, "data": np.asarray(p), "h": h},
    )


def objective_scale(t: Transcribed) -> float:
    """IPOPT's ``obj_scaling_factor`` for `t`: 1 / mesh step [1/s]."""
    return 1.0 / ((t.problem.solve_t1 - t.problem.solve_t0) / t.transcription.intervals)


def start_violation(t: Transcribed, w0: np.ndarray) -> float:
    """Largest absolute constraint value of `t`'s NLP at `w0` (mixed units:
    defects in state units per second, moments in N m, normalized forces)."""
    g = ca.Function("start_violation", [t.nlp["x"]], [t.nlp["g"]])
    values = np.asarray(g(w0)).ravel()
    return float(np.abs(values).max()) if values.size else 0.0


def _mumps_scaling(options: SolverOptions, t: Transcribed | None, w0) -> int:
    """MUMPS ICNTL(8) for this solve: 0 (none) or 8 (iterative row and
    column scaling), by ``options.mumps_scaling``."""
    if options.mumps_scaling not in ("auto", "on", "off"):
        raise ValueError(f"mumps_scaling must be auto, on or off, got {options.mumps_scaling!r}")
    if options.mumps_scaling == "on":
        return 8
    if options.mumps_scaling == "off" or t is None or w0 is None:
        return 0
    return 8 if start_violation(t, w0) > BADLY_SCALED_START else 0


def _ipopt(options: SolverOptions, t: Transcribed | None = None, w0=None) -> dict:
    """``nlpsol`` options of IPOPT (objective scaled for `t`, if given and
    ``options.scale_objective``; MUMPS scaling chosen for the start `w0`)."""
    ipopt = {
        "tol": options.tolerance,
        "max_iter": options.max_iterations,
        "linear_solver": options.linear_solver,
        "print_level": 5 if options.verbose else 0,
        "nlp_scaling_method": "gradient-based",
        # IPOPT scales each constraint by 100 / its largest gradient at the
        # starting point, down to this factor (its default 1e-8). From the
        # paper's arbitrary guess formulation 4 on gait2392 starts with
        # tendons stretched so far that tendon forces, and the gradients of
        # the moment balance, reach ~1e12; scaled by 1e-8 those constraints
        # then hardly count. Floored at 1e-4 (it acts on gradients above 1e6
        # only): F4 arbitrary, 100 intervals, 276 iterations / 565 s -> 240 /
        # 111 s (50 intervals: 263 / 235 s -> 232 / 58 s); F3 everywhere and
        # F4 from the hot guess unchanged; simple model F1 hot 88 -> 91,
        # F2 hot 120 -> 95 iterations.
        "nlp_scaling_min_value": 1e-4,
    }
    if options.linear_solver == "mumps":
        # Approximate minimum fill (AMF) ordering. With the moment arms'
        # structural zeros (formulations.point_function) it beats METIS,
        # the previous choice, and MUMPS's automatic one: gait2392, 43
        # muscles, 100 intervals, F3, 95 iterations: IPOPT 18.6 s against
        # 23.2 s (METIS); gait10dof18musc, 18 muscles: 2.6 s against 3.0 s.
        # (Before that change METIS had been 3x faster than the automatic
        # choice: 2.95 s against 9.45 s, AMD 3.6 s, SPRAL 29 s.)
        ipopt["mumps_pivot_order"] = 2
        # No MUMPS scaling (IPOPT's gradient-based NLP scaling stays): its
        # automatic row/column scaling and permutation (MC64) cost more
        # than they give on these KKT systems. Same iterates; gait10dof18musc
        # 18 muscles, 100 intervals, F3, 44 iterations: IPOPT 6.2 s -> 3.8 s;
        # the simple model's F1/F3/F4 from both guesses and gait2392 F3
        # keep their iteration counts and optima.
        ipopt["mumps_permuting_scaling"] = 0
        # ... except from a start so far from feasible that the KKT matrix
        # spans ~1e12 (formulation 4 from the paper's arbitrary guess on
        # gait2392: fiber lengths of 1 stretch tendons to forces of 1e12
        # F_M0). There, unscaled, MUMPS delays ~41,600 of its pivots (686
        # normally), its largest front grows 221 -> 809 and a factorization
        # takes 0.3 s instead of 0.02 s; with its iterative row/column
        # scaling (ICNTL(8) = 8) that solve (50 intervals, 162 iterations)
        # takes 14.6 s instead of 85 s, same iterates. On ordinary starts
        # (constraint values 1e1-2e3: formulations 3 and 4 from the
        # paper's guesses on gait10dof18musc, 3 on gait2392) the scaling
        # costs 5-15 % and is off. The explicit formulations' starts have
        # defects of 1e6-1e137 (the inverse force-velocity curve of weakly
        # active muscles) and get it: simple model F1 arbitrary 3.80 -> 3.95
        # s, F2 hot 2.26 -> 2.46 s, same iterates.
        ipopt["mumps_scaling"] = _mumps_scaling(options, t, w0)
    if t is not None and options.scale_objective:
        ipopt["obj_scaling_factor"] = objective_scale(t)
    ipopt.update(options.extra)
    # Expanding the mapped per-instant function to one SX graph makes IPOPT's
    # iterations ~2x faster but building the exact Hessian ~7x slower (9
    # muscles, 100 LGR intervals: 4.7 s vs 0.7 s to build, 1.0 s vs 2.4 s to
    # solve), so the MX graph of mapped SX functions is kept.
    # IPOPT backtracks from trial points where an exponential overflows;
    # CasADi's warning for each of them is noise to the user.
    return {
        "expand": options.expand,
        "ipopt": ipopt,
        "print_time": False,
        "show_eval_warnings": False,
    }


def nlpsol_options(t: Transcribed, options: SolverOptions, w0: np.ndarray | None = None) -> dict:
    """``nlpsol`` options for `t` started from `w0`: :func:`_ipopt`'s, plus
    the assembled derivative functions unless ``options.derivatives ==
    "casadi"``."""
    opts = _ipopt(options, t, w0)
    if options.derivatives == "casadi" or not t.parts:
        return opts
    if options.derivatives != "assembled":
        raise ValueError(
            f"derivatives must be 'assembled' or 'casadi', got {options.derivatives!r}"
        )
    d = point_derivatives(t.parts["fn"])
    if options.codegen:
        from mrsolve.models.paths import cache_dir

        d = compiled(d, cache_dir() / "codegen")
    threads = max(int(options.threads), 1)
    opts.update(
        assemble(
            d,
            t.transcription,
            t.parts["xs"],
            t.parts["us"],
            t.parts["data"],
            t.parts["h"],
            t.held,
            "thread" if threads > 1 else "serial",
            threads,
        )
    )
    # The multipliers come from IPOPT; CasADi's own gradient of the
    # Lagrangian (to recompute them after the solve) is not needed.
    opts["no_nlp_grad"] = True
    opts["expand"] = False
    return opts


def solve(
    problem: MuscleRedundancyProblem,
    *,
    formulation_number: int = 3,
    transcription: str | Transcription = "lgr",
    intervals: int = 100,
    degree: int = 3,
    guess: str | np.ndarray = "arbitrary",
    options: SolverOptions | None = None,
    fixed_initial_state: np.ndarray | None = None,
) -> Solution:
    """Solve the problem by direct collocation.

    Args:
        problem: The declared problem.
        formulation_number: 1 to 4 (the paper's; 3 is the fastest robust one).
        transcription: ``lgr`` or ``trapezoidal``, or a Transcription.
        intervals: Number of mesh intervals (paper: 100).
        degree: Collocation degree for ``lgr`` (paper: 3).
        guess: ``arbitrary``, ``hot``, or an NLP vector (warm start).
        options: IPOPT settings.
        fixed_initial_state: Fix the states at the initial time to these
            values (2M,) (used by the costate check).
    """
    options = options or SolverOptions()
    form = formulation(formulation_number)
    tr = (
        transcription
        if not isinstance(transcription, str)
        else make(transcription, intervals, degree)
    )
    started = time.perf_counter()
    t = transcribe(problem, form, tr, free_start=fixed_initial_state is None)
    build = time.perf_counter() - started
    name = guess if isinstance(guess, str) else "warm start"
    w0 = guess if isinstance(guess, np.ndarray) else initial_guess(t, guess)
    started = time.perf_counter()
    parts = blocks(problem) if options.decompose else ()
    solver = None
    if len(parts) <= 1:
        solver = ca.nlpsol("mrsolve", "ipopt", t.nlp, nlpsol_options(t, options, w0))
    build += time.perf_counter() - started
    lbx, ubx = t.lbx.copy(), t.ubx.copy()
    if fixed_initial_state is not None:
        nx = t.x_shape[0]
        lbx[:nx] = ubx[:nx] = fixed_initial_state
    if solver is None:
        return _solve_blocks(t, parts, options, w0, lbx, ubx, name, build)
    started = time.perf_counter()
    res = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    seconds = time.perf_counter() - started
    return Solution.from_nlp(t, res, solver.stats(), build, seconds, name)


def _solve_blocks(t, parts, options, w0, lbx, ubx, name, build) -> Solution:
    """Solve the blocks of `t`'s problem one after the other and put their
    solutions together in the whole NLP's layout (:mod:`mrsolve.ocp.blocks`)."""
    w, lam_x = np.zeros(w0.size), np.zeros(w0.size)
    lam_g = np.zeros(t.nlp["g"].numel())
    objective, seconds, info = 0.0, 0.0, []
    for number, block in enumerate(parts, 1):
        sub = subproblem(t.problem, block)
        if options.verbose:
            print(
                f"mrsolve: block {number} of {len(parts)}: {sub.n_muscles} muscles, "
                f"{', '.join(sub.coordinates)}",
                flush=True,
            )
        begun = time.perf_counter()
        tb = transcribe(sub, t.form, t.transcription, free_start=t.free_start)
        iw, ig = variable_index(t, block), constraint_index(t, block)
        opts = nlpsol_options(tb, options, w0[iw])
        solver = ca.nlpsol(f"mrsolve_block{number}", "ipopt", tb.nlp, opts)
        build += time.perf_counter() - begun
        begun = time.perf_counter()
        res = solver(x0=w0[iw], lbx=lbx[iw], ubx=ubx[iw], lbg=0.0, ubg=0.0)
        took = time.perf_counter() - begun
        seconds += took
        stats = solver.stats()
        w[iw] = np.asarray(res["x"]).ravel()
        lam_x[iw] = np.asarray(res["lam_x"]).ravel()
        lam_g[ig] = np.asarray(res["lam_g"]).ravel()
        objective += float(res["f"])
        info.append(
            {
                "muscles": list(sub.muscles.names),
                "coordinates": list(sub.coordinates),
                "ipopt_status": str(stats.get("return_status", "")),
                "iterations": int(stats.get("iter_count", -1)),
                "objective": float(res["f"]),
                "solve_seconds": round(took, 4),
            }
        )
    failed = [b["ipopt_status"] for b in info if b["ipopt_status"] not in SUCCESS]
    statuses = [b["ipopt_status"] for b in info]
    status = failed[0] if failed else max(statuses, key=SUCCESS.index)
    return Solution(
        t,
        w,
        lam_g,
        lam_x,
        objective,
        status,
        max(b["iterations"] for b in info),
        build,
        seconds,
        name,
        tuple(info),
    )
