"""Throughput of ``mrsolve batch`` (a script, not a test): 20 trials built
from the shared data, run through :func:`mrsolve.ocp.batch.run_batch` with
one worker process and then with two, on this machine's cores.

The trials (mrsolve's defaults: formulation 3, 100 LGR intervals, the
arbitrary guess): gait10dof18musc's right and left legs (hip, knee, ankle;
9 muscles each), 4 windows of a gait cycle each; gait2392's right and left
legs (3 hip coordinates, knee, ankle; 43 muscles) and rajagopal2016's (40
muscles), 3 windows each, the gait cycles of the data README shifted by
0.1 s. Both runs start their own LocalCluster (its start is in the times)
and an empty mrsolve cache of their own (``MRSOLVE_CACHE``: each run
computes every window's geometry and compiles each problem shape's
functions once, as a first batch does), and solve the trials in the same
order; the script checks that they give
the same objectives and prints trials per minute and the speedup.

Usage::

    python benchmarks/batch.py [--workers 2] [--keep DIR] [--out benchmarks/batch.md]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections import Counter
from datetime import date
from pathlib import Path

from mrsolve.models.paths import data_dir
from mrsolve.ocp.batch import WORKER_ENV, Trial, make_trials, run_batch

LEG = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")
#: (folder, model, motion, loads, coordinates without side, {side: (first
#: heel strike [s], cycle [s], shifts of the window [s])}).
MODELS = {
    "gait10dof18musc": (
        "gait10dof18musc",
        "subject01.osim",
        "subject01_walk_IK.mot",
        "subject01_walk_grf.xml",
        ("hip_flexion", "knee_angle", "ankle_angle"),
        {"r": (0.618, 1.235, (0.0, 0.1, 0.2, 0.3)), "l": (1.247, 1.235, (0.0, -0.1, -0.2, -0.3))},
    ),
    "gait2392": (
        "gait2392",
        "subject01_simbody.osim",
        "subject01_walk1_ik.mot",
        "subject01_walk1_grf.xml",
        LEG,
        # Left: the loads end at 2.5 s, before the last cycle's padding.
        {"r": (0.618, 1.235, (0.0, 0.1, 0.2)), "l": (1.247, 1.235, (-0.1, -0.2, -0.3))},
    ),
    "rajagopal2016": (
        "rajagopal2016",
        "subject_scaled_walk.osim",
        "ik_walk.mot",
        "grf_walk.xml",
        LEG,
        {"r": (0.268, 1.144, (0.0, 0.1, 0.2)), "l": (0.836, 1.144, (0.0, 0.1, 0.2))},
    ),
}


def trial_tables() -> list[dict]:
    """The 20 trials as batch-file tables (name and solve options)."""
    d = data_dir()
    out = []
    for name, (folder, model, ik, loads, coords, sides) in MODELS.items():
        for side, (t0, cycle, shifts) in sides.items():
            for k, shift in enumerate(shifts):
                out.append(
                    {
                        "name": f"{name}_{side}{k}",
                        "model": str(d / folder / model),
                        "ik": str(d / folder / ik),
                        "loads": str(d / folder / loads),
                        "coordinates": [f"{c}_{side}" for c in coords],
                        "t0": round(t0 + shift, 3),
                        "t1": round(t0 + shift + cycle, 3),
                    }
                )
    return out


def model_of(trial: str) -> str:
    return trial.rsplit("_", 1)[0]


def busy_seconds() -> tuple[float, float]:
    """(busy, total) CPU time of the whole machine since boot [core-s]
    (Linux /proc/stat), to see what other processes took during a run."""
    values = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
    idle = values[3] + values[4]  # idle, iowait
    tick = os.sysconf("SC_CLK_TCK")
    return (sum(values) - idle) / tick, sum(values) / tick


def measure(trials, out: Path, workers: int):
    """The report of one run, its wall time [s], and the core-seconds that
    processes other than its trials took meanwhile."""
    busy0, total0 = busy_seconds()
    started = time.perf_counter()
    before = os.environ.get("MRSOLVE_CACHE")
    os.environ["MRSOLVE_CACHE"] = str(out.parent / f"cache_{out.name}")  # workers inherit it
    try:
        report = run_batch(trials, out, workers=workers, progress=True, force=True)
    finally:
        if before is None:
            os.environ.pop("MRSOLVE_CACHE")
        else:
            os.environ["MRSOLVE_CACHE"] = before
    wall = time.perf_counter() - started
    busy1, total1 = busy_seconds()
    ours = sum(r.cpu_seconds for r in report.rows if r.cpu_seconds is not None)
    return report, wall, (busy1 - busy0) - ours, total1 - total0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2, help="workers of the parallel run")
    ap.add_argument("--keep", help="keep the two runs' folders under DIR (default: discarded)")
    ap.add_argument("--out", help="write the figures to this markdown file")
    a = ap.parse_args(argv)
    trials = make_trials(trial_tables())
    assert all(isinstance(t, Trial) for t in trials), [str(t) for t in trials]
    with tempfile.TemporaryDirectory(prefix="mrsolve-batch-bench-") as tmp:
        root = Path(a.keep) if a.keep else Path(tmp)
        serial, serial_s, serial_other, serial_total = measure(trials, root / "serial", 1)
        parallel, parallel_s, parallel_other, parallel_total = measure(
            trials, root / "parallel", a.workers
        )
    rows = {r.trial: r for r in serial.rows}
    prows = {r.trial: r for r in parallel.rows}
    diff = max(
        abs(prows[n].objective - rows[n].objective) / abs(rows[n].objective)
        for n in rows
        if rows[n].objective is not None and prows[n].objective is not None
    )
    lines = [
        f"# benchmarks/batch.py, measured {date.today().isoformat()} ({os.cpu_count()} cores)",
        "",
        f"{len(trials)} trials (formulation 3, 100 LGR intervals, arbitrary guess), "
        "each run starting its own LocalCluster (included in the wall times) and an empty mrsolve "
        "cache (geometry computed, each problem shape compiled once), workers with "
        f"{', '.join(f'{k}={v}' for k, v in WORKER_ENV.items())}. Times are means per "
        "trial, serial run / parallel run; CPU is the worker process's.",
        "",
        "| model | trials | ok (serial / parallel) | iterations (serial) | "
        "IPOPT per trial [s] | wall per trial [s] | CPU per trial [s] (serial / parallel) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in MODELS:
        names = [n for n in rows if model_of(n) == name]

        def mean(key, table, names=names):
            values = [getattr(table[n], key) for n in names if getattr(table[n], key) is not None]
            return sum(values) / len(values) if values else float("nan")

        its = [rows[n].iterations for n in names if rows[n].iterations is not None]
        ok = sum(rows[n].status == "ok" for n in names), sum(prows[n].status == "ok" for n in names)
        lines.append(
            f"| {name} | {len(names)} | {ok[0]} / {ok[1]} | {min(its)}-{max(its)} | "
            f"{mean('solve_seconds', rows):.2f} / {mean('solve_seconds', prows):.2f} | "
            f"{mean('wall_seconds', rows):.2f} / {mean('wall_seconds', prows):.2f} | "
            f"{mean('cpu_seconds', rows):.2f} / {mean('cpu_seconds', prows):.2f} |"
        )
    work = sum(r.wall_seconds for r in serial.rows if r.wall_seconds is not None)
    loads = Counter(
        (r.worker, model_of(r.trial)) for r in parallel.rows if r.motion_cached is False
    )
    speedup = serial_s / parallel_s

    def per_minute(seconds: float) -> float:
        return 60.0 * len(trials) / seconds

    def cores(report, seconds: float) -> float:
        return sum(r.cpu_seconds for r in report.rows if r.cpu_seconds is not None) / seconds

    figures = [
        "",
        "| run | workers | wall [s] | trials per minute | cores the trials used | "
        "CPU of other processes [core-s] |",
        "|---|---|---|---|---|---|",
        f"| serial | 1 | {serial_s:.1f} | {per_minute(serial_s):.1f} | "
        f"{cores(serial, serial_s):.2f} | {serial_other:.0f} of {serial_total:.0f} |",
        f"| parallel | {parallel.workers} | {parallel_s:.1f} | {per_minute(parallel_s):.1f} | "
        f"{cores(parallel, parallel_s):.2f} | {parallel_other:.0f} of {parallel_total:.0f} |",
        "",
        f"**speedup {speedup:.2f}** (target 1.8); the serial run's trials took {work:.1f} s on "
        f"their worker (the rest of its wall time, {serial_s - work:.1f} s, is the cluster's "
        "start and stop and the client's writing); largest relative difference of the "
        f"objectives between the two runs {diff:.1e}; in the parallel run the workers loaded "
        f"{len(MODELS)} motions {sum(loads.values())} times, at most {max(loads.values())} time(s) "
        "the same one on one worker. Cores the trials used: their workers' CPU time over the "
        "wall time. CPU of other processes: the machine's busy time less the trials' own "
        "(the cluster, the client, and whatever else runs here), of the cores' time over "
        "the run.",
    ]
    failed = [f"{r.trial}: {r.error}" for r in serial.rows if r.status != "ok"]
    if failed:
        figures += ["", "Failed in the serial run:", *(f"- {f}" for f in failed)]
    text = "\n".join(lines + figures) + "\n"
    print(text)
    if a.out:
        Path(a.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
