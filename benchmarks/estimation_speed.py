"""Speed of EMG-informed solving and of muscle parameter estimation (issue
15 req. 6; target: each under 60 s here).

A script, not a test. Two problems of the shared data, as the examples run
them (:mod:`mrsolve.ocp.examples`):

* ``us_tracking``: the tendon stiffness, optimal fiber and tendon slack
  lengths estimated from trials 1, 2 and 4 in one NLP (formulation 3,
  :data:`~mrsolve.ocp.estimation.MESH_RATE` intervals per second), timed
  from the files (problems built) to the estimate; baseline in the same
  process: the same three trials solved one by one without estimation or
  tracking (same mesh), summed.
* ``emg_walking``: the EMG-bounded solve (MRS's EMG-constrained settings,
  formulation 4), timed from the files; baseline: the same problem without
  the EMG.

Printed: build and IPOPT seconds, iterations, the ratio to the baseline,
the estimated factors (us_tracking) and, with ``--mesh-rates``, the factors
at other mesh rates (how much the mesh moves them).

Usage::

    python benchmarks/estimation_speed.py [--only us_tracking|emg_walking]
        [--mesh-rates 34,50,100] [--codegen]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def _us_tracking(options, rates):
    import mrsolve.ocp.estimation as estimation
    from mrsolve.ocp.examples import us_tracking
    from mrsolve.ocp.problem import build_problem
    from mrsolve.ocp.solver import solve

    study = us_tracking()
    started = time.perf_counter()
    problems = [build_problem(spec) for _, spec in study.trials]
    built = time.perf_counter() - started
    est = estimation.estimate(problems, options=options)
    total = time.perf_counter() - started
    print(
        f"us_tracking estimation: {len(problems)} trials x {problems[0].n_muscles} muscles, "
        f"{estimation.MESH_RATE:g} intervals/s: {est.status}, {est.iterations} iterations; "
        f"problems {built:.2f} s, NLP build {est.build_seconds:.2f} s, IPOPT "
        f"{est.solve_seconds:.2f} s, total {total:.2f} s"
    )
    print(
        "  factors: "
        + ", ".join(f"{g.label} {f:.5f}" for g, f in zip(study.groups, est.factors, strict=True))
    )
    begun = time.perf_counter()
    iterations = []
    for (_, spec), p in zip(study.trials, problems, strict=True):
        plain = build_problem(spec.with_(fiber_lengths=None, estimate=()))
        sol = solve(plain, intervals=estimation.mesh_intervals(p), options=options)
        iterations.append(sol.iterations)
    baseline = time.perf_counter() - begun
    print(
        f"  baseline: the 3 trials solved one by one without estimation or tracking: "
        f"{baseline:.2f} s ({'+'.join(map(str, iterations))} iterations); estimation / "
        f"baseline = {total / baseline:.2f}"
    )
    for rate in rates:
        saved = estimation.MESH_RATE
        estimation.MESH_RATE = rate
        try:
            t0 = time.perf_counter()
            e = estimation.estimate(problems, options=options)
            seconds = time.perf_counter() - t0
        finally:
            estimation.MESH_RATE = saved
        change = np.abs(e.factors / est.factors - 1).max()
        print(
            f"  {rate:g} intervals/s: {e.status}, {e.iterations} iterations, {seconds:.1f} s; "
            f"factors {', '.join(f'{f:.5f}' for f in e.factors)} (largest change "
            f"{100 * change:.3f} %)"
        )


def _emg_walking(options):
    from mrsolve.ocp.examples import example
    from mrsolve.ocp.problem import build_problem
    from mrsolve.ocp.solver import solve

    ex = example("emg_walking")
    started = time.perf_counter()
    problem = build_problem(ex.spec())
    sol = solve(problem, formulation=ex.formulation, options=options)
    total = time.perf_counter() - started
    begun = time.perf_counter()
    base = solve(build_problem(ex.spec(emg=None)), formulation=ex.formulation, options=options)
    baseline = time.perf_counter() - begun
    print(
        f"emg_walking EMG-bounded solve: {problem.n_muscles} muscles, "
        f"{len(problem.emg.channels)} channels: {sol.status}, {sol.iterations} iterations; "
        f"build {sol.build_seconds:.2f} s, IPOPT {sol.solve_seconds:.2f} s, total {total:.2f} s"
    )
    print(
        f"  baseline: without the EMG {baseline:.2f} s ({base.iterations} iterations); "
        f"with / without = {total / baseline:.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", choices=("us_tracking", "emg_walking"))
    parser.add_argument("--mesh-rates", default="", help="comma-separated intervals per second")
    parser.add_argument("--codegen", action="store_true", help="compiled per-point functions")
    a = parser.parse_args()
    from mrsolve.ocp.solver import SolverOptions

    warnings.simplefilter("ignore")
    options = SolverOptions(verbose=False, codegen=a.codegen)
    rates = [float(r) for r in a.mesh_rates.split(",") if r.strip()]
    if a.only in (None, "us_tracking"):
        _us_tracking(options, rates)
    if a.only in (None, "emg_walking"):
        _emg_walking(options)


if __name__ == "__main__":
    main()
