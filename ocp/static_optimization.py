"""Static optimization: at every instant, minimize the sum of squared
activations plus w times the squared reserve inputs, subject to the moment
balance of eq. 11 with rigid tendons (force-length-velocity included):

    min  sum_i ( sum_m a_mi^2 + w sum_k e_Tki^2 )
    s.t. sum_m d_mki (a_mi F^a_mi + F^p_mi) + T_max e_Tki = T_IDki
         a_min <= a <= 1,  -1 <= e_T <= 1

The instants are independent, so all of them are stacked into one sparse
convex QP and solved in a single IPOPT call (a handful of iterations).

One that does not converge says why (:class:`StaticDiagnosis`): the frames
whose moments the muscles cannot balance within the reserves' bounds, the
reserve bound they need (from a linear program: the smallest bound with
which each frame balances), or, when every frame can balance, that IPOPT
stopped for another reason (its iteration limit).

Two options make it match a dynamic problem more closely (used by the
static-dynamic limit check of :mod:`mrsolve.ocp.verification`): a rigid
tendon of another length than its slack length (``tendon_length``, e.g. the
length a very stiff tendon of the paper's curves settles at, 0.995-0.997
l_T^s), and bounds on the normalized tendon force (``tendon_force_bounds``,
those of the tendon-force state of formulations 1 and 3). The force is
linear in the activation, so the force bounds are bounds on the activation.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.muscles import equilibrium

from .diagnostics import ACTIVE_FRACTION, ActiveBound, Violation
from .problem import MuscleRedundancyProblem, _pair
from .solution import SUCCESS

if TYPE_CHECKING:
    from .solver import SolverOptions

__all__ = [
    "StaticSolution",
    "StaticDiagnosis",
    "ReserveShortfall",
    "static_optimization",
    "TOLERANCE",
    "MAX_ITERATIONS",
]

#: IPOPT's ``tol`` and ``max_iter`` when no options are given. Tighter than
#: a dynamic solve's 1e-6 on purpose: the QP is convex and cheap (the simple
#: model's right leg: 16 iterations at 1e-10, 13 at 1e-6; gait2392's with
#: reserves of 250 N m: 41 and 35), and at 1e-6 its activations stay up to
#: 1.5e-4 (gait2392: 5e-4) from the optimum.
TOLERANCE = 1e-10
MAX_ITERATIONS = 200
#: A frame needs more than the reserves' bound when the smallest bound that
#: balances it exceeds it by more than this [N m], and an iterate's moment
#: imbalance smaller than this is none: far above the accuracy of the
#: problems (~1e-6 N m), far below any torque that matters.
SHORTFALL_TOLERANCE = 1e-3
#: How many violations and active bounds a diagnosis keeps (as a dynamic
#: solve's, :func:`mrsolve.ocp.diagnostics.diagnose`).
TOP = 10


@dataclass(frozen=True)
class ReserveShortfall:
    """A reserve on its bound over consecutive frames at which the muscles,
    at their best, leave it more than it may give.

    Attributes:
        coordinate: The reserve's.
        side: ``upper`` or ``lower``.
        bound: The reserve torque's bound there [N m].
        start, end: The span [s].
        frames: How many frames it spans.
        needed: The largest reserve torque the span needs [N m] (what the
            muscles cannot give, signed as the bound).
    """

    coordinate: str
    side: str
    bound: float
    start: float
    end: float
    frames: int
    needed: float

    def describe(self) -> str:
        return (
            f"reserve of {self.coordinate} on its {self.side} bound {self.bound:.4g} N m "
            f"{_span(self.start, self.end, self.frames)}, where the muscles leave it up to "
            f"{self.needed:.4g} N m"
        )


def _span(start: float, end: float, frames: int) -> str:
    """Frames from `start` to `end` [s], in words."""
    if frames == 1:
        return f"at {start:.3f} s (1 frame)"
    return f"from {start:.3f} s to {end:.3f} s ({frames} frames)"


@dataclass(frozen=True)
class StaticDiagnosis:
    """Why a static optimization did not converge, in the problem's terms
    (the counterpart of a dynamic solve's diagnosis, whose keys its JSON
    shares: ``largest_violations``, ``active_bounds``, ``advice``).

    Attributes:
        reason: One sentence.
        failing_times: Frames [s] whose moments cannot balance within the
            reserves' bounds (none: IPOPT stopped for another reason).
        shortfalls: The reserves those frames need beyond their bounds,
            largest first.
        needed_max_reserve: The smallest reserve bound T_max [N m] with
            which every frame balances (None: not found).
        violations: The iterate's largest moment imbalances, largest first.
        active_bounds: The iterate's variables on a bound, reserves first
            (their bounds as torques [N m]).
        advice: One line on what would help.
    """

    reason: str
    failing_times: tuple[float, ...]
    shortfalls: tuple[ReserveShortfall, ...]
    needed_max_reserve: float | None
    violations: tuple[Violation, ...]
    active_bounds: tuple[ActiveBound, ...]
    advice: str

    def to_json(self) -> dict:
        return {
            "reason": self.reason,
            "failing_times": list(self.failing_times),
            "reserve_shortfalls": [asdict(s) for s in self.shortfalls],
            "needed_max_reserve": self.needed_max_reserve,
            "advice": self.advice,
            "largest_violations": [asdict(v) for v in self.violations],
            "active_bounds": [
                {**asdict(b), "units": "N m" if b.variable == "reserve" else "-"}
                for b in self.active_bounds
            ],
        }

    def lines(self, count: int = 3) -> list[str]:
        """At most `count` lines: the reason, the largest shortfalls, what
        would help."""
        found = [s.describe() for s in self.shortfalls]
        return [self.reason, *found[: max(count - 2, 0)], self.advice][:count]


@dataclass(frozen=True, eq=False)
class StaticSolution:
    """Static optimization results at `times`.

    Attributes:
        times: (n,) [s].
        activations: (n, M) [-].
        reserves: (n, K) reserve torques [N m].
        tendon_forces: (n, M) [N] (rigid tendon: equal to the fiber force
            along the tendon).
        objective: Sum over instants of the cost integrand [-].
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_seconds: [s].
        muscles, coordinates: Names of the columns.
        diagnosis: Why it did not converge (None when it did).
    """

    times: np.ndarray
    activations: np.ndarray
    reserves: np.ndarray
    tendon_forces: np.ndarray
    objective: float
    status: str
    iterations: int
    solve_seconds: float
    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    diagnosis: StaticDiagnosis | None = None

    @property
    def converged(self) -> bool:
        return self.status in SUCCESS


#: How far outside the problem's data a time may lie [s] (rounding of times
#: computed from the window; beyond it the splines would extrapolate).
TIME_TOLERANCE = 1e-9


def _times(problem: MuscleRedundancyProblem, times) -> np.ndarray:
    """`times` [s] as an (n,) array (a scalar is one time) within the
    problem's data; anything else is refused (OptionError)."""
    try:
        t = np.atleast_1d(np.asarray(times, dtype=float))
    except (TypeError, ValueError):
        raise OptionError("times", times, "times [s]: a number or a 1-D array of numbers") from None
    first, last = float(problem.data.times[0]), float(problem.data.times[-1])
    if t.ndim != 1 or t.size == 0:
        raise OptionError(
            "times",
            f"an array of shape {t.shape}",
            "a number or a non-empty 1-D array of times [s]",
        )
    if not np.isfinite(t).all():
        raise OptionError("times", float(t[~np.isfinite(t)][0]), "finite times [s]")
    outside = t[(t < first - TIME_TOLERANCE) | (t > last + TIME_TOLERANCE)]
    if outside.size:
        raise OptionError(
            "times",
            float(outside[0]),
            f"times within the problem's data, {first:g} s to {last:g} s (the data of its "
            "solved window; beyond it the geometry and torques would be extrapolated)",
        )
    return t


def static_optimization(
    problem: MuscleRedundancyProblem,
    times: np.ndarray | None = None,
    *,
    activation_bounds: tuple[float, float] | None = None,
    tendon_length: np.ndarray | None = None,
    tendon_force_bounds: tuple[float, float] | None = None,
    options: SolverOptions | None = None,
    verbose: bool = False,
) -> StaticSolution:
    """Solve static optimization at `times` [s] (a number is one time;
    default: the problem's data frames), within the problem's data (times
    outside it are refused, OptionError). Activation bounds default to the
    problem's. One that does not converge carries its diagnosis.

    Args:
        tendon_length: (n, M) normalized length lT~ [-] of the rigid tendons
            at `times` (default 1: the slack length); the fiber velocity
            then includes the tendon's lengthening rate.
        tendon_force_bounds: (min, max) normalized tendon force F_T / F_M^0
            [-] (default: none).
        options: IPOPT's tolerance, iteration limit and linear solver
            (:class:`~mrsolve.ocp.solver.SolverOptions`; its other fields do
            not apply; default: :data:`TOLERANCE`, :data:`MAX_ITERATIONS`,
            MUMPS).
        verbose: Print IPOPT's iterations.
    """
    if not isinstance(problem, MuscleRedundancyProblem):
        raise TypeError(
            f"static_optimization(problem): expected a MuscleRedundancyProblem, got "
            f"{type(problem).__name__}; build one with build_problem(spec)"
        )
    data = problem.data if times is None else problem.data.sample(_times(problem, times))
    t = data.times
    n, m, k = t.size, problem.n_muscles, problem.n_coordinates
    params = problem.muscles
    lmt, vmt = data.length, data.velocity
    if tendon_length is not None:
        try:
            lt = np.broadcast_to(np.asarray(tendon_length, dtype=float), (n, m))
        except ValueError:
            shape = np.shape(tendon_length)
            raise OptionError(
                "tendon_length", f"an array of shape {shape}", f"shape ({n}, {m}) (times, muscles)"
            ) from None
        lmt = lmt - params.l_Ts * (lt - 1.0)  # fiber along the tendon as for l_T = l_Ts
        if n > 1:
            vmt = vmt - params.l_Ts * np.gradient(lt, t, axis=0)
    active, passive = equilibrium.rigid_tendon_forces(params, lmt, vmt)
    # A slack tendon transmits nothing (l_MT <= l_T^s f_t^-1(0)).
    slack = equilibrium.slack_tendon(params, lmt)
    active = np.where(slack, 0.0, np.asarray(active))  # (n, M) [N]
    passive = np.where(slack, 0.0, np.asarray(passive))
    if activation_bounds is None:
        lo, hi = problem.bounds.activation
    else:
        lo, hi = _pair("activation_bounds", activation_bounds)
        if lo < 0 or hi > 1:
            raise OptionError("activation_bounds", (lo, hi), "bounds within [0, 1]")
    a_lo, a_hi = np.full((n, m), float(lo)), np.full((n, m), float(hi))
    if tendon_force_bounds is not None:
        # F_T = a active + passive in [f_min, f_max] F_M0, with active > 0.
        ok = active > 1e-9 * params.F_M0
        safe = np.where(ok, active, 1.0)
        f_lo, f_hi = (b * params.F_M0 for b in _pair("tendon_force_bounds", tendon_force_bounds))
        a_lo = np.where(ok, np.maximum(a_lo, (f_lo - passive) / safe), a_lo)
        a_hi = np.where(ok, np.minimum(a_hi, (f_hi - passive) / safe), a_hi)
        a_lo = np.minimum(a_lo, a_hi)
    a = ca.SX.sym("a", m, n)
    e = ca.SX.sym("e", k, n)
    f = ca.sumsqr(a) + problem.weight * ca.sumsqr(e)
    w = ca.vertcat(ca.vec(a), ca.vec(e))
    ipopt = {
        "print_level": 5 if verbose else 0,
        "sb": "yes",
        "tol": TOLERANCE if options is None else options.tolerance,
        "max_iter": MAX_ITERATIONS if options is None else int(options.max_iterations),
    }
    if options is not None:
        ipopt["linear_solver"] = options.linear_solver
    # Built as before the diagnosis existed (one frame after the other), so
    # that the QP, and the hot guesses made from it, stay bit for bit.
    g = []
    for i in range(n):
        arm = ca.DM(data.moment_arm[i])  # (M, K)
        force = a[:, i] * ca.DM(active[i]) + ca.DM(passive[i])
        g.append(ca.mtimes(arm.T, force) + problem.max_reserve * e[:, i] - ca.DM(data.torque[i]))
    g = ca.vertcat(*g)
    solver = ca.nlpsol("static", "ipopt", {"x": w, "f": f, "g": g}, _nlpsol_options(ipopt))
    e_lo, e_hi = problem.bounds.reserve
    lbx = np.r_[a_lo.ravel(), np.full(k * n, e_lo)]
    ubx = np.r_[a_hi.ravel(), np.full(k * n, e_hi)]
    started = time.perf_counter()
    res = solver(x0=np.r_[np.full(m * n, 0.1), np.zeros(k * n)], lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    seconds = time.perf_counter() - started
    sol = np.asarray(res["x"]).ravel()
    act = sol[: m * n].reshape(n, m)
    res_in = sol[m * n :].reshape(n, k)
    stats = solver.stats()
    status = str(stats.get("return_status", ""))
    iterations = int(stats.get("iter_count", -1))
    diagnosis = None
    if status not in SUCCESS:
        residual = np.asarray(res["g"]).reshape(n, k)  # g stacks the frames' (K,) columns
        diagnosis = _diagnose(
            problem,
            data,
            status,
            iterations,
            (a, _imbalance(data, a, active, passive)),
            (a_lo, a_hi),
            act,
            res_in,
            residual,
        )
    return StaticSolution(
        t,
        act,
        res_in * problem.max_reserve,
        act * active + passive,
        float(res["f"]),
        status,
        iterations,
        seconds,
        tuple(params.names),
        tuple(problem.coordinates),
        diagnosis,
    )


def _nlpsol_options(ipopt: dict) -> dict:
    return {"ipopt": ipopt, "print_time": False}


def _imbalance(data, a: ca.SX, active: np.ndarray, passive: np.ndarray) -> ca.SX:
    """(K, n) moments of the muscles at activations `a` (M, n) less the
    inverse dynamics torques [N m]."""
    columns = []
    for i in range(data.times.size):
        force = a[:, i] * ca.DM(active[i]) + ca.DM(passive[i])
        columns.append(ca.mtimes(ca.DM(data.moment_arm[i]).T, force) - ca.DM(data.torque[i]))
    return ca.horzcat(*columns)


def _needed_reserves(problem, a: ca.SX, imbalance: ca.SX, a_bounds):
    """(n,) the smallest reserve bound T_max [N m] with which the muscles,
    within their bounds, balance each frame, and (n, K) the reserve torques
    [N m] they then leave (a linear program, feasible whenever the reserves'
    bounds straddle 0; its small squared term picks, among its optima, the
    smallest reserves at the coordinates that do not set T_max). None when
    it does not solve."""
    k, n = imbalance.shape
    e_lo, e_hi = problem.bounds.reserve
    bound = ca.SX.sym("T", 1, n)  # each frame's T_max [N m]
    reserve = ca.SX.sym("r", k, n)  # [N m]
    scale = max(float(np.abs(problem.data.torque).max()), 1.0)  # [N m]
    f = ca.sum2(bound) / scale + 1e-6 * ca.sumsqr(reserve / scale)
    g = ca.vertcat(
        ca.vec(imbalance + reserve),
        ca.vec(reserve - e_hi * ca.repmat(bound, k, 1)),
        ca.vec(reserve - e_lo * ca.repmat(bound, k, 1)),
    )
    x = ca.vertcat(ca.vec(a), ca.vec(reserve), bound.T)
    ipopt = {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": MAX_ITERATIONS}
    lp = ca.nlpsol("static_reserves", "ipopt", {"x": x, "f": f, "g": g}, _nlpsol_options(ipopt))
    a_lo, a_hi = a_bounds
    free, kn = np.full(k * n, np.inf), np.zeros(k * n)
    res = lp(
        x0=np.r_[np.clip(0.1, a_lo, a_hi).ravel(), kn, np.full(n, problem.max_reserve)],
        lbx=np.r_[a_lo.ravel(), -free, np.zeros(n)],
        ubx=np.r_[a_hi.ravel(), free, np.full(n, np.inf)],
        lbg=np.r_[kn, -free, kn],
        ubg=np.r_[kn, kn, free],
    )
    if lp.stats().get("return_status") not in SUCCESS:
        return None
    x = np.asarray(res["x"]).ravel()[a.numel() :]
    return x[k * n :], x[: k * n].reshape(n, k)


def _spans(on: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True in `on` (n,)."""
    edges = np.diff(np.r_[0, on.astype(int), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1, strict=True))


def _shortfalls(problem, times, needed: np.ndarray) -> list[ReserveShortfall]:
    """The spans of frames at which `needed` (n, K) [N m] exceeds the
    reserves' bounds, largest need first."""
    t_max = problem.max_reserve
    out = []
    for side, bound, sign in (
        ("upper", problem.bounds.reserve[1] * t_max, 1.0),
        ("lower", problem.bounds.reserve[0] * t_max, -1.0),
    ):
        beyond = sign * (needed - bound) > SHORTFALL_TOLERANCE
        for col, name in enumerate(problem.coordinates):
            for first, last in _spans(beyond[:, col]):
                worst = needed[first : last + 1, col]
                out.append(
                    ReserveShortfall(
                        name,
                        side,
                        float(bound),
                        float(times[first]),
                        float(times[last]),
                        int(last - first + 1),
                        float(worst[np.argmax(sign * worst)]),
                    )
                )
    out.sort(key=lambda s: -abs(s.needed))
    return out


def _active_bounds(problem, times, parts) -> list[ActiveBound]:
    """The iterate's variables on a bound: `parts` are (variable, names,
    values (n, c), lower (n, c), upper (n, c)); reserves first, then by how
    many frames."""
    out = []
    for variable, names, values, lo, hi in parts:
        tol = ACTIVE_FRACTION * np.maximum(hi - lo, 1e-12)
        for side, on, bound in (
            ("lower", (hi > lo) & (values <= lo + tol), lo),
            ("upper", (hi > lo) & (values >= hi - tol), hi),
        ):
            for col in np.flatnonzero(on.any(axis=0)):
                idx = np.flatnonzero(on[:, col])
                out.append(
                    ActiveBound(
                        variable,
                        names[col],
                        side,
                        float(bound[idx[0], col]),
                        float(times[idx[0]]),
                        float(times[idx[-1]]),
                        int(idx.size),
                    )
                )
    out.sort(key=lambda b: (b.variable != "reserve", -b.points))
    return out


def _round_up(value: float, digits: int = 4) -> float:
    """`value` > 0 rounded up to `digits` significant digits (a bound that
    suffices, unlike one rounded to the nearest)."""
    step = 10.0 ** (np.floor(np.log10(value)) - digits + 1)
    return float(np.ceil(value / step) * step)


def _diagnose(problem, data, status, iterations, symbols, a_bounds, act, res_in, residual):
    """The :class:`StaticDiagnosis` of an iterate: activations `act` (n, M),
    reserve inputs `res_in` (n, K), moment balance `residual` (n, K) [N m]."""
    times = data.times
    t_max = problem.max_reserve
    e_lo, e_hi = problem.bounds.reserve
    found = _needed_reserves(problem, *symbols, a_bounds)
    if found is None:  # reserves' bounds that do not straddle 0: the iterate's word
        shortfalls, needed_max = [], None
        failing = np.abs(residual).max(axis=1) > SHORTFALL_TOLERANCE
    else:
        frame_max, needed = found
        shortfalls, needed_max = _shortfalls(problem, times, needed), float(frame_max.max())
        failing = frame_max > t_max + SHORTFALL_TOLERANCE
    if failing.any():
        at = times[failing]
        span = f"{at[0]:.3f} s" if at.size == 1 else f"{at[0]:.3f} s to {at[-1]:.3f} s"
        reason = (
            f"{at.size} of {times.size} frames cannot balance within the reserves' bounds "
            f"({e_lo * t_max:g} to {e_hi * t_max:g} N m): {span}"
        )
        if needed_max is not None and needed_max > t_max:
            wider = f"raise --max-reserve to at least {_round_up(needed_max):g} N m"
        else:
            wider = "widen the reserves' bounds (--bound reserve, --max-reserve)"
        advice = f"{wider}, or check the inverse dynamics (the loads, their times) at those frames"
    elif status == "Maximum_Iterations_Exceeded":
        reason = (
            f"IPOPT stopped at its iteration limit ({iterations}) before converging; every "
            "frame can balance within the reserves' bounds"
        )
        advice = f"raise --max-iterations (it was {iterations}; tens of iterations suffice)"
    else:
        reason = (
            f"IPOPT stopped ({status}) though every frame can balance within the reserves' bounds"
        )
        advice = "try another --linear-solver or a looser --tolerance"
    violations = [
        Violation(
            "moment balance",
            problem.coordinates[col],
            float(times[row]),
            float(residual[row, col]),
            "N m",
            float(abs(residual[row, col])),
        )
        for row, col in zip(*np.nonzero(np.abs(residual) > SHORTFALL_TOLERANCE), strict=True)
    ]
    violations.sort(key=lambda v: -v.size)
    a_lo, a_hi = a_bounds
    bounds = _active_bounds(
        problem,
        times,
        (
            ("activation", problem.muscles.names, act, a_lo, a_hi),
            (
                "reserve",
                problem.coordinates,
                res_in * t_max,
                np.full_like(res_in, e_lo * t_max),
                np.full_like(res_in, e_hi * t_max),
            ),
        ),
    )
    return StaticDiagnosis(
        reason,
        tuple(float(x) for x in times[failing]),
        tuple(shortfalls),
        needed_max,
        tuple(violations[:TOP]),
        tuple(bounds[:TOP]),
        advice,
    )
