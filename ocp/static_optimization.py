"""Static optimization: at every instant, minimize the sum of squared
activations plus w times the squared reserve inputs, subject to the moment
balance of eq. 11 with rigid tendons (force-length-velocity included):

    min  sum_i ( sum_m a_mi^2 + w sum_k e_Tki^2 )
    s.t. sum_m d_mki (a_mi F^a_mi + F^p_mi) + T_max e_Tki = T_IDki
         a_min <= a <= 1,  -1 <= e_T <= 1

The instants are independent, so all of them are stacked into one sparse
convex QP and solved in a single IPOPT call (a handful of iterations).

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
from dataclasses import dataclass

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import OptionError
from mrsolve.muscles import equilibrium

from .problem import MuscleRedundancyProblem, _pair
from .solution import SUCCESS

__all__ = ["StaticSolution", "static_optimization"]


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
    verbose: bool = False,
) -> StaticSolution:
    """Solve static optimization at `times` [s] (a number is one time;
    default: the problem's data frames), within the problem's data (times
    outside it are refused, OptionError). Activation bounds default to the
    problem's.

    Args:
        tendon_length: (n, M) normalized length lT~ [-] of the rigid tendons
            at `times` (default 1: the slack length); the fiber velocity
            then includes the tendon's lengthening rate.
        tendon_force_bounds: (min, max) normalized tendon force F_T / F_M^0
            [-] (default: none).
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
    g = []
    for i in range(n):
        arm = ca.DM(data.moment_arm[i])  # (M, K)
        force = a[:, i] * ca.DM(active[i]) + ca.DM(passive[i])
        g.append(ca.mtimes(arm.T, force) + problem.max_reserve * e[:, i] - ca.DM(data.torque[i]))
    f = ca.sumsqr(a) + problem.weight * ca.sumsqr(e)
    w = ca.vertcat(ca.vec(a), ca.vec(e))
    opts = {
        "ipopt": {"print_level": 5 if verbose else 0, "sb": "yes", "tol": 1e-10, "max_iter": 200},
        "print_time": False,
    }
    solver = ca.nlpsol("static", "ipopt", {"x": w, "f": f, "g": ca.vertcat(*g)}, opts)
    lbx = np.r_[a_lo.ravel(), np.full(k * n, problem.bounds.reserve[0])]
    ubx = np.r_[a_hi.ravel(), np.full(k * n, problem.bounds.reserve[1])]
    started = time.perf_counter()
    res = solver(x0=np.r_[np.full(m * n, 0.1), np.zeros(k * n)], lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    seconds = time.perf_counter() - started
    sol = np.asarray(res["x"]).ravel()
    act = sol[: m * n].reshape(n, m)
    res_in = sol[m * n :].reshape(n, k)
    stats = solver.stats()
    return StaticSolution(
        t,
        act,
        res_in * problem.max_reserve,
        act * active + passive,
        float(res["f"]),
        str(stats.get("return_status", "")),
        int(stats.get("iter_count", -1)),
        seconds,
        tuple(params.names),
        tuple(problem.coordinates),
    )
