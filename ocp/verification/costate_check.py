"""The costate (post-optimality) check of De Groote et al. (2016), Table 5:
the activation costate at the start of the reported window, from the NLP
multipliers (:mod:`mrsolve.ocp.costate`), against finite differences of the
optimal cost from re-solves with the initial state imposed (see
:mod:`mrsolve.ocp.verification` for the choices made)."""

from __future__ import annotations

import time

import numpy as np

from ..costate import defect_multipliers, initial_costate
from ..formulations import Formulation
from ..nlp import transcribe
from ..problem import MuscleRedundancyProblem
from ..solution import SUCCESS, Solution
from ..solver import Solver, SolverOptions
from ..transcription import LegendreGaussRadau, Transcription, make
from .report import Check, Progress, quiet

__all__ = ["costate_check", "tail_problem"]

#: Perturbation of the initial activations [-] (paper: 0.001), and the one
#: used where 0.001 would leave the activation bounds (paper: 0.0005).
DELTA = 1e-3
DELTA_NEAR_BOUND = 5e-4
#: Half step of the central differences reported beside the forward ones
#: [-] (accepted instead of them where the cost is strongly curved).
DELTA_CENTRAL = 1e-4
#: Heading of the check.
TITLE = "Post-optimality: costate of activation at t0 against finite differences"
#: Costate criterion |lambda - dJ/da| <= REL * max|dJ/da| + ABS [s].
COSTATE_REL_TOL = 0.1
COSTATE_ABS_TOL = 5e-4
#: IPOPT tolerance of the costate re-solves.
RESOLVE_TOLERANCE = 1e-10


def tail_problem(problem: MuscleRedundancyProblem, start: float) -> MuscleRedundancyProblem:
    """The problem solved from `start` [s] to the end of its solved window
    (and reported from `start`), with the same data (so the re-solve samples
    the same splines)."""
    return problem.with_(solved=(float(start), problem.solve_t1), t0=float(start))


class _FixedStart:
    """One NLP with its initial state fixed by bounds, solved repeatedly with
    the production solver: cold (from a primal guess) or warm (from a
    solution, multipliers included)."""

    def __init__(
        self,
        problem: MuscleRedundancyProblem,
        form: Formulation,
        transcription: Transcription,
        options: SolverOptions | None,
    ):
        # The initial state is imposed: no initial slopes to hold.
        self.t = transcribe(problem, form, transcription, free_start=False)
        base = (options or SolverOptions()).with_(tolerance=RESOLVE_TOLERANCE, verbose=False)
        self.cold = Solver(self.t, base, name="verify_cold")
        # From the unperturbed optimum, with the barrier parameter at its
        # final value, a perturbed re-solve takes a few iterations.
        self.warm = Solver(self.t, base.with_(warm_start=True), name="verify_warm")
        rows = self.t.layout.states_slice.start + np.arange(self.t.layout.nx)
        self.initial = rows
        self.x_lo, self.x_hi = self.t.lbx[rows], self.t.ubx[rows]

    def solve(self, x0: np.ndarray, start: np.ndarray | Solution) -> Solution:
        lbx, ubx = self.t.lbx.copy(), self.t.ubx.copy()
        lbx[self.initial] = ubx[self.initial] = x0
        if isinstance(start, Solution):
            sol = self.warm.run(start.w, lbx=lbx, ubx=ubx, multipliers=start)
            if not sol.converged:
                return self.solve(x0, start.w)
            return sol
        return self.cold.run(start, lbx=lbx, ubx=ubx)


def _perturbation(a: float, hi: float, delta: float) -> float:
    if a + delta <= hi:
        return delta
    if a + DELTA_NEAR_BOUND <= hi:
        return DELTA_NEAR_BOUND
    return -delta


def costate_check(
    solution: Solution,
    *,
    delta: float = DELTA,
    rel_tol: float = COSTATE_REL_TOL,
    abs_tol: float = COSTATE_ABS_TOL,
    sign: float = 1.0,
    central: bool = True,
    options: SolverOptions | None = None,
    progress: Progress = quiet,
) -> Check:
    """Post-optimality check (Table 5): the activation costate at the start
    of the reported window against finite differences of the optimal cost.

    Args:
        solution: A converged solution.
        delta: Perturbation of each initial activation [-].
        rel_tol, abs_tol: Criterion ``|lambda - dJ/da| <= rel_tol *
            max|dJ/da| + abs_tol`` [s].
        sign: Multiplies the costate mapping (-1: deliberately wrong).
        central: Also report central differences with half step
            DELTA_CENTRAL (two more re-solves per muscle): free of the
            forward difference's curvature error, they show how much of
            the difference is that error.
        options: Solver settings (linear solver, iteration cap); the
            tolerance is RESOLVE_TOLERANCE.
        progress: Called with one line per step.
    """
    started = time.perf_counter()
    t = solution.transcribed
    tr, p, form = t.transcription, solution.problem, t.form
    m_mus = p.n_muscles
    mesh = tr.mesh_state_index()
    mesh_times = t.state_times[mesh]
    after = np.flatnonzero(mesh_times >= p.t0 - 1e-9)
    k = int(after[0]) if after.size else 0
    k = min(k, tr.intervals - 1)
    start = float(mesh_times[k])
    tail = tail_problem(p, start) if k > 0 else p
    tail_tr = make(tr.name, tr.intervals - k, getattr(tr, "degree", 3))
    progress(
        f"costate check, formulation {form.number}: initial state imposed at {start:.4f} s "
        f"({tr.intervals - k} intervals), re-solving {m_mus + 1} times"
    )
    fixed = _FixedStart(tail, form, tail_tr, options)
    x, u = t.split(solution.w)
    si = int(mesh[k])
    nc_tail = fixed.t.layout.control_points
    guess = fixed.t.join(x[:, si:], u[:, u.shape[1] - nc_tail :])
    x0 = np.clip(x[:, si], fixed.x_lo, fixed.x_hi)
    base = fixed.solve(x0, guess)
    lam = initial_costate(base, sign=sign)[:m_mus]
    notes = [
        f"Initial time t0 = {start:.6g} s: the first reported mesh point; the state there is "
        f"imposed and the problem re-solved to {p.solve_t1:.6g} s on the same mesh "
        f"(IPOPT tolerance {RESOLVE_TOLERANCE:g}).",
        f"Unperturbed re-solve: {base.status}, {base.iterations} iterations, "
        f"objective {base.objective:.10g}.",
    ]
    free_lam = None
    if k > 0 and isinstance(tr, LegendreGaussRadau):
        # The same quantity from the free solution's multipliers: the start
        # of interval k plays the role of the initial point.

        c, _ = tr._matrices()
        free_lam = sign * (c[0, 1:] @ defect_multipliers(solution)[:, k, :m_mus]) / t.step
    free_start = initial_costate(solution)[:m_mus]
    notes.append(
        "With its initial state free the solution has lambda_a(solved t0) = "
        f"{np.abs(free_start).max():.2e} s at most (transversality: zero but for "
        "activations on a bound)."
    )
    ok_all = base.converged
    if not base.converged:
        notes.append(f"The unperturbed re-solve did not converge ({base.status}).")
    fd = np.full(m_mus, np.nan)
    cd = np.full(m_mus, np.nan)
    deltas = np.zeros(m_mus)
    statuses = []
    for i, name in enumerate(p.muscles.names):
        deltas[i] = _perturbation(x0[i], fixed.x_hi[i], delta)
        xp = x0.copy()
        xp[i] += deltas[i]
        pert = fixed.solve(xp, base)
        statuses.append(pert.status)
        fd[i] = (pert.objective - base.objective) / deltas[i]
        ok_all &= pert.converged
        dc = DELTA_CENTRAL
        if central and fixed.x_lo[i] <= x0[i] - dc and x0[i] + dc <= fixed.x_hi[i]:
            ends = []
            for step in (dc, -dc):
                xc = x0.copy()
                xc[i] += step
                one = fixed.solve(xc, base)
                ends.append(one.objective if one.converged else np.nan)
            cd[i] = (ends[0] - ends[1]) / (2 * dc)
        progress(
            f"  {name}: a(t0) = {x0[i]:.4f}, delta {deltas[i]:g}: costate {lam[i]:+.5f} s, "
            f"dJ/da {fd[i]:+.5f} s"
            + ("" if np.isnan(cd[i]) else f", central {cd[i]:+.5f} s")
            + f" ({pert.iterations} iterations)"
        )
    allowed = rel_tol * float(np.nanmax(np.abs(fd))) + abs_tol
    if central and not np.isnan(cd).all():
        notes.append(
            f"Central differences (+-{DELTA_CENTRAL:g}, diagnostic): max |lambda - central| = "
            f"{np.nanmax(np.abs(lam - cd)):.2e} s; the forward differences' excess is their "
            "curvature term J'' delta / 2."
        )
    diff = np.abs(lam - fd)
    converged = np.array([st in SUCCESS for st in statuses])
    forward_ok = (diff <= allowed) & converged
    central_ok = ~np.isnan(cd) & (np.abs(lam - np.where(np.isnan(cd), np.inf, cd)) <= allowed)
    each = forward_ok | (central_ok & converged)
    by = [
        "forward" if f else "central" if c else False for f, c in zip(forward_ok, each, strict=True)
    ]
    rows = []
    for i, name in enumerate(p.muscles.names):
        rows.append(
            [
                name,
                float(x0[i]),
                float(deltas[i]),
                float(lam[i]),
                float(fd[i]),
                float(diff[i]),
                None if np.isnan(cd[i]) else float(cd[i]),
                by[i],
            ]
        )
    if "central" in by:
        notes.append(
            "Muscles marked 'central' agree with the central difference only: the cost is "
            "strongly curved in their initial activation (weakly active muscles; with the "
            "trapezoidal rule the imposed initial node also carries the Hill equilibrium, "
            "which divides by the activation), so the forward difference's J'' delta / 2 "
            "exceeds the tolerance."
        )
    bad = [st for st in statuses if st not in SUCCESS]
    if bad:
        notes.append(f"{len(bad)} perturbed re-solves did not converge: {', '.join(set(bad))}.")
    passed = bool(ok_all and each.all())
    return Check(
        name="costate",
        title=TITLE,
        formulation=form.number,
        passed=passed,
        criterion=(
            f"|lambda_a(t0) - dJ/da| <= {rel_tol:g} max|dJ/da| + {abs_tol:g} s = {allowed:.3g} s "
            "for every muscle, with the forward difference (the paper's) or, where the cost is "
            f"strongly curved, the central one (+-{DELTA_CENTRAL:g}); all re-solves converged"
        ),
        columns=[
            "muscle",
            "a(t0)",
            "delta a",
            "lambda_a(t0) [s]",
            "dJ/da [s]",
            "abs. difference [s]",
            f"central, +-{DELTA_CENTRAL:g} [s]",
            "agrees (by)",
        ],
        rows=rows,
        figures={
            "t0": start,
            "muscles": list(p.muscles.names),
            "activation": x0[:m_mus].tolist(),
            "delta": deltas.tolist(),
            "costate": lam.tolist(),
            "finite_difference": fd.tolist(),
            "central_difference": [None if np.isnan(v) else float(v) for v in cd],
            "passed_by": by,
            "costate_from_free_solution": None if free_lam is None else free_lam.tolist(),
            "free_initial_costate": free_start.tolist(),
            "allowed": allowed,
            "fixed_objective": base.objective,
            "fixed_status": base.status,
            "perturbed_status": statuses,
            "sign": sign,
        },
        notes=notes,
        seconds=time.perf_counter() - started,
    )
