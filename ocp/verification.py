"""Verification built in: the checks of De Groote et al. (2016), "Analysis
of results" and Table 5, run on a solution.

1. **Costate (post-optimality) check.** The costate of each muscle's
   activation at the initial time, estimated from the NLP's multipliers
   (:mod:`.costate`), is the sensitivity of the optimal cost to the
   initial activation, which is also estimated by finite differences:
   re-solving with the initial state fixed to the optimal one, and with
   each muscle's initial activation perturbed by +0.001 (+0.0005 where
   0.001 would leave the bounds, -0.001 where both would).

   As in the paper, the initial time is the start of the *reported* window
   (the gait cycle), with the solution's state there imposed: the problem is
   re-solved from the first reported mesh point to the end of the solved
   window, on the same mesh intervals. (At the solved window's own start
   the initial state is free, so the costate there is zero, the
   transversality condition, except for activations sitting on a bound; the
   check would be empty.) By the principle of optimality the re-solve with
   the unperturbed state reproduces the tail of the solution.

   The re-solves use IPOPT tolerance 1e-10 instead of 1e-6: a perturbation
   of 0.001 changes the cost by ~1e-5 (s), while at tolerance 1e-6 the
   optimal cost itself is only known to ~1e-4 (the barrier term of the
   interior point method; 1e-8 at tolerance 1e-10).

   Criterion, per muscle: ``|lambda - dJ/da| <= 0.1 max_m |dJ/da| + 5e-4``
   [s]. The forward difference has a truncation error ``J'' delta / 2``:
   for most muscles J'' is ~0.02 s (error 1e-5 s), but for weakly active
   muscles (activation ~0.01, excitation on its lower bound) J'' reaches
   0.7 s (formulation 3) to 2 s (formulation 4) on the simple model, errors
   of 3e-4 to 1e-3 s; the absolute 5e-4 s and the relative 10 % cover them,
   and 10 % is about the agreement of the paper's own Table 5 (RF 0.0026
   against 0.0030, VA 0.0069 against 0.0075, our VA in formulation 4:
   0.0064 against 0.0074). Central differences with half step 1e-4 are
   computed beside them (two more re-solves per muscle): they agree with the
   costate to 3e-7 s on the simple model, which shows that the rest is the
   curvature term. A muscle also passes when its central difference meets
   the tolerance: with the trapezoidal rule the imposed initial node carries
   the Hill equilibrium, which divides by the activation, and for a weakly
   active muscle J'' reaches ~1000 s there. A flipped or mis-scaled mapping
   fails for every muscle whose costate exceeds the tolerance.

2. **Static-dynamic limit check.** With activation and deactivation time
   constants of 5 ms and tendon stiffness kT = 1000, dynamic optimization
   should approach static optimization. The RMS difference of activations
   between static and dynamic optimization, at the dynamic solution's
   reported mesh points, must fall by at least a factor 5 from the
   original to the limit parameters (paper: 0.0223 to 0.0027).

   The static problems match the dynamic ones as closely as possible:
   same cost (activations for excitations), activation and reserve bounds,
   moment arms and torques, and, for the formulations with a tendon-force
   state (1, 3), the same bounds on the normalized tendon force (0 to 5):
   that lower bound is active in the dynamic solutions wherever the
   passive fiber force is negative (the paper's f_pas below the optimal
   fiber length) and forces a small activation there, which plain static
   optimization does not. The original problem's static counterpart has a
   rigid tendon of its slack length. With the paper's curves (c2 = 0.995)
   a tendon of kT = 1000 does not settle at its slack length but at
   ``f_t^-1(F~T)`` = 0.9952 to 0.9968 l_T^s (F~T from 0 to 1), which
   lengthens the fibers by up to ~1.8 mm (2 to 2.5 % of the
   gastrocnemius' and soleus' optimal fiber lengths; a rigid tendon of
   slack length would carry 29 F_M^0). The limit problem's static
   counterpart therefore has rigid tendons of that length, found by
   fixed-point iteration (static forces -> lengths, five iterations to
   1e-8). The figures of the slack-length and unbounded variants are
   reported too (on the simple model, formulation 3: 0.0233 -> 0.0012
   matched, 0.0233 -> 0.0048 at slack length, 0.034 -> 0.025 unbounded).
   The limit problem is solved from the hot start (static optimization,
   which it approaches).

3. **Mesh accuracy.** The RMS difference of excitations between the
   solution on N intervals and one on 2N intervals interpolated onto the
   N mesh points (the paper's "accuracy" row: 0.0019 to 0.0026 for the
   formulations that converged, 0.0044 for formulation 2). Criterion:
   RMS <= 0.005, about twice the paper's figures.

:func:`verify` runs them and returns a :class:`Report`, written as
``verification.json`` and ``verification.md``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import casadi as ca
import numpy as np
from mrsolve.models.exceptions import DataFileError
from mrsolve.muscles.curves import tendon_force_length_inverse

from .costate import initial_costate
from .formulations import Formulation
from .problem import Bounds, MuscleRedundancyProblem, ProblemData, build_problem
from .solution import Solution
from .solver import SolverOptions, _ipopt, solve, transcribe
from .static_optimization import StaticSolution, static_optimization
from .transcription import LegendreGaussRadau, Transcription, make

__all__ = [
    "Check",
    "Report",
    "CHECKS",
    "tail_problem",
    "costate_check",
    "limit_check",
    "mesh_accuracy_check",
    "verify",
    "verify_solution",
    "problem_from_summary",
]

CHECKS = ("costate", "limit", "mesh")

#: Perturbation of the initial activations [-] (paper: 0.001), and the one
#: used where 0.001 would leave the activation bounds (paper: 0.0005).
DELTA = 1e-3
DELTA_NEAR_BOUND = 5e-4
#: Half step of the central differences reported beside the forward ones
#: [-] (accepted instead of them where the cost is strongly curved).
DELTA_CENTRAL = 1e-4
#: Costate criterion |lambda - dJ/da| <= REL * max|dJ/da| + ABS [s].
COSTATE_REL_TOL = 0.1
COSTATE_ABS_TOL = 5e-4
#: IPOPT tolerance of the costate re-solves.
RESOLVE_TOLERANCE = 1e-10
#: Limit parameters [s], [-] and the required reduction of the RMS.
LIMIT_TAU = 0.005
LIMIT_KT = 1000.0
LIMIT_FACTOR = 5.0
#: Mesh accuracy: refinement factor and the largest accepted RMS [-].
MESH_FACTOR = 2
MESH_RMS_THRESHOLD = 0.005

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    pass


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def _guess_name(sol: Solution) -> str:
    return sol.guess if sol.guess in ("arbitrary", "hot") else "arbitrary"


def _quiet_options(options: SolverOptions | None) -> SolverOptions:
    return replace(options or SolverOptions(), verbose=False)


@dataclass
class Check:
    """The outcome of one check on one solution.

    Attributes:
        name: ``costate``, ``limit`` or ``mesh``.
        title: Heading.
        formulation: Formulation number of the checked solution.
        passed: Whether the criterion holds.
        criterion: The criterion and its thresholds, in words.
        columns, rows: A table of the figures.
        figures: The figures by name (JSON-ready).
        notes: Remarks (what was compared, solver outcomes).
        seconds: Wall time [s].
    """

    name: str
    title: str
    formulation: int
    passed: bool
    criterion: str
    columns: list[str]
    rows: list[list]
    figures: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "title": self.title,
            "formulation": self.formulation,
            "passed": self.passed,
            "criterion": self.criterion,
            "columns": self.columns,
            "rows": self.rows,
            "figures": self.figures,
            "notes": self.notes,
            "seconds": round(self.seconds, 3),
        }

    def to_markdown(self) -> str:
        def cell(v) -> str:
            if v is None:
                return "-"
            if isinstance(v, bool):
                return "yes" if v else "**NO**"
            if isinstance(v, float):
                return f"{v:.4g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
            return str(v)

        lines = [
            f"## {self.title} (formulation {self.formulation}): "
            f"{'PASS' if self.passed else 'FAIL'}",
            "",
            f"Criterion: {self.criterion}",
            "",
            "| " + " | ".join(self.columns) + " |",
            "|" + "---|" * len(self.columns),
        ]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        lines += ["", f"({self.seconds:.1f} s)", ""]
        return "\n".join(lines)


@dataclass
class Report:
    """All checks run on a problem.

    Attributes:
        checks: The checks, in the order run.
        setup: What was checked (problem, solver settings, solutions).
        seconds: Total wall time [s].
    """

    checks: list[Check]
    setup: dict
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def to_json(self) -> dict:
        return {
            "passed": self.passed,
            "seconds": round(self.seconds, 2),
            "setup": self.setup,
            "checks": [c.to_json() for c in self.checks],
        }

    def to_markdown(self) -> str:
        s = self.setup
        lines = [
            "# Verification",
            "",
            f"**{'PASS' if self.passed else 'FAIL'}**: "
            f"{sum(c.passed for c in self.checks)} of {len(self.checks)} checks passed "
            f"in {self.seconds:.1f} s.",
            "",
            f"Problem: {len(s.get('muscles', []))} muscles, coordinates "
            f"{', '.join(s.get('coordinates', []))}; reported window {s.get('t0')} s to "
            f"{s.get('t1')} s (solved {s.get('solved_t0'):.4f} s to {s.get('solved_t1'):.4f} s); "
            f"activation bounds {s.get('activation_bounds')}; {s.get('transcription')} "
            f"{s.get('intervals')} intervals, guess {s.get('guess')}.",
            "",
            "| formulation | IPOPT | iterations | objective |",
            "|---|---|---|---|",
        ]
        for f in s.get("solutions", []):
            lines.append(
                f"| {f['formulation']} | {f['status']} | {f['iterations']} | {f['objective']:.6g} |"
            )
        lines.append("")
        lines += [c.to_markdown() for c in self.checks]
        return "\n".join(lines)

    def write(self, out_dir: str | Path) -> list[Path]:
        """Write ``verification.json`` and ``verification.md``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        js, md = out / "verification.json", out / "verification.md"
        js.write_text(json.dumps(self.to_json(), indent=1))
        md.write_text(self.to_markdown())
        return [js, md]


# ---- the costate check -------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _TailData(ProblemData):
    """The data of a problem on a later start time, sampled from the same
    splines as the whole problem's (so the re-solve sees the same data)."""

    parent: ProblemData | None = None

    def sample(self, t: np.ndarray) -> ProblemData:
        return self.parent.sample(t)


def tail_problem(problem: MuscleRedundancyProblem, start: float) -> MuscleRedundancyProblem:
    """The problem solved from `start` [s] to the end of its solved window
    (and reported from `start`), with the same data splines."""
    frames = problem.data.times
    times = np.r_[start, frames[frames > start + 1e-9]]
    d = problem.data.sample(times)
    data = _TailData(times, d.length, d.velocity, d.moment_arm, d.torque, parent=problem.data)
    return problem.with_(data=data, t0=float(start))


class _FixedStart:
    """One NLP with its initial state fixed by bounds, solved repeatedly:
    cold (from a primal guess) or warm (from a solution, multipliers
    included)."""

    def __init__(
        self,
        problem: MuscleRedundancyProblem,
        form: Formulation,
        transcription: Transcription,
        options: SolverOptions,
    ):
        # The initial state is imposed: no initial slopes to hold.
        self.t = transcribe(problem, form, transcription, free_start=False)
        base = SolverOptions(
            tolerance=RESOLVE_TOLERANCE,
            max_iterations=options.max_iterations,
            linear_solver=options.linear_solver,
            verbose=False,
            expand=options.expand,
            scale_objective=options.scale_objective,
            extra=dict(options.extra),
        )
        warm = replace(
            base,
            extra={
                **base.extra,
                # From the unperturbed optimum, barrier parameter at the
                # final one: 6-9 iterations instead of 27 from 1e-6.
                "warm_start_init_point": "yes",
                "mu_init": RESOLVE_TOLERANCE,
                "warm_start_bound_push": 1e-12,
                "warm_start_slack_bound_push": 1e-12,
                "warm_start_mult_bound_push": 1e-12,
            },
        )
        self.cold_solver = ca.nlpsol("verify_cold", "ipopt", self.t.nlp, _ipopt(base, self.t))
        self.warm_solver = ca.nlpsol("verify_warm", "ipopt", self.t.nlp, _ipopt(warm, self.t))
        nx = self.t.x_shape[0]
        self.x_lo, self.x_hi = self.t.lbx[:nx], self.t.ubx[:nx]

    def solve(self, x0: np.ndarray, start: np.ndarray | Solution) -> Solution:
        nx = self.t.x_shape[0]
        lbx, ubx = self.t.lbx.copy(), self.t.ubx.copy()
        lbx[:nx] = ubx[:nx] = x0
        if isinstance(start, Solution):
            solver = self.warm_solver
            kw = {"x0": start.w, "lam_x0": start.lam_x, "lam_g0": start.lam_g}
        else:
            solver, kw = self.cold_solver, {"x0": start}
        started = time.perf_counter()
        res = solver(lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0, **kw)
        seconds = time.perf_counter() - started
        sol = Solution.from_nlp(self.t, res, solver.stats(), 0.0, seconds, "warm start")
        if isinstance(start, Solution) and not sol.converged:
            return self.solve(x0, start.w)
        return sol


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
    progress: Progress = _quiet,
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
    fixed = _FixedStart(tail, form, tail_tr, _quiet_options(options))
    x, u = t.split(solution.w)
    si = int(mesh[k])
    nc_tail = fixed.t.u_shape[1]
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
        from .costate import defect_multipliers

        c, _ = tr._matrices()
        h = (p.solve_t1 - p.solve_t0) / tr.intervals
        free_lam = sign * (c[0, 1:] @ defect_multipliers(solution)[:, k, :m_mus]) / h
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
    good = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    converged = np.array([st in good for st in statuses])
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
    bad = [st for st in statuses if st not in good]
    if bad:
        notes.append(f"{len(bad)} perturbed re-solves did not converge: {', '.join(set(bad))}.")
    passed = bool(ok_all and each.all())
    return Check(
        name="costate",
        title="Post-optimality: costate of activation at t0 against finite differences",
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


# ---- the static-dynamic limit check ---------------------------------------------------


def _force_bounds(problem: MuscleRedundancyProblem, form: Formulation):
    return problem.bounds.tendon_force if form.contraction_state == "tendon_force" else None


def _matched_static(
    problem: MuscleRedundancyProblem,
    times: np.ndarray,
    force_bounds,
    *,
    iterations: int = 20,
    tol: float = 1e-8,
) -> tuple[StaticSolution, int, np.ndarray]:
    """Static optimization with rigid tendons of the length the problem's
    tendon curve gives at the static tendon force (fixed point from the
    slack length). Returns (solution, iterations, lT~ (n, M))."""
    c = problem.muscles.curves
    length = np.ones((times.size, problem.n_muscles))
    so = None
    for it in range(1, iterations + 1):
        so = static_optimization(
            problem,
            times,
            activation_bounds=problem.bounds.activation,
            tendon_length=length,
            tendon_force_bounds=force_bounds,
        )
        force = so.tendon_forces / problem.muscles.F_M0
        new = np.asarray(tendon_force_length_inverse(np.maximum(force, -0.9 * c.c3), c))
        change = float(np.abs(new - length).max())
        length = new
        if change < tol:
            return so, it, length
    return so, iterations, length


def limit_check(
    solution: Solution,
    *,
    tau: float = LIMIT_TAU,
    kT: float = LIMIT_KT,
    factor: float = LIMIT_FACTOR,
    options: SolverOptions | None = None,
    progress: Progress = _quiet,
) -> Check:
    """Static-dynamic limit check: the RMS difference of activations between
    static and dynamic optimization must fall at least `factor`-fold when
    both time constants become `tau` [s] and the tendon stiffness `kT` [-]."""
    started = time.perf_counter()
    t = solution.transcribed
    p, form, tr = solution.problem, t.form, t.transcription
    bounds = _force_bounds(p, form)
    times = solution.times
    act_b = p.bounds.activation
    progress(f"limit check, formulation {form.number}: static optimization, original parameters")
    so_orig = static_optimization(p, times, activation_bounds=act_b, tendon_force_bounds=bounds)
    plain_orig = static_optimization(p, times, activation_bounds=act_b)
    limit_p = p.with_(muscles=p.muscles.with_(tau_a=tau, tau_d=tau, kT=kT))
    progress(
        f"limit check, formulation {form.number}: dynamic optimization with tau_a = tau_d = "
        f"{tau:g} s, kT = {kT:g}"
    )
    # The hot start (static optimization) is what the limit approaches; from
    # the arbitrary guess formulation 4's stiff tendons start at forces of
    # ~e^50 F_M0 and IPOPT's restoration fails.
    lim = solve(
        limit_p,
        formulation_number=form.number,
        transcription=tr,
        guess="hot",
        options=_quiet_options(options),
    )
    progress(f"limit check, formulation {form.number}: static optimization, limit parameters")
    so_lim, fixed_iterations, length = _matched_static(limit_p, lim.times, bounds)
    so_slack = static_optimization(
        limit_p, lim.times, activation_bounds=act_b, tendon_force_bounds=bounds
    )
    plain_lim = static_optimization(limit_p, lim.times, activation_bounds=act_b)
    rms_orig = _rms(so_orig.activations, solution.activations)
    rms_lim = _rms(so_lim.activations, lim.activations)
    ratio = rms_orig / rms_lim if rms_lim > 0 else float("inf")
    statics = (so_orig, so_lim, so_slack, plain_orig, plain_lim)
    converged = lim.converged and all(s.converged for s in statics)
    passed = bool(converged and ratio >= factor)
    bound_txt = (
        f"normalized tendon force in [{bounds[0]:g}, {bounds[1]:g}]"
        if bounds
        else "no tendon force bounds (fiber-length state)"
    )
    rows = [
        [
            "matched (used): original rigid at l_Ts; limit rigid at f_t^-1(F~T)",
            rms_orig,
            rms_lim,
            ratio,
        ],
        [
            "rigid at l_Ts, same force bounds",
            rms_orig,
            _rms(so_slack.activations, lim.activations),
            rms_orig / max(_rms(so_slack.activations, lim.activations), 1e-300),
        ],
        [
            "plain static optimization (rigid at l_Ts, no force bounds)",
            _rms(plain_orig.activations, solution.activations),
            _rms(plain_lim.activations, lim.activations),
            _rms(plain_orig.activations, solution.activations)
            / max(_rms(plain_lim.activations, lim.activations), 1e-300),
        ],
    ]
    per_muscle = {
        name: [
            _rms(so_orig.activations[:, i], solution.activations[:, i]),
            _rms(so_lim.activations[:, i], lim.activations[:, i]),
        ]
        for i, name in enumerate(p.muscles.names)
    }
    notes = [
        f"Compared at the dynamic solution's {times.size} reported mesh points; static problems "
        f"with the dynamic problem's activation bounds {list(act_b)}, reserves and {bound_txt}.",
        f"Limit dynamic solve (hot start): {lim.status}, {lim.iterations} iterations, objective "
        f"{lim.objective:.6g}.",
        f"Limit tendon lengths f_t^-1(F~T): {length.min():.5f} to {length.max():.5f} l_T^s "
        f"({fixed_iterations} fixed-point iterations).",
        "Paper (formulation 3, 0 <= a <= 1, 100 intervals): 0.0223 falling to 0.0027.",
    ]
    return Check(
        name="limit",
        title="Static-dynamic limit: RMS of activations, static against dynamic optimization",
        formulation=form.number,
        passed=passed,
        criterion=(
            f"RMS(original) / RMS(limit: tau_a = tau_d = {tau:g} s, kT = {kT:g}) >= {factor:g} "
            "(matched static problems), all solves converged"
        ),
        columns=["static problem", "RMS original", "RMS limit", "ratio"],
        rows=rows,
        figures={
            "rms_original": rms_orig,
            "rms_limit": rms_lim,
            "ratio": ratio,
            "rms_limit_slack_length": rows[1][2],
            "rms_plain_original": rows[2][1],
            "rms_plain_limit": rows[2][2],
            "per_muscle_rms_original_limit": per_muscle,
            "limit_objective": lim.objective,
            "limit_status": lim.status,
            "limit_tendon_length_range": [float(length.min()), float(length.max())],
            "tau": tau,
            "kT": kT,
        },
        notes=notes,
        seconds=time.perf_counter() - started,
    )


# ---- mesh accuracy ------------------------------------------------------------------


def mesh_accuracy_check(
    solution: Solution,
    *,
    factor: int = MESH_FACTOR,
    threshold: float = MESH_RMS_THRESHOLD,
    options: SolverOptions | None = None,
    progress: Progress = _quiet,
) -> Check:
    """RMS difference of excitations between N and `factor` N intervals
    (the finer solution interpolated onto the N mesh points)."""
    started = time.perf_counter()
    t = solution.transcribed
    p, form, tr = solution.problem, t.form, t.transcription
    n_fine = tr.intervals * factor
    progress(f"mesh accuracy, formulation {form.number}: solving on {n_fine} intervals")
    fine = solve(
        p,
        formulation_number=form.number,
        transcription=make(tr.name, n_fine, getattr(tr, "degree", 3)),
        guess=_guess_name(solution),
        options=_quiet_options(options),
    )
    times = solution.times
    interp = np.column_stack(
        [np.interp(times, fine.times, fine.excitations[:, i]) for i in range(p.n_muscles)]
    )
    rms = _rms(interp, solution.excitations)
    per = [_rms(interp[:, i], solution.excitations[:, i]) for i in range(p.n_muscles)]
    passed = bool(fine.converged and rms <= threshold)
    rows = [["all muscles", rms]] + [[n, v] for n, v in zip(p.muscles.names, per, strict=True)]
    return Check(
        name="mesh",
        title=f"Mesh accuracy: RMS of excitations, {tr.intervals} against {n_fine} intervals",
        formulation=form.number,
        passed=passed,
        criterion=f"RMS <= {threshold:g} (paper: 0.0019 to 0.0026), both solves converged",
        columns=["muscle", "RMS excitation difference"],
        rows=rows,
        figures={
            "rms": rms,
            "per_muscle": dict(zip(p.muscles.names, per, strict=True)),
            "intervals": tr.intervals,
            "fine_intervals": n_fine,
            "fine_status": fine.status,
            "fine_objective": fine.objective,
            "objective": solution.objective,
        },
        notes=[
            f"{n_fine}-interval solve: {fine.status}, {fine.iterations} iterations, objective "
            f"{fine.objective:.6g} ({tr.intervals} intervals: {solution.objective:.6g}).",
            f"Compared at the {times.size} reported mesh points of the {tr.intervals}-interval "
            "solution.",
        ],
        seconds=time.perf_counter() - started,
    )


# ---- running them ---------------------------------------------------------------------


def verify_solution(
    solution: Solution,
    checks: Sequence[str] = CHECKS,
    *,
    central: bool = True,
    options: SolverOptions | None = None,
    progress: Progress = _quiet,
) -> list[Check]:
    """Run `checks` (names from CHECKS) on one solution (`central`: see
    :func:`costate_check`)."""
    unknown = set(checks) - set(CHECKS)
    if unknown:
        raise ValueError(f"unknown checks {sorted(unknown)}; choose from {', '.join(CHECKS)}")
    out = []
    run = {
        "costate": costate_check,
        "limit": limit_check,
        "mesh": mesh_accuracy_check,
    }
    for name in CHECKS:
        if name in checks:
            extra = {"central": central} if name == "costate" else {}
            c = run[name](solution, options=options, progress=progress, **extra)
            progress(f"{c.title} (formulation {c.formulation}): {'pass' if c.passed else 'FAIL'}")
            out.append(c)
    return out


def verify(
    problem: MuscleRedundancyProblem,
    *,
    formulations: Sequence[int] = (3,),
    transcription: str = "lgr",
    intervals: int = 100,
    degree: int = 3,
    guess: str = "arbitrary",
    checks: Sequence[str] = CHECKS,
    central: bool = True,
    options: SolverOptions | None = None,
    solutions: dict[int, Solution] | None = None,
    progress: Progress = _quiet,
) -> Report:
    """Solve `problem` with each formulation (unless given in `solutions`)
    and run the checks on each solution."""
    started = time.perf_counter()
    solutions = dict(solutions or {})
    all_checks: list[Check] = []
    solved = []
    for number in formulations:
        sol = solutions.get(number)
        if sol is None:
            progress(
                f"solving formulation {number}, {transcription} {intervals} intervals, "
                f"guess {guess}"
            )
            sol = solve(
                problem,
                formulation_number=number,
                transcription=transcription,
                intervals=intervals,
                degree=degree,
                guess=guess,
                options=_quiet_options(options),
            )
        solved.append(
            {
                "formulation": number,
                "status": sol.status,
                "iterations": sol.iterations,
                "objective": sol.objective,
                "solve_seconds": round(sol.solve_seconds, 3),
            }
        )
        if not sol.converged:
            all_checks.append(
                Check(
                    "solve",
                    "Solution",
                    number,
                    False,
                    "the solve converges",
                    ["IPOPT status"],
                    [[sol.status]],
                )
            )
            continue
        all_checks += verify_solution(
            sol, checks, central=central, options=options, progress=progress
        )
    setup = {
        "muscles": list(problem.muscles.names),
        "coordinates": list(problem.coordinates),
        "t0": problem.t0,
        "t1": problem.t1,
        "solved_t0": problem.solve_t0,
        "solved_t1": problem.solve_t1,
        "activation_bounds": list(problem.bounds.activation),
        "transcription": transcription,
        "degree": degree if transcription == "lgr" else None,
        "intervals": intervals,
        "guess": guess,
        "checks": [c for c in CHECKS if c in checks],
        "solutions": solved,
        "source": problem.source,
    }
    return Report(all_checks, setup, time.perf_counter() - started)


# ---- problems from a solve's summary ----------------------------------------------------


def problem_from_summary(
    summary: dict, *, where: str = "summary.json", ignore_unsupported: bool = False
) -> MuscleRedundancyProblem:
    """Rebuild the problem of a ``solve`` from its ``summary.json``
    contents (`where` names the file in errors)."""
    from mrsolve.kinematics.pipeline import load_motion

    try:
        src = summary["source"]
        model, motion_file = src["model"], src["motion"]
        coordinates = tuple(summary["coordinates"])
        t0, t1 = float(summary["t0"]), float(summary["t1"])
    except (KeyError, TypeError) as e:
        raise DataFileError(
            where, f"no {e} entry; give the output folder of `mrsolve solve` or `mrsolve run`"
        ) from None
    if not model or not motion_file:
        raise DataFileError(where, "source names no model or motion file")
    constants = summary.get("constants", {})
    keys = ("weight", "max_reserve", "tendon_force_scale", "tau_a", "tau_d", "kT")
    extra = {k: constants[k] for k in keys if k in constants}
    motion = load_motion(model, motion_file, ignore_unsupported=ignore_unsupported)
    problem = build_problem(
        motion,
        coordinates,
        t0,
        t1,
        loads=src.get("loads") or None,
        id_file=src.get("id") or None,
        muscles=tuple(summary["muscles"]) if summary.get("muscles") else None,
        cutoff_hz=src.get("cutoff_hz"),
        curves=src.get("curves", "paper"),
        bounds=Bounds(activation=tuple(summary.get("activation_bounds", (0.01, 1.0)))),
        **extra,
    )
    for key, value in (("solved_t0", problem.solve_t0), ("solved_t1", problem.solve_t1)):
        if key in summary and abs(float(summary[key]) - value) > 1e-6:
            raise DataFileError(
                where, f"{key} is {summary[key]} s but the rebuilt problem's is {value:.8g} s"
            )
    return problem
