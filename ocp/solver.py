"""IPOPT on the collocation NLP (exact first and second derivatives).

:class:`Solver` is IPOPT built once for one transcribed problem and run from
any start (the production path of :func:`solve`, and of the verification's
re-solves). IPOPT solves with MUMPS unless told otherwise. The exact
Jacobian and Hessian are assembled from per-instant ones
(:mod:`mrsolve.ocp.derivatives`); ``SolverOptions(derivatives="casadi")``
lets CasADi differentiate the whole NLP graph instead (the same
derivatives, slower). A problem whose muscles fall into independent blocks
(:mod:`mrsolve.ocp.blocks`) is solved block by block. Measured choices and
their figures are in ``benchmarks/history.md``.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import signal
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError

from .blocks import blocks, subproblem
from .derivatives import assemble, compiled, point_derivatives
from .feasibility import MODES, prepare
from .formulations import Formulation
from .formulations import formulation as formulation_by_number
from .guess import GUESSES, initial_guess
from .nlp import Transcribed, transcribe
from .problem import MuscleRedundancyProblem
from .solution import SUCCESS, BlockResult, Solution
from .transcription import Transcription, make

__all__ = [
    "SolverOptions",
    "Solver",
    "solve",
    "check_solve_arguments",
    "nlpsol_options",
    "objective_scale",
    "start_violation",
    "BADLY_SCALED_START",
    "linear_solver_available",
]

#: A start whose largest constraint value exceeds this gets MUMPS's
#: row/column scaling (``SolverOptions.mumps_scaling="auto"``): far above
#: the ordinary starts' values and far below those of starts that stretch
#: tendons to absurd forces (the values seen are in ``benchmarks/history.md``).
BADLY_SCALED_START = 1e6


@functools.cache
def linear_solver_available(name: str) -> bool:
    """Whether IPOPT in this CasADi build can use linear solver `name` (a
    one-variable problem solved with it)."""
    x = ca.MX.sym("x")
    try:
        probe = ca.nlpsol(
            "probe",
            "ipopt",
            {"x": x, "f": (x - 1) ** 2},
            {"ipopt": {"linear_solver": name, "print_level": 0, "sb": "yes"}, "print_time": False},
        )
        probe(x0=0)
    except RuntimeError:
        return False
    return bool(probe.stats().get("success"))


def _check_ipopt_option(name, value) -> None:
    """Refuse (OptionError) an IPOPT option this IPOPT does not know, or a
    value it does not take: IPOPT checks its options only when a solver is
    built, after the problem has been transcribed."""
    if not isinstance(name, str):
        raise OptionError("extra", name, "IPOPT option names (strings)")
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise OptionError(f"extra[{name!r}]", value, "a number or a string, as IPOPT takes")
    problem = _ipopt_option_problem(name, value)
    if problem == "name":
        raise OptionError(
            "extra",
            name,
            "the names of IPOPT options (https://coin-or.github.io/Ipopt/OPTIONS.html)",
        )
    if problem:
        raise OptionError(f"extra[{name!r}]", value, f"a value IPOPT takes for {name} ({problem})")


@functools.cache
def _ipopt_option_problem(name: str, value: str | int | float) -> str:
    """What IPOPT finds wrong with option `name` = `value` (``name``: no such
    option; "": nothing), found by building a one-variable solver with it."""
    x = ca.MX.sym("x")
    try:
        ca.nlpsol(
            "option_probe",
            "ipopt",
            {"x": x, "f": x**2},
            {"ipopt": {"print_level": 0, "sb": "yes", name: value}, "print_time": False},
        )
    except RuntimeError as e:
        message = str(e)
        if "No such IPOPT option" in message:
            return "name"
        if "type mismatch" in message:
            return "a value of another type: see IPOPT's options"
        return "IPOPT's message is printed above; see IPOPT's options"
    return ""


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings (the paper's: tolerance 1e-6, at most 2000 iterations).

    Attributes:
        tolerance: IPOPT ``tol``.
        max_iterations: IPOPT ``max_iter``.
        linear_solver: ``mumps`` (bundled) or another IPOPT linear solver
            available in the CasADi build (e.g. ``spral``; ``ma57`` needs
            HSL's library).
        verbose: Print IPOPT's iterations.
        expand: Expand the NLP to one SX graph (with ``derivatives="casadi"``:
            slower to build, faster iterations).
        derivatives: ``assembled`` (exact Jacobian and Hessian assembled
            from the per-instant ones, :mod:`mrsolve.ocp.derivatives`) or
            ``casadi`` (CasADi differentiates the whole NLP graph). Both
            give the same derivatives.
        codegen: Compile the per-instant functions to C (with
            ``derivatives="assembled"``): IPOPT's function evaluations take
            a third of the interpreted time. Built once per distinct
            function (formulation, muscles and coordinates counted, options:
            about 1 s) and kept under :func:`mrsolve.models.paths.cache_dir`;
            without a C compiler the functions stay interpreted.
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
        warm_start: Start from given multipliers as well as the primal
            point, with the barrier parameter at the tolerance (for re-solves
            of a nearby problem from its optimum).
        infeasible: What to do with bounds that cannot hold at all
            (:mod:`mrsolve.ocp.feasibility`): ``relax`` (widen only those,
            with a warning), ``drop`` (leave those muscles out, with a
            warning) or ``error`` (stop before solving).
        progress: Called after every IPOPT iteration with (iteration,
            objective [s], largest constraint violation), e.g. to show
            progress when IPOPT's own output is off (None: not called).
        extra: More IPOPT options by name (checked by IPOPT when the
            options are made: OptionError for a name or value it refuses).
    """

    tolerance: float = 1e-6
    max_iterations: int = 2000
    linear_solver: str = "mumps"
    verbose: bool = True
    expand: bool = False
    derivatives: str = "assembled"
    codegen: bool = True
    threads: int = 1
    scale_objective: bool = True
    decompose: bool = True
    mumps_scaling: str = "auto"
    warm_start: bool = False
    infeasible: str = "relax"
    progress: Callable[[int, float, float], None] | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.tolerance, (int, float)) and 0 < self.tolerance < 1):
            raise OptionError("tolerance", self.tolerance, "a number in (0, 1), e.g. 1e-6")
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 0:
            raise OptionError("max_iterations", self.max_iterations, "an integer >= 0")
        if self.derivatives not in ("assembled", "casadi"):
            raise OptionError("derivatives", self.derivatives, "assembled or casadi")
        if self.mumps_scaling not in ("auto", "on", "off"):
            raise OptionError("mumps_scaling", self.mumps_scaling, "auto, on or off")
        if int(self.threads) != self.threads or self.threads < 1:
            raise OptionError("threads", self.threads, "an integer >= 1")
        if self.infeasible not in MODES:
            raise OptionError("infeasible", self.infeasible, " or ".join(MODES))
        if not isinstance(self.extra, Mapping):
            raise TypeError(
                f"SolverOptions extra: expected a dict of IPOPT options, got "
                f"{type(self.extra).__name__}"
            )
        for name, value in self.extra.items():
            _check_ipopt_option(name, value)
        if not linear_solver_available(self.linear_solver):
            usable = [s for s in ("mumps", "spral", "ma27", "ma57") if linear_solver_available(s)]
            raise OptionError(
                "linear_solver",
                self.linear_solver,
                f"one this IPOPT build can use: {', '.join(usable)}",
            )

    def with_(self, **changes) -> SolverOptions:
        return replace(self, **changes)


def objective_scale(t: Transcribed) -> float:
    """IPOPT's ``obj_scaling_factor`` for `t`: 1 / mesh step [1/s]."""
    return 1.0 / t.step


def start_violation(t: Transcribed, w0: np.ndarray) -> float:
    """Largest absolute constraint value of `t`'s NLP at `w0` (mixed units:
    defects in state units per second, moments in N m, normalized forces)."""
    g = ca.Function("start_violation", [t.w], [t.g])
    values = t.violation(np.asarray(g(w0)).ravel())
    return float(np.abs(values).max()) if values.size else 0.0


def _ipopt_options(options: SolverOptions, t: Transcribed, w0: np.ndarray | None) -> dict:
    """IPOPT's own options for `t` started from `w0`."""
    ipopt = {
        "tol": options.tolerance,
        "max_iter": int(options.max_iterations),
        "linear_solver": options.linear_solver,
        "print_level": 5 if options.verbose else 0,
        "sb": "yes",
        "nlp_scaling_method": "gradient-based",
        # IPOPT scales each constraint by 100 / its largest gradient at the
        # start, down to this factor (its default 1e-8). Starts whose tendons
        # are stretched far (formulation 4 from the paper's arbitrary guess)
        # have gradients so large that, scaled by 1e-8, the moment balance
        # hardly counts; the floor acts on gradients above 1e6 only.
        "nlp_scaling_min_value": 1e-4,
    }
    if options.linear_solver == "mumps":
        # Approximate minimum fill ordering: with the moment arms' structural
        # zeros it gives the smallest factorizations of these KKT systems.
        ipopt["mumps_pivot_order"] = 2
        # MUMPS's own scaling and MC64 permutation cost more than they give
        # on ordinary starts; IPOPT's NLP scaling stays. Starts so far from
        # feasible that the KKT matrix spans ~1e12 get the iterative
        # row/column scaling (ICNTL(8) = 8), without which MUMPS delays most
        # of its pivots.
        ipopt["mumps_permuting_scaling"] = 0
        scale = options.mumps_scaling == "on" or (
            options.mumps_scaling == "auto"
            and w0 is not None
            and start_violation(t, w0) > BADLY_SCALED_START
        )
        ipopt["mumps_scaling"] = 8 if scale else 0
    if options.scale_objective:
        ipopt["obj_scaling_factor"] = objective_scale(t)
    if options.warm_start:
        ipopt.update(
            {
                "warm_start_init_point": "yes",
                "mu_init": options.tolerance,
                "warm_start_bound_push": 1e-12,
                "warm_start_slack_bound_push": 1e-12,
                "warm_start_mult_bound_push": 1e-12,
            }
        )
    ipopt.update(options.extra)
    return ipopt


def nlpsol_options(t: Transcribed, options: SolverOptions, w0: np.ndarray | None = None) -> dict:
    """``nlpsol`` options for `t` started from `w0`: IPOPT's, plus the
    assembled derivative functions unless ``options.derivatives ==
    "casadi"``."""
    return nlpsol_inputs(t, options, w0)[1]


def nlpsol_inputs(
    t: Transcribed, options: SolverOptions, w0: np.ndarray | None = None
) -> tuple[dict, dict]:
    """(NLP, options) for ``nlpsol``: `t`'s NLP (with assembled derivatives:
    the same NLP evaluated by the per-point functions they are assembled
    from) and :func:`nlpsol_options`."""
    opts = {
        # The MX graph of mapped SX functions is kept: expanding it makes
        # iterations faster but building the exact Hessian much slower.
        "expand": options.expand,
        "ipopt": _ipopt_options(options, t, w0),
        "print_time": False,
        # IPOPT backtracks from trial points where an exponential
        # overflows; CasADi's warning for each of them is noise to the user.
        "show_eval_warnings": False,
    }
    opts["iteration_callback"] = _IterationCallback(t, options.progress)
    if options.derivatives == "casadi":
        return t.nlp, opts
    ds = []
    for segment in t.segments:
        if options.codegen:
            from mrsolve.models.paths import cache_dir

            say = _say_compiling if options.verbose else None
            ds.append(compiled(segment.graph.function, cache_dir() / "codegen", on_compile=say))
        else:
            ds.append(point_derivatives(segment.graph.function))
    threads = int(options.threads)
    functions = assemble(ds, t.segments, "thread" if threads > 1 else "serial", threads)
    nlp = functions.pop("nlp")
    opts.update(functions)
    # The multipliers come from IPOPT; CasADi's own gradient of the
    # Lagrangian (to recompute them after the solve) is not needed.
    opts["no_nlp_grad"] = True
    opts["expand"] = False
    return nlp, opts


def _say_compiling() -> None:
    print("compiling the NLP's functions to C (once for this problem shape)")


class _IterationCallback(ca.Callback):
    """Calls ``progress(iteration, objective, largest violation)`` after
    each IPOPT iteration (when given), and asks IPOPT to stop once Ctrl-C
    is noted (:func:`_deferred_interrupt`)."""

    def __init__(self, t: Transcribed, progress: Callable[[int, float, float], None] | None):
        ca.Callback.__init__(self)
        self.nx, self.ng = t.n_w, t.n_g
        self.violation = t.violation
        self.progress, self.count = progress, 0
        self.construct("mrsolve_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        # Only f and g are passed on (each input passed costs a copy into
        # Python every iteration).
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name == "g" and self.progress is not None:
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        # CasADi's buffers, read in place (copying a DM into Python every
        # iteration is costly for thousands of constraints).
        names = ca.nlpsol_out()
        f = np.frombuffer(arg[names.index("f")], dtype=float)[0]
        g = None if self.progress is None else np.frombuffer(arg[names.index("g")], dtype=float)
        stop = self._report(f, g)
        np.frombuffer(res[0], dtype=float)[:] = stop
        return 0

    def eval(self, arg):  # CasADi without buffer callbacks
        names = ca.nlpsol_out()
        g = None if self.progress is None else np.asarray(arg[names.index("g")])
        return [self._report(float(arg[names.index("f")]), g)]

    def _report(self, f: float, g: np.ndarray | None) -> float:
        """1.0 (IPOPT stops) once interrupted, else 0.0."""
        try:
            self.count += 1
            if self.progress is not None:
                v = self.violation(g)
                self.progress(self.count, float(f), float(np.abs(v).max()) if v.size else 0.0)
        except KeyboardInterrupt:  # where Ctrl-C is not deferred (another thread)
            _INTERRUPT.requested = True
        return float(_INTERRUPT.requested)


class _Interrupt:
    """Whether Ctrl-C came while IPOPT ran."""

    requested = False


_INTERRUPT = _Interrupt()


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """Run the block with Ctrl-C noted instead of raised, and raise
    KeyboardInterrupt after it when it came.

    Raised inside IPOPT's run, KeyboardInterrupt would stop it in one of
    CasADi's Python callbacks (the assembled derivatives, the progress),
    which CasADi reports as a failed solve (``NonIpopt_Exception_Thrown``)
    whose iterate would then replace the earlier results: the iteration
    callback asks IPOPT to stop instead, and the caller gets the
    interrupt. Outside the main thread (or with a handler of the caller's)
    signals are left alone."""
    plain = signal.getsignal(signal.SIGINT) is signal.default_int_handler
    if threading.current_thread() is not threading.main_thread() or not plain:
        yield
    else:

        def note(_signum, _frame) -> None:
            _INTERRUPT.requested = True

        signal.signal(signal.SIGINT, note)
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if _INTERRUPT.requested:
        _INTERRUPT.requested = False
        raise KeyboardInterrupt


class Solver:
    """IPOPT built once for the NLP `t` with `options` (MUMPS scaling chosen
    for the start `w0`, when given), run from any start with any bounds."""

    def __init__(
        self,
        t: Transcribed,
        options: SolverOptions | None = None,
        w0: np.ndarray | None = None,
        name: str = "mrsolve",
    ):
        started = time.perf_counter()
        self.transcribed = t
        self.options = options or SolverOptions()
        nlp, opts = nlpsol_inputs(t, self.options, w0)
        # CasADi holds the iteration callback by a weak reference only.
        self._callback = opts.get("iteration_callback")
        self._nlpsol = ca.nlpsol(name, "ipopt", nlp, opts)
        self.build_seconds = time.perf_counter() - started

    def run(
        self,
        w0: np.ndarray,
        *,
        lbx: np.ndarray | None = None,
        ubx: np.ndarray | None = None,
        multipliers: Solution | None = None,
        guess: str = "warm start",
        build_seconds: float = 0.0,
    ) -> Solution:
        """Solve from `w0` (bounds default to the NLP's; `multipliers`: a
        solution of the same NLP whose multipliers start a warm start)."""
        t = self.transcribed
        _check_start(t, w0, "w0")
        kw = {"x0": w0, "lbg": t.lbg, "ubg": t.ubg}
        kw["lbx"] = t.lbx if lbx is None else lbx
        kw["ubx"] = t.ubx if ubx is None else ubx
        if multipliers is not None:
            kw["lam_x0"], kw["lam_g0"] = multipliers.lam_x, multipliers.lam_g
        started = time.perf_counter()
        with _deferred_interrupt():
            res = self._nlpsol(**kw)
        seconds = time.perf_counter() - started
        stats = self._nlpsol.stats()
        return Solution(
            t,
            np.asarray(res["x"]).ravel(),
            np.asarray(res["lam_g"]).ravel(),
            np.asarray(res["lam_x"]).ravel(),
            float(res["f"]),
            str(stats.get("return_status", "")),
            int(stats.get("iter_count", -1)),
            build_seconds + self.build_seconds,
            seconds,
            guess,
        )


def _transcription(transcription: str | Transcription, intervals: int, degree: int):
    if isinstance(transcription, Transcription):
        return transcription
    return make(transcription, intervals, degree)


def _brief(value) -> str:
    """`value` for a message: a long sequence by its type and length."""
    text = repr(value)
    if len(text) <= 60:
        return text
    size = f" of {len(value)} values" if hasattr(value, "__len__") else ""
    return f"a {type(value).__name__}{size}"


def _settings(
    formulation: int | Formulation,
    transcription: str | Transcription,
    intervals: int,
    degree: int,
    guess: str | np.ndarray,
) -> tuple[Formulation, Transcription]:
    """The formulation and transcription :func:`solve` is given, and its
    guess checked (an NLP vector's length is checked once transcribed);
    OptionError for a value none of them takes."""
    form = (
        formulation if isinstance(formulation, Formulation) else formulation_by_number(formulation)
    )
    tr = _transcription(transcription, intervals, degree)
    if isinstance(guess, str):
        if guess not in GUESSES:
            raise OptionError("guess", guess, " or ".join(GUESSES))
    elif not isinstance(guess, np.ndarray):
        raise OptionError(
            "guess",
            _brief(guess),
            f"{', '.join(GUESSES)} or an NLP vector (a NumPy array, e.g. a solution's w)",
        )
    return form, tr


#: :func:`solve`'s keyword arguments that :func:`check_solve_arguments` takes.
SOLVE_ARGUMENTS = ("formulation", "transcription", "intervals", "degree", "guess")


def check_solve_arguments(arguments: Mapping) -> None:
    """Refuse (OptionError), before any work, keyword arguments for
    :func:`solve` that it would refuse: an unknown keyword, or a value
    ``formulation``, ``transcription``, ``intervals``, ``degree`` or
    ``guess`` cannot take (``fixed_initial_state`` is checked by solve)."""
    if not isinstance(arguments, Mapping):
        raise TypeError(
            f"solve options: expected a dict of solve()'s keyword arguments, got "
            f"{type(arguments).__name__}"
        )
    parameters = inspect.signature(solve).parameters
    # The problem and the options are given apart from these.
    accepted = [name for name in parameters if name not in ("problem", "options")]
    for key in arguments:
        if key not in accepted:
            raise OptionError(
                "solve option", key, f"one of solve()'s keywords: {', '.join(accepted)}"
            )
    _settings(**{k: arguments.get(k, parameters[k].default) for k in SOLVE_ARGUMENTS})


def _check_start(t: Transcribed, w0: np.ndarray, option: str = "guess") -> None:
    """Refuse (OptionError naming `option`) a start vector that is not one
    of `t`'s NLP."""
    if np.shape(w0) != (t.n_w,):
        raise OptionError(
            option,
            f"an array of shape {np.shape(w0)}",
            f"an NLP vector of this problem, formulation and mesh: shape ({t.n_w},)",
        )


def solve(
    problem: MuscleRedundancyProblem,
    *,
    formulation: int | Formulation = 3,
    transcription: str | Transcription = "lgr",
    intervals: int = 100,
    degree: int = 3,
    guess: str | np.ndarray = "arbitrary",
    options: SolverOptions | None = None,
    fixed_initial_state: np.ndarray | None = None,
) -> Solution:
    """Solve the problem by direct collocation.

    Args:
        problem: The declared problem (:func:`~mrsolve.ocp.problem.build_problem`).
        formulation: 1 to 4 (the paper's; 3 is the fastest robust one).
        transcription: ``lgr`` or ``trapezoidal``, or a Transcription.
        intervals: Number of mesh intervals (paper: 100).
        degree: Collocation degree for ``lgr`` (paper: 3).
        guess: ``arbitrary`` (the paper's guess, fiber lengths clipped to
            the tendon force bounds), ``paper`` (the paper's guess as
            printed), ``hot`` (from static optimization)
            (:mod:`mrsolve.ocp.guess`), or an NLP vector of this problem,
            formulation and mesh (warm start, e.g. a solution's ``w``).
        options: IPOPT settings (a :class:`SolverOptions`).
        fixed_initial_state: Fix the states at the initial time to these
            values (nx,) (used by the costate check).
    """
    if not isinstance(problem, MuscleRedundancyProblem):
        raise TypeError(
            f"solve(problem): expected a MuscleRedundancyProblem, got {type(problem).__name__}; "
            "build one with build_problem(spec)"
        )
    if options is None:
        options = SolverOptions()
    elif not isinstance(options, SolverOptions):
        raise TypeError(
            f"solve(options=...): expected a SolverOptions, got {type(options).__name__}; "
            "pass SolverOptions(verbose=False, ...)"
        )
    form, tr = _settings(formulation, transcription, intervals, degree, guess)
    started = time.perf_counter()
    problem, feasibility = prepare(problem, form, options.infeasible)
    for f in feasibility.findings:
        what = "widened" if feasibility.mode == "relax" else "muscle left out"
        warnings.warn(f"{f.describe()}; {what}", stacklevel=2)
    t = transcribe(problem, form, tr, free_start=fixed_initial_state is None)
    name = guess if isinstance(guess, str) else "warm start"
    w0 = guess if isinstance(guess, np.ndarray) else initial_guess(t, guess)
    _check_start(t, w0)
    lbx, ubx = t.lbx.copy(), t.ubx.copy()
    if fixed_initial_state is not None:
        initial = t.layout.states_slice.start + np.arange(t.layout.nx)
        lbx[initial] = ubx[initial] = fixed_initial_state
    # Measured data and estimated parameters couple the muscles through
    # shared decision variables: one block.
    parts = blocks(problem) if options.decompose and not problem.informed else ()
    build = time.perf_counter() - started
    if len(parts) <= 1:
        sol = Solver(t, options, w0).run(w0, lbx=lbx, ubx=ubx, guess=name, build_seconds=build)
    else:
        sol = _solve_blocks(t, parts, options, w0, lbx, ubx, name, build)
    return replace(sol, feasibility=feasibility)


def _solve_blocks(t, parts, options, w0, lbx, ubx, name, build) -> Solution:
    """Solve the blocks of `t`'s problem one after the other and put their
    solutions together in the whole NLP's layout (:mod:`mrsolve.ocp.blocks`)."""
    layout = t.layout
    w, lam_x = np.zeros(layout.n_w), np.zeros(layout.n_w)
    lam_g = np.zeros(layout.n_g)
    objective, seconds, results = 0.0, 0.0, []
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
        iw = layout.variable_index(block.muscles, block.coordinates)
        ig = layout.constraint_index(block.muscles, block.coordinates)
        solver = Solver(tb, options, w0[iw], name=f"mrsolve_block{number}")
        build += time.perf_counter() - begun
        sol = solver.run(w0[iw], lbx=lbx[iw], ubx=ubx[iw], guess=name)
        seconds += sol.solve_seconds
        w[iw], lam_x[iw], lam_g[ig] = sol.w, sol.lam_x, sol.lam_g
        objective += sol.objective
        results.append(
            BlockResult(
                tuple(sub.muscles.names),
                tuple(sub.coordinates),
                sol.status,
                sol.iterations,
                sol.objective,
                sol.solve_seconds,
            )
        )
    failed = [b.status for b in results if b.status not in SUCCESS]
    status = failed[0] if failed else max((b.status for b in results), key=SUCCESS.index)
    return Solution(
        t,
        w,
        lam_g,
        lam_x,
        objective,
        status,
        max(b.iterations for b in results),
        build,
        seconds,
        name,
        tuple(results),
    )
