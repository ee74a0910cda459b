"""Start-up overhead of a solve (issue 16 req. 6): `mrsolve run --example
gait10dof18musc` end to end, and where its time goes.

A script, not a test. End to end: the command in a fresh process
(``--repeats`` runs, median wall time), as a user runs it, with mrsolve's
cache filled (the trial's geometry and the compiled NLP functions, which
the first run of a trial and of a problem shape makes); and once with an
empty cache (``MRSOLVE_CACHE`` a new folder: geometry computed, functions
compiled). Where ``PYTHONDONTWRITEBYTECODE`` is set (as on the machine of
benchmarks/startup.md), Python compiles mrsolve's modules from source at
every start; the end to end time is then also measured with Python's
default, byte code cached (in a temporary ``PYTHONPYCACHEPREFIX``, nothing
written beside the sources), as a user's installation runs. Breakdown, in
one fresh process per run (``python -c``), timed with ``perf_counter``:

- interpreter: ``python -c pass``;
- imports: the modules the command loads (``mrsolve.viz.cli`` and what the
  solve path imports: CasADi, Pinocchio, SciPy's interpolation);
- problem: reading the model, motion and loads, geometry and inverse
  dynamics (``build_problem``);
- NLP: transcription, derivative assembly, IPOPT set-up;
- IPOPT: the iterations;
- output: the result folder.

Printed: each part [s], the end-to-end median and its ratio to IPOPT's
time (the part no overhead cut removes).

Usage::

    python benchmarks/startup.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

PROBE = r"""
import json, sys, time, warnings
t0 = time.perf_counter()
import mrsolve.viz.cli  # noqa: F401
from mrsolve.ocp.examples import example
from mrsolve.ocp.output import write_solution
from mrsolve.ocp.problem import build_problem
from mrsolve.ocp.solver import Solver, SolverOptions
from mrsolve.ocp.feasibility import prepare
from mrsolve.ocp.formulations import formulation
from mrsolve.ocp.guess import initial_guess
from mrsolve.ocp.nlp import transcribe
from mrsolve.ocp.transcription import make
t1 = time.perf_counter()
warnings.simplefilter("ignore")
problem = build_problem(example("gait10dof18musc").spec())
t2 = time.perf_counter()
form = formulation(3)
problem, _ = prepare(problem, form, "relax")
t = transcribe(problem, form, make("lgr", 100))
w0 = initial_guess(t, "arbitrary")
solver = Solver(t, SolverOptions(verbose=False), w0)
t3 = time.perf_counter()
sol = solver.run(w0, guess="arbitrary")
t4 = time.perf_counter()
write_solution(sys.argv[1], sol)
t5 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "problem": t2 - t1, "nlp": t3 - t2,
                  "ipopt": t4 - t3, "output": t5 - t4, "iterations": sol.iterations}))
"""


def _wall(argv: list[str], env: dict | None = None) -> float:
    started = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    a = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = f"{tmp}/run"
        script = shutil.which("mrsolve")
        program = [script] if script else [sys.executable, "-m", "mrsolve.viz.cli"]
        command = [*program, "run", "--example", "gait10dof18musc", "--out", out, "--quiet"]
        cold = _wall(command, os.environ | {"MRSOLVE_CACHE": f"{tmp}/empty_cache"})
        end_to_end = [_wall(command) for _ in range(a.repeats)]
        cached = None
        if os.environ.get("PYTHONDONTWRITEBYTECODE"):
            env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
            env["PYTHONPYCACHEPREFIX"] = f"{tmp}/pycache"
            _wall(command, env)  # writes the byte code
            cached = statistics.median(_wall(command, env) for _ in range(a.repeats))
        interpreter = [_wall([sys.executable, "-c", "pass"]) for _ in range(a.repeats)]
        parts = []
        for k in range(a.repeats):
            done = subprocess.run(
                [sys.executable, "-c", PROBE, f"{tmp}/probe{k}"],
                check=True,
                capture_output=True,
                text=True,
            )
            parts.append(json.loads(done.stdout.strip().splitlines()[-1]))
    median = {key: statistics.median(p[key] for p in parts) for key in parts[0]}
    total = statistics.median(end_to_end)
    print(f"mrsolve run --example gait10dof18musc, {a.repeats} runs, medians [s]:")
    print(f"  end to end (fresh process): {total:.3f}")
    print(f"  (first run, empty cache:    {cold:.3f})")
    if cached is not None:
        print(f"  (byte code cached:          {cached:.3f}; PYTHONDONTWRITEBYTECODE is set here)")
    print(f"  interpreter start:          {statistics.median(interpreter):.3f}")
    for key in ("imports", "problem", "nlp", "ipopt", "output"):
        print(f"  {key + ':':27s} {median[key]:.3f}")
    print(
        f"  IPOPT iterations {median['iterations']:.0f}; end to end / IPOPT = "
        f"{total / median['ipopt']:.2f}; overhead (end to end - IPOPT) "
        f"{total - median['ipopt']:.3f} s"
    )


if __name__ == "__main__":
    main()
