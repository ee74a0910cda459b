"""Reproduce the paper's Tables 1-4 (De Groote et al. 2016) with mrsolve.

For each model, formulation and initial guess: convergence, optimal value,
accuracy (RMS difference of excitations between 100 and 200 mesh
intervals, at the 100-interval mesh points), CPU time of the 100-interval
solve, and robustness (RMS difference of excitations between the hot and
the arbitrary guess). Tables 3 and 4 repeat formulations 3 and 4 with
0 <= a <= 1. Writes a markdown file beside the paper's own numbers.

    python benchmarks/paper_tables.py [--models gait10dof18musc,gait2392]
        [--out benchmarks/paper_tables.md] [--no-accuracy]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np
from mrsolve.ocp.examples import example
from mrsolve.ocp.problem import Bounds, build_problem
from mrsolve.ocp.solver import SolverOptions, solve

# The paper's rows: optimal value, accuracy, CPU time [s], robustness,
# per (table, guess, formulation); None where it did not converge.
PAPER = {
    ("gait10dof18musc", 0.01): {
        "hot": {
            1: (0.3339, 0.0024, 15),
            2: (0.3378, 0.0044, 193),
            3: (0.3336, 0.0024, 13),
            4: (0.3385, 0.0026, 22),
        },
        "arbitrary": {
            1: (0.3339, 0.0024, 27),
            2: None,
            3: (0.3339, 0.0024, 7),
            4: (0.3385, 0.0026, 45),
        },
    },
    ("gait2392", 0.01): {
        "hot": {
            1: (0.9600, 0.0021, 1727),
            2: None,
            3: (0.9590, 0.020, 1937),
            4: (0.957, 0.0020, 1389),
        },
        "arbitrary": {1: None, 2: None, 3: (0.9591, 0.0020, 988), 4: (0.9589, 0.0020, 2723)},
    },
    ("gait10dof18musc", 0.0): {
        "hot": {3: (0.2970, 0.0023, 11), 4: (0.3013, 0.0024, 11)},
        "arbitrary": {3: (0.2969, 0.0023, 6), 4: (0.3013, 0.0024, 36)},
    },
    ("gait2392", 0.0): {
        "hot": {3: (0.8647, 0.0019, 1520), 4: (0.8643, 0.0019, 1037)},
        "arbitrary": {3: (0.8646, 0.0019, 1170), 4: (0.8643, 0.0019, 2025)},
    },
}
TABLE_NAMES = {
    ("gait10dof18musc", 0.01): "Table 1 (simple model)",
    ("gait2392", 0.01): "Table 2 (complex model)",
    ("gait10dof18musc", 0.0): "Table 3 (simple model, 0 <= a <= 1)",
    ("gait2392", 0.0): "Table 4 (complex model, 0 <= a <= 1)",
}


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def run_table(name: str, a_min: float, formulations, accuracy: bool, verbose: bool) -> list[dict]:
    problem = build_problem(example(name).spec(bounds=Bounds(activation=(a_min, 1.0))))
    opts = SolverOptions(verbose=verbose)
    rows = []
    sols = {}
    for guess in ("hot", "arbitrary"):
        for f in formulations:
            started = time.perf_counter()
            # The paper's arbitrary guess as printed (mrsolve's default
            # arbitrary guess clips its fiber lengths: formulations 2 and 4).
            chosen = "paper" if guess == "arbitrary" else guess
            sol = solve(problem, formulation=f, guess=chosen, options=opts)
            cpu = time.perf_counter() - started
            row = {
                "guess": guess,
                "formulation": f,
                "converged": sol.converged,
                "status": sol.status,
                "objective": sol.objective,
                "iterations": sol.iterations,
                "cpu": cpu,
                "max_reserve": float(np.abs(sol.reserves).max()),
            }
            if sol.converged and accuracy:
                fine = solve(problem, formulation=f, guess=chosen, intervals=200, options=opts)
                fine_e = np.column_stack(
                    [
                        np.interp(sol.times, fine.times, fine.excitations[:, m])
                        for m in range(problem.n_muscles)
                    ]
                )
                row["accuracy"] = _rms(sol.excitations, fine_e) if fine.converged else None
            sols[(guess, f)] = sol
            rows.append(row)
            print(
                f"  {name} a>={a_min} F{f} {guess}: {sol.status}, {sol.iterations} it, "
                f"J={sol.objective:.4f}, {cpu:.1f} s",
                flush=True,
            )
    for row in rows:
        f = row["formulation"]
        hot, arb = sols[("hot", f)], sols[("arbitrary", f)]
        if hot.converged and arb.converged:
            row["robustness"] = _rms(hot.excitations, arb.excitations)
    return rows


def markdown(key, rows) -> str:
    paper = PAPER[key]
    lines = [
        f"### {TABLE_NAMES[key]}",
        "",
        "| guess | F | converged | optimal value (paper) | accuracy (paper) | "
        "CPU s (paper) | robustness | iterations | max reserve N m |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        p = paper[r["guess"]].get(r["formulation"])
        pv, pa, pc = p if p else ("-", "-", "-")
        acc = r.get("accuracy")
        rob = r.get("robustness")
        value = f"{r['objective']:.4f}" if r["converged"] else "-"
        reserve = f"{r['max_reserve']:.2f}" if r["converged"] else "-"
        lines.append(
            f"| {r['guess']} | {r['formulation']} | {'YES' if r['converged'] else 'NO'} "
            f"({r['status']}) | {value} ({pv}) | "
            f"{'-' if acc is None else f'{acc:.4f}'} ({pa}) | {r['cpu']:.1f} ({pc}) | "
            f"{'-' if rob is None else f'{rob:.2e}'} | {r['iterations']} | {reserve} |"
        )
    return "\n".join(lines) + "\n"


def environment() -> str:
    """The versions and thread settings the figures depend on."""
    from importlib.metadata import PackageNotFoundError, version

    def v(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return "-"

    threads = os.environ.get("OMP_NUM_THREADS", "unset")
    return (
        f"casadi {v('casadi')}, pin {v('pin')}, numpy {v('numpy')}, {os.cpu_count()} cores, "
        f"OMP_NUM_THREADS {threads}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="gait10dof18musc,gait2392")
    ap.add_argument("--out", default=str(Path(__file__).with_suffix(".md")))
    ap.add_argument("--no-accuracy", action="store_true", help="skip the 200-interval solves")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args()
    parts = [
        "# The paper's tables, reproduced by mrsolve\n",
        "CPU time: wall time of build + solve on this machine; the paper's in parentheses "
        "(GPOPS-II, MATLAB, 2016 hardware).\n",
        f"Environment: {environment()}. Formulation 4 from the paper's arbitrary guess on the "
        "complex model starts with constraint values of ~1e12; its iteration count then "
        "depends on rounding (BLAS threads, CasADi build): measured 164 to 1362 for the same "
        "code and iterates otherwise identical.\n",
    ]
    for name in a.models.split(","):
        for a_min, forms in ((0.01, (1, 2, 3, 4)), (0.0, (3, 4))):
            rows = run_table(name, a_min, forms, not a.no_accuracy, a.verbose)
            parts.append(markdown((name, a_min), rows))
    Path(a.out).write_text("\n".join(parts))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
