"""mrsolve on one muscle redundancy problem in a fresh process, for
``benchmarks/vs_moco.py`` and ``benchmarks/scaling.py``.

    python benchmarks/mrsolve_worker.py SPEC.json

SPEC (JSON) keys: ``model``, ``ik``, ``loads`` (files), ``coordinates``,
``muscles`` (optional; default: every muscle spanning a coordinate), ``t0``,
``t1`` [s], ``exact_window`` (solve exactly [t0, t1] instead of the default
window extended by 5 frames at each end), ``intervals``, ``transcription``,
``degree``, ``formulation``, ``tau_a``, ``tau_d`` [s], ``fiber_damping``,
``passive_strain``,
``tendon_strain`` (OpenSim curve constants e0 and the strain giving kT),
``bounds`` (Bounds fields), ``tolerance`` (IPOPT tol, and constr_viol_tol,
dual_inf_tol and compl_inf_tol as MocoCasADiSolver sets them when
``strict``), ``ipopt`` (more IPOPT options), ``solver`` (more SolverOptions
fields), ``guess``, ``dry_run`` (build the problem, do not solve: for a memory
baseline), and ``out``, the folder for the results:

- ``result.json``: status, iterations, objective, times [s] (``wall_total``
  from reading the files to the solution; ``wall_problem`` the geometry,
  inverse dynamics and problem; ``wall_build`` the NLP and solver;
  ``wall_solve`` IPOPT), peak resident memory of this process
  (``max_rss_mb``, from ``getrusage``), the muscles and their parameters,
  the largest reserve [N m];
- ``states.sto``: activations (``<muscle>/activation``) and normalized
  tendon forces (``<muscle>/normalized_tendon_force``) on the solver's
  state grid, every collocation point included.
"""

from __future__ import annotations

import json
import resource
import sys
import time
from pathlib import Path

import numpy as np


def _max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu() -> float:
    """CPU time of this process so far (user + system) [s]."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def exact_window(problem, t0: float, t1: float):
    """The problem solved over exactly [t0, t1] [s] (as MocoInverse solves
    its time range): the data splines sampled at t0, the frames inside and t1."""
    d = problem.data
    inner = d.times[(d.times > t0 + 1e-6) & (d.times < t1 - 1e-6)]
    return problem.with_(data=d.sample(np.concatenate([[t0], inner, [t1]])))


def build(spec: dict):
    """(motion, problem) from the SPEC."""
    from mrsolve.kinematics.pipeline import load_motion
    from mrsolve.muscles import OPENSIM, PAPER, tendon_stiffness_from_strain
    from mrsolve.ocp.problem import Bounds, ProblemSpec, build_problem

    curves = OPENSIM if spec.get("curves", "opensim") == "opensim" else PAPER
    changes = {}
    if spec.get("passive_strain") is not None:
        changes["e0"] = float(spec["passive_strain"])
    if spec.get("tendon_strain") is not None:
        changes["kT"] = tendon_stiffness_from_strain(float(spec["tendon_strain"]))
    if changes:
        curves = curves.with_(**changes)
    bounds = Bounds(**{k: tuple(v) for k, v in spec.get("bounds", {}).items()})
    options = {k: spec[k] for k in ("tau_a", "tau_d", "fiber_damping") if spec.get(k) is not None}
    motion = load_motion(spec["model"], spec["ik"])
    muscles = tuple(spec["muscles"]) if spec.get("muscles") else None
    problem_spec = ProblemSpec(
        model=spec["model"],
        motion=spec["ik"],
        coordinates=tuple(spec["coordinates"]),
        t0=float(spec["t0"]),
        t1=float(spec["t1"]),
        loads=spec.get("loads"),
        muscles=muscles,
        bounds=bounds,
        **options,
    )
    problem = build_problem(problem_spec, motion)
    problem = problem.with_(muscles=problem.muscles.with_(curves=curves))
    if spec.get("exact_window"):
        problem = exact_window(problem, float(spec["t0"]), float(spec["t1"]))
    return motion, problem


def run(spec: dict) -> dict:
    from mrsolve.kinematics.storage import write_sto
    from mrsolve.ocp.solver import SolverOptions, solve

    out = Path(spec["out"])
    out.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    _, problem = build(spec)
    wall1 = time.perf_counter()
    if spec.get("dry_run"):
        result = {"wall_problem": wall1 - wall0, "max_rss_mb": _max_rss_mb()}
        (out / "result.json").write_text(json.dumps(result, indent=1))
        return {
            **result,
            "status": "dry run",
            "iterations": 0,
            "objective": 0.0,
            "wall_total": wall1 - wall0,
        }
    tol = float(spec.get("tolerance", 1e-6))
    extra = dict(spec.get("ipopt", {}))
    if spec.get("strict", True):
        for key in ("constr_viol_tol", "dual_inf_tol", "compl_inf_tol"):
            extra.setdefault(key, tol)
    options = SolverOptions(
        tolerance=tol, verbose=bool(spec.get("verbose")), extra=extra, **spec.get("solver", {})
    )
    sol = solve(
        problem,
        formulation=int(spec.get("formulation", 3)),
        transcription=spec.get("transcription", "lgr"),
        intervals=int(spec.get("intervals", 100)),
        degree=int(spec.get("degree", 3)),
        guess=spec.get("guess", "arbitrary"),
        options=options,
    )
    wall2 = time.perf_counter()
    states = np.vstack(
        [sol.layout.state(sol.w, "activation"), sol.layout.state(sol.w, "tendon_force")]
    )
    names = problem.muscles.names
    labels = [f"{n}/activation" for n in names] + [f"{n}/normalized_tendon_force" for n in names]
    write_sto(out / "states.sto", (sol.transcribed.state_times, labels, states.T))
    params = problem.muscles
    result = {
        "success": sol.converged,
        "status": sol.status,
        "iterations": sol.iterations,
        # Solved in independent blocks: every block's iterations together.
        "iterations_total": sum(b.iterations for b in sol.blocks) or sol.iterations,
        "blocks": [
            {"muscles": len(b.muscles), "iterations": b.iterations, "status": b.status}
            for b in sol.blocks
        ],
        "objective": sol.objective,
        "wall_total": wall2 - wall0,
        "wall_problem": wall1 - wall0,
        "wall_build": sol.build_seconds,
        "wall_solve": sol.solve_seconds,
        "cpu_total": _cpu(),
        "max_rss_mb": _max_rss_mb(),
        "n_variables": int(sol.w.size),
        "solved_t0": problem.solve_t0,
        "solved_t1": problem.solve_t1,
        "max_abs_reserve": float(np.abs(sol.layout.control(sol.w, "reserve")).max())
        * problem.max_reserve,
        "coordinates": list(problem.coordinates),
        "muscles": {
            n: {
                "F_M0": float(params.F_M0[i]),
                "l_M0": float(params.l_M0[i]),
                "l_Ts": float(params.l_Ts[i]),
                "alpha0": float(params.alpha0[i]),
                "v_max": float(params.v_Mmax[i] / params.l_M0[i]),
                "tau_a": float(params.tau_a[i]),
                "tau_d": float(params.tau_d[i]),
                "smoothing": float(params.b[i]),
                "fiber_damping": float(params.fiber_damping[i]),
            }
            for i, n in enumerate(names)
        },
    }
    (out / "result.json").write_text(json.dumps(result, indent=1))
    return result


def main() -> None:
    spec = json.loads(Path(sys.argv[1]).read_text())
    result = run(spec)
    print(
        f"mrsolve: {result['status']} iterations {result['iterations']} "
        f"objective {result['objective']:.6g} wall {result['wall_total']:.2f} s",
        flush=True,
    )


if __name__ == "__main__":
    main()
