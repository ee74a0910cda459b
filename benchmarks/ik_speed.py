"""Speed of mrsolve's marker inverse kinematics, and of OpenSim 4.6's
InverseKinematicsTool on the same trials, in one run.

A script, not a test. Trials (shared data):

* gait10dof18musc: ``subject01.osim``, ``subject01_walk.trc``,
  ``walk_Setup_IK.xml`` (151 frames, 0 to 2.5 s);
* rajagopal2016: ``subject_scaled_walk.osim``, ``motion_capture_walk.trc``,
  ``setups/ik_setup_walk.xml`` (238 frames, 0 to 2.37 s; 39 coordinates, 2
  coordinate couplers, 8 locked coordinates).

mrsolve, end to end as a command would run it: ``read_osim`` +
:func:`~mrsolve.kinematics.inverse_kinematics.inverse_kinematics` (reads the
.trc and the setup) + :func:`~mrsolve.kinematics.ik_output.write_ik_results`
into a temporary folder; the solve alone is reported beside. Each figure is
the median of ``--repeats`` runs (wall clock, and CPU time of this process).

OpenSim: ``benchmarks/opensim_ik_worker.py`` in a process of its own (the
``opensim`` and ``casadi`` wheels cannot share one), timing
``InverseKinematicsTool.run()`` there, ``--opensim-repeats`` times, median.
The tool is constructed from the setup without a model, so ``run()`` loads
it (``InverseKinematicsTool::run``: ``_model.reset(new
Model(get_model_file()))`` when none was set), initializes the system,
reads the .trc, solves, and writes the motion and the errors: end to end,
model file to written results, as mrsolve's figure. Skipped with
``--no-opensim`` or when OpenSim is not installed.

Printed per trial: frames, times [s], the ratios OpenSim / mrsolve (end to
end; wall clock, and CPU time, which a loaded machine disturbs less),
mrsolve's iterations per frame, and the largest differences of the two
results (coordinates [deg, or mm for translations], marker RMS error [mm]):
OpenSim stops at ``accuracy`` 1e-5, mrsolve at a projected gradient of 1e-10,
so these are OpenSim's convergence errors, not mrsolve's.

Usage::

    python benchmarks/ik_speed.py [--repeats 3] [--opensim-repeats 1]
        [--no-opensim] [--data DIR] [--only gait10dof18musc|rajagopal2016]
        [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import json
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mrsolve.kinematics.ik_output import write_ik_results
from mrsolve.kinematics.inverse_kinematics import inverse_kinematics
from mrsolve.kinematics.storage import read_table
from mrsolve.models.osim import read_osim
from mrsolve.models.paths import data_dir

TRIALS = {
    "gait10dof18musc": ("subject01.osim", "subject01_walk.trc", "walk_Setup_IK.xml"),
    "rajagopal2016": (
        "subject_scaled_walk.osim",
        "motion_capture_walk.trc",
        "setups/ik_setup_walk.xml",
    ),
}
WORKER = Path(__file__).with_name("opensim_ik_worker.py")


def run_mrsolve(model_path: Path, trc: Path, setup: Path, out: Path):
    """One end-to-end run: (result, wall, cpu, solve wall) [s]."""
    wall, cpu = time.perf_counter(), time.process_time()
    model = read_osim(model_path)
    solve = time.perf_counter()
    result = inverse_kinematics(model, trc, setup)
    solve = time.perf_counter() - solve
    write_ik_results(out, result, "ik.mot")
    return result, time.perf_counter() - wall, time.process_time() - cpu, solve


def run_opensim(model_path: Path, trc: Path, setup: Path, out: Path) -> dict:
    spec = {"setup": str(setup), "model": str(model_path), "markers": str(trc), "out": str(out)}
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec))
    done = subprocess.run(
        [sys.executable, str(WORKER), str(out / "spec.json")], capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"OpenSim worker failed: {done.stderr[-2000:]}")
    return json.loads((out / "result.json").read_text())


def differences(result, motion: Path, errors: Path) -> tuple[float, float, float]:
    """Largest |difference| to OpenSim's files: rotational coordinates
    [deg], translations [mm], marker RMS error [mm]."""
    table = read_table(motion)
    deg = mm = 0.0
    for c in result.model.coordinates:
        ours, theirs = result.coordinate(c.name), table.column(c.name)
        if c.motion_type == "rotational":
            deg = max(deg, float(np.abs(np.degrees(ours) - theirs).max()))
        elif c.motion_type == "coupled":  # radians in OpenSim's file
            deg = max(deg, float(np.abs(np.degrees(ours - theirs)).max()))
        else:
            mm = max(mm, 1000 * float(np.abs(ours - theirs).max()))
    rms = read_table(errors).column("marker_error_RMS")
    return deg, mm, 1000 * float(np.abs(result.rms_error - rms).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--opensim-repeats", type=int, default=1)
    ap.add_argument("--no-opensim", action="store_true")
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--only", choices=sorted(TRIALS))
    ap.add_argument("--profile", action="store_true", help="cProfile one mrsolve solve")
    args = ap.parse_args()
    data = args.data or data_dir()
    with_opensim = not args.no_opensim and importlib.util.find_spec("opensim") is not None
    if not args.no_opensim and not with_opensim:
        print("OpenSim is not installed (pip install opensim): timing mrsolve only")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name, (model, trc, setup) in TRIALS.items():
            if args.only and name != args.only:
                continue
            folder = data / name
            paths = folder / model, folder / trc, folder / setup
            runs = [run_mrsolve(*paths, tmp / f"{name}_mrsolve") for _ in range(args.repeats)]
            result = runs[-1][0]
            wall = statistics.median(r[1] for r in runs)
            cpu = statistics.median(r[2] for r in runs)
            solve = statistics.median(r[3] for r in runs)
            row = {
                "trial": name,
                "frames": result.times.size,
                "mrsolve": wall,
                "cpu": cpu,
                "solve": solve,
                "iterations": float(result.iterations.mean()),
            }
            if with_opensim:
                done = [
                    run_opensim(*paths, tmp / f"{name}_opensim_{k}")
                    for k in range(args.opensim_repeats)
                ]
                row["opensim"] = statistics.median(d["seconds"] for d in done)
                row["opensim_cpu"] = statistics.median(d["cpu_seconds"] for d in done)
                row["diff"] = differences(
                    result, Path(done[-1]["motion"]), Path(done[-1]["errors"])
                )
            rows.append(row)
            if args.profile:
                model_obj = read_osim(paths[0])
                prof = cProfile.Profile()
                prof.runcall(inverse_kinematics, model_obj, paths[1], paths[2])
                pstats.Stats(prof).sort_stats("cumulative").print_stats(25)
    print(
        f"{'trial':17s} {'frames':>6s} {'mrsolve [s]':>11s} {'(cpu)':>7s} {'(solve)':>8s} "
        f"{'it/frame':>8s} {'OpenSim [s]':>11s} {'(cpu)':>7s} {'ratio':>6s} {'(cpu)':>6s}   "
        "max diff: deg, mm, RMS mm"
    )
    for r in rows:
        line = (
            f"{r['trial']:17s} {r['frames']:6d} {r['mrsolve']:11.3f} {r['cpu']:7.3f} "
            f"{r['solve']:8.3f} {r['iterations']:8.2f}"
        )
        if "opensim" in r:
            deg, mm, rms = r["diff"]
            line += (
                f" {r['opensim']:11.3f} {r['opensim_cpu']:7.3f} {r['opensim'] / r['mrsolve']:6.1f}"
                f" {r['opensim_cpu'] / r['cpu']:6.1f}   "
                f"{deg:.4f}, {mm:.4f}, {rms:.4f}"
            )
        print(line)


if __name__ == "__main__":
    main()
