"""How mrsolve's solve time and memory grow with the mesh and the muscles.

    python benchmarks/scaling.py [--intervals 50,100,200,400] [--muscles 9,18,43,92]
        [--fixed-intervals 50] [--repeats 3] [--out FILE.md] [--timeout 900]

Two sweeps, each run in a fresh process (``benchmarks/mrsolve_worker.py``)
so that its peak resident memory (``getrusage`` ``ru_maxrss``: native
CasADi, IPOPT and MUMPS memory included, which tracemalloc does not see)
belongs to that run alone:

- mesh intervals N = 50, 100, 200, 400 on the 9-muscle problem;
- muscles M = 9, 18, 43, 92 at ``--fixed-intervals`` (50) intervals:
  gait10dof18musc right leg (9 muscles; hip flexion, knee, ankle) and both
  legs (18; the same of both sides), gait2392 right leg (43; hip flexion,
  adduction, rotation, knee, ankle) and the whole model (92; those of both
  legs and the three lumbar coordinates, which the trunk muscles span).

Every run is mrsolve's default problem and solver: formulation 3, Radau
collocation of degree 3, the paper's curves, bounds and weights, the
arbitrary guess, IPOPT tolerance 1e-6, the gait cycle 0.618-1.853 s.
The problem is solved in its independent blocks (:mod:`mrsolve.ocp.blocks`:
18 muscles are two legs of 9, 92 are two legs of 43 and the trunk's 6).
Reported: wall time of the NLP build and of IPOPT, iterations (of the
slowest block, and of all blocks together), IPOPT time per iteration (of
all blocks together), peak memory, and the growth exponents fitted by least squares on
log-log axes, of the solve time (build + IPOPT), of the time per iteration
and of the peak memory above the baseline (a process that reads the model and
motion and builds the problem without solving it). Each point is run
``--repeats`` times (fresh processes; IPOPT's iterates are the same each
time) and reported by the run of median solve time, with the range of the
solve times: single timings of these second-long solves move by up to ~25 %
with the machine's state. Each run is capped at ``--timeout`` seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

G10 = ("gait10dof18musc", "subject01.osim", "subject01_walk_IK.mot", "subject01_walk_grf.xml")
G2392 = (
    "gait2392",
    "subject01_simbody.osim",
    "subject01_walk1_ik.mot",
    "subject01_walk1_grf.xml",
)
LEG = ("hip_flexion", "knee_angle", "ankle_angle")
LEG3 = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")
LUMBAR = ("lumbar_extension", "lumbar_bending", "lumbar_rotation")

#: Muscle count -> (files, coordinates).
PROBLEMS = {
    9: (G10, tuple(f"{c}_r" for c in LEG)),
    18: (G10, tuple(f"{c}_{s}" for s in "rl" for c in LEG)),
    43: (G2392, tuple(f"{c}_r" for c in LEG3)),
    92: (G2392, tuple(f"{c}_{s}" for s in "rl" for c in LEG3) + LUMBAR),
}


def _spec(muscles: int, intervals: int, out: Path, dry: bool = False) -> dict:
    from mrsolve.models.paths import data_dir

    (folder, model, ik, loads), coords = PROBLEMS[muscles]
    d = data_dir() / folder
    return {
        "model": str(d / model),
        "ik": str(d / ik),
        "loads": str(d / loads),
        "coordinates": list(coords),
        "t0": 0.618,
        "t1": 1.853,
        "intervals": intervals,
        "transcription": "lgr",
        "formulation": 3,
        "curves": "paper",
        "tolerance": 1e-6,
        "strict": False,
        "guess": "arbitrary",
        "dry_run": dry,
        "out": str(out),
    }


def run_one(spec: dict, timeout: float) -> dict | None:
    out = Path(spec["out"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec, indent=1))
    cmd = [sys.executable, str(HERE / "mrsolve_worker.py"), str(out / "spec.json")]
    with (out / "log.txt").open("w") as log:
        try:
            subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return None
    path = out / "result.json"
    return json.loads(path.read_text()) if path.exists() else None


def exponent(x, y) -> float:
    """Slope of log y against log x (least squares)."""
    x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(x, y, 1)[0])


def sweep(
    label: str,
    runs: list[tuple[int, int]],
    root: Path,
    timeout: float,
    baseline: float,
    repeats: int = 1,
):
    rows = []
    for muscles, intervals in runs:
        results = []
        for k in range(max(repeats, 1)):
            folder = root / f"{label}_{muscles}m_{intervals}n_{k}"
            r = run_one(_spec(muscles, intervals, folder), timeout)
            if r is not None:
                results.append(r)
        if not results:
            print(f"  {muscles} muscles, {intervals} intervals: no result within {timeout:.0f} s")
            continue
        times = sorted(x["wall_build"] + x["wall_solve"] for x in results)
        r = sorted(results, key=lambda x: x["wall_build"] + x["wall_solve"])[len(results) // 2]
        solve = r["wall_build"] + r["wall_solve"]
        row = {
            "muscles": len(r["muscles"]),
            "intervals": intervals,
            "variables": r["n_variables"],
            "build": r["wall_build"],
            "ipopt": r["wall_solve"],
            "solve": solve,
            "iterations": r["iterations"],
            "blocks": "+".join(str(b["muscles"]) for b in r.get("blocks", [])) or "1",
            "iterations_total": r.get("iterations_total", r["iterations"]),
            "per_iteration": r["wall_solve"] / max(r.get("iterations_total", r["iterations"]), 1),
            "rss": r["max_rss_mb"],
            "rss_above": max(r["max_rss_mb"] - baseline, 1e-3),
            "status": r["status"],
            "spread": (times[0], times[-1]),
            "repeats": len(results),
        }
        rows.append(row)
        print(
            f"  {row['muscles']} muscles, {intervals} intervals: {row['status']}, "
            f"{row['iterations']} it, build {row['build']:.2f} s, IPOPT {row['ipopt']:.2f} s, "
            f"{row['rss']:.0f} MB (solve {times[0]:.2f}-{times[-1]:.2f} s, "
            f"{len(results)} runs)",
            flush=True,
        )
    return rows


def table(title: str, key: str, rows: list[dict]) -> str:
    lines = [
        f"### {title}",
        "",
        "| muscles | blocks | intervals | NLP variables | build [s] | IPOPT [s] | solve range "
        "[s] | iterations (all blocks) | IPOPT per iteration [ms] | peak RSS [MB] | above "
        "baseline [MB] | status |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['muscles']} | {r['blocks']} | {r['intervals']} | {r['variables']} | "
            f"{r['build']:.2f} | {r['ipopt']:.2f} | "
            f"{r['spread'][0]:.2f}-{r['spread'][1]:.2f} ({r['repeats']}) | "
            f"{r['iterations']} ({r['iterations_total']}) | "
            f"{1000 * r['per_iteration']:.1f} | "
            f"{r['rss']:.0f} | {r['rss_above']:.0f} | {r['status']} |"
        )
    if len(rows) >= 2:
        x = [r[key] for r in rows]
        lines += [
            "",
            f"growth exponents against {key}: solve time (build + IPOPT) "
            f"{exponent(x, [r['solve'] for r in rows]):.2f}, IPOPT time per iteration "
            f"{exponent(x, [r['per_iteration'] for r in rows]):.2f}, build "
            f"{exponent(x, [r['build'] for r in rows]):.2f}, peak memory above baseline "
            f"{exponent(x, [r['rss_above'] for r in rows]):.2f}",
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", default="50,100,200,400")
    ap.add_argument("--muscles", default="9,18,43,92")
    ap.add_argument("--fixed-intervals", type=int, default=50)
    ap.add_argument("--timeout", type=float, default=900.0, help="cap of each run [s]")
    ap.add_argument("--repeats", type=int, default=3, help="runs per point (median reported)")
    ap.add_argument("--out", default=None, help="also write the tables to this markdown file")
    ap.add_argument("--keep", default=None, help="keep the runs' files in this folder")
    a = ap.parse_args()
    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="scaling_"))
    print(f"load average {os.getloadavg()[0]:.2f}")
    base = run_one(_spec(9, 50, root / "baseline", dry=True), a.timeout)
    baseline = base["max_rss_mb"] if base else 0.0
    print(f"baseline (model, motion and problem, no solve): {baseline:.0f} MB")
    n_runs = [(9, int(n)) for n in a.intervals.split(",")]
    m_runs = [(int(m), a.fixed_intervals) for m in a.muscles.split(",")]
    print("mesh intervals, 9 muscles:")
    rows_n = sweep("intervals", n_runs, root, a.timeout, baseline, a.repeats)
    print(f"muscles, {a.fixed_intervals} intervals:")
    rows_m = sweep("muscles", m_runs, root, a.timeout, baseline, a.repeats)
    text = "\n".join(
        [
            table("Mesh intervals (gait10dof18musc right leg, 9 muscles)", "intervals", rows_n),
            table(f"Muscles ({a.fixed_intervals} mesh intervals)", "muscles", rows_m),
            f"baseline peak RSS (model, motion and problem, no solve): {baseline:.0f} MB; "
            f"load average at the end {os.getloadavg()[0]:.2f}\n",
        ]
    )
    print("\n" + text)
    if a.out:
        Path(a.out).write_text(text)
        print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
