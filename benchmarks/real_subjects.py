"""Does every real subject here converge? (A script, not a test.)

Solves, with mrsolve's defaults (100 LGR intervals, tolerance 1e-6, bounds
that cannot hold relaxed, slack tendons transmitting nothing), and prints a
table of status, IPOPT iterations, wall time (problem + solve), largest
reserve and objective, plus what the feasibility check relaxed:

- emg_walking (MRS's EMG example subject), 1.2 to 2.3 s, each leg's hip
  (3 coordinates), knee and ankle: formulations 3 and 4, arbitrary and hot
  guesses;
- us_tracking (MRS's ultrasound example), its five gait cycles, the left
  leg's hip flexion, knee and ankle (as MRS's example): formulation 3;
- the shared gait trials: gait10dof18musc and gait2392 (right gait cycle,
  formulations 3 and 4), rajagopal2016 (right leg, both legs), arm26;
- formulations 1 and 2 on gait2392 from the hot guess (the paper's
  formulation 1 converged there).

Usage::

    python benchmarks/real_subjects.py [--only emg,us,gait,explicit] [--out FILE.md]
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from mrsolve.models.paths import data_dir
from mrsolve.ocp import ProblemSpec, SolverOptions, build_problem, solve
from mrsolve.ocp.examples import example

LEG = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")
#: us_tracking's gait cycles [s] (the data README).
US_CYCLES = {
    1: (2.39, 3.59),
    2: (3.61, 4.76),
    3: (4.78, 5.98),
    4: (6.00, 7.19),
    5: (7.21, 8.40),
}


def cases(groups: set[str]):
    """(group, name, spec, formulation, guess) of every case."""
    d = data_dir()
    if "emg" in groups:
        e = d / "emg_walking"
        for side in "rl":
            spec = ProblemSpec(
                model=e / "ScaledModel.osim",
                motion=e / "IK_gait.mot",
                loads=e / "GRF_gait.xml",
                t0=1.2,
                t1=2.3,
                coordinates=tuple(f"{c}_{side}" for c in LEG),
            )
            for f in (3, 4):
                for g in ("arbitrary", "hot"):
                    yield "emg_walking", f"{side} leg", spec, f, g
    if "us" in groups:
        u = d / "us_tracking"
        for k, (t0, t1) in US_CYCLES.items():
            spec = ProblemSpec(
                model=u / "model.osim",
                motion=u / f"trial_{k}_IK.mot",
                id_file=u / f"trial_{k}_ID.mot",
                t0=t0,
                t1=t1,
                coordinates=("hip_flexion_l", "knee_angle_l", "ankle_angle_l"),
            )
            yield "us_tracking", f"trial {k}", spec, 3, "arbitrary"
    if "gait" in groups:
        for name in ("gait10dof18musc", "gait2392"):
            for f in (3, 4):
                yield "shared gait", name, example(name).spec(), f, "arbitrary"
        for name in ("rajagopal2016", "rajagopal2016_both_legs", "arm26"):
            yield "shared gait", name, example(name).spec(), 3, "arbitrary"
    if "explicit" in groups:
        for f in (1, 2):
            yield "explicit", "gait2392", example("gait2392").spec(), f, "hot"


def run(spec, number: int, guess: str) -> dict:
    started = time.perf_counter()
    problem = build_problem(spec)
    sol = solve(problem, formulation=number, guess=guess, options=SolverOptions(verbose=False))
    relaxed = sorted({f.who for f in sol.feasibility.findings}) if sol.feasibility else []
    slack = sorted({f.who for f in sol.feasibility.slack}) if sol.feasibility else []
    return {
        "status": sol.status,
        "iterations": sol.iterations,
        "seconds": time.perf_counter() - started,
        "max_reserve": float(np.abs(sol.reserves).max()),
        "objective": sol.objective,
        "muscles": problem.n_muscles,
        "relaxed": relaxed,
        "slack": slack,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="emg,us,gait,explicit")
    ap.add_argument("--out", help="also write the table to this markdown file")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    lines = [
        "| subject | case | muscles | F | guess | status | iterations | time [s] | "
        "max reserve [N m] | objective | bounds relaxed for | slack tendons |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    print(lines[0], flush=True)
    converged = total = 0
    for group, name, spec, number, guess in cases(set(a.only.split(","))):
        r = run(spec, number, guess)
        total += 1
        converged += r["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        line = (
            f"| {group} | {name} | {r['muscles']} | {number} | {guess} | {r['status']} | "
            f"{r['iterations']} | {r['seconds']:.1f} | {r['max_reserve']:.2f} | "
            f"{r['objective']:.5g} | {', '.join(r['relaxed']) or '-'} | "
            f"{', '.join(r['slack']) or '-'} |"
        )
        lines.append(line)
        print(line, flush=True)
    summary = f"{converged} of {total} cases converged"
    print(summary)
    if a.out:
        Path(a.out).write_text("\n".join([*lines, "", summary, ""]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
