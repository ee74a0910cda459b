"""Head to head with OpenSim's MocoInverse: the same muscle redundancy problem
solved by both, timed back to back, solutions compared.

    python benchmarks/vs_moco.py [--big] [--only A,B] [--tolerances 1e-4,1e-6]
        [--schemes hs,lgr] [--moco-reserves rescaled,literal] [--out FILE.md]
        [--moco-cap SECONDS] [--keep DIR] [--verbose]

Problem A (always): gait10dof18musc (``subject01.osim``,
``subject01_walk_IK.mot``, ``subject01_walk_grf.xml``), both legs, all 18
muscles, every coordinate a muscle spans (hip flexion, knee and ankle of both
sides: the script checks that no muscle spans pelvis or lumbar coordinates),
the right gait cycle 0.618-1.853 s, 100 mesh intervals; MocoInverse is
capped at 15 minutes (at tolerance 1e-6 it does not converge).
Problem B (``--big``): gait2392 (``subject01_simbody.osim``), the 43 right-leg
muscles spanning hip flexion, adduction and rotation, knee and ankle of the
right leg; MocoInverse runs with a 30-minute cap (``--moco-cap``, IPOPT's
``max_wall_time``) and whatever it reached is reported.

Both tools solve the same problem:

- muscles: DeGrooteFregly2016 with compliant tendons, implicit dynamics with
  the normalized tendon force as state (Moco: ModOpReplaceMusclesWithDeGrooteFregly2016,
  ModOpUseImplicitTendonComplianceDynamicsDGF; mrsolve: formulation 3,
  ``curves="opensim"``). Moco's muscle replacement copies the original
  muscles' constants, and mrsolve is given the same: activation/deactivation
  time constants 0.01/0.04 s (the Millard and Thelen values of these files,
  not DGF's 0.015/0.060 defaults), passive fiber strain at one normalized
  force (0.7 Millard, 0.6 Thelen), tendon strain at one normalized force
  (0.049 Millard, 0.033 Thelen; kT from it), fiber damping (0.1 Millard, 0
  Thelen), excitation and activation bounds [0.01, 1] (the muscles'
  min_control), smoothing 0.1. The Moco worker reports its processed muscle
  properties and this script checks them against mrsolve's. (With the
  damping set to 0 in Moco, its IPOPT stalls on problem A: primal
  infeasibility 0.16 after 200 iterations.)
- mrsolve's u_F bounds are [-100, 100] (dF~T/dt within MocoCasADiSolver's
  implicit_auxiliary_derivative_bounds, [-1000, 1000] 1/s);
- cost: MocoControlGoal is the integral of the weighted squared controls
  (no division by duration or displacement; the goal's weight is 1), so the
  reserves of the balanced coordinates (ModOpAddReserves(150): optimal force
  150 N m, unbounded) get weight 1000, matching mrsolve's integral of
  sum e^2 + 1000 sum (tau / 150)^2 (``--moco-reserves literal``);
  ``rescaled`` (the default) gives the same cost with reserves of optimal
  force 150/sqrt(1000) N m and weight 1 (the same problem, its reserve
  controls scaled like the excitations, which Moco's limited-memory Hessian
  approximation handles better). The reserves of every other coordinate get
  weight 0, so those residuals are free and constrain no muscle (no muscle
  spans them in A; in B the other muscles are removed from Moco's model).
  MocoInverse's extra terms are switched off: the solver's penalty 0.01
  (dF~T/dt)^2 (minimize_implicit_auxiliary_derivatives) and the endpoint
  constraint a(t0) = e(t0) (MocoInitialActivationGoal);
- window: both solve the paper's window, the cycle extended by 5 IK frames
  at each end (mrsolve's default; Moco is given mrsolve's window), and are
  compared on the cycle alone. The states at the ends of the window are free
  in both, and activations there are not unique (an initial activation of 1
  costs nothing: the cost is on excitations); on exactly [t0, t1] this alone
  made bifemsh's activation differ by 0.9 at t0 (RMS 0.10 over the cycle)
  while the two agreed to 0.01 everywhere else;
- kinematics low-pass filtered at 6 Hz (TabOpLowPassFilter(6); mrsolve's
  OpenSim ID filtering), inverse dynamics with the same ground reaction
  forces;
- the same IPOPT tolerance on both, each of ``--tolerances`` in turn (1e-4,
  the shared MocoInverse reference setup's, and 1e-6, the paper's):
  MocoInverse's convergence and constraint tolerances, which
  MocoCasADiSolver passes as tol, dual_inf_tol, compl_inf_tol and
  constr_viol_tol (mrsolve is given the same four). At 1e-6 MocoInverse's
  limited-memory Hessian approximation stalls on problem A (dual
  infeasibility about 1e-3 after 809 iterations and 15 minutes), so
  ``--moco-cap`` is worth setting;
- initial guess: the same constants (0.2 for activations, excitations and
  normalized tendon forces; 0 for the rest); ``--moco-guess bounds`` gives
  Moco its default (the middle of the bounds);
- transcription: ``--schemes hs`` (default) pits Moco's default,
  Hermite-Simpson (separated, free midpoint controls, 201 points), against
  mrsolve's default, Legendre-Gauss-Radau of degree 3 (301 points);
  ``lgr`` runs Moco with ``legendre-gauss-radau-3``, mrsolve's scheme.

Each tool runs in its own fresh process (the ``opensim`` and ``casadi``
wheels cannot share one), mrsolve first then Moco, and writes its solution
to files (``.sto`` + ``result.json``) in a temporary folder (``--keep DIR``
keeps them). Wall time is measured inside each process from reading the
files to the solution in memory (interpreter start-up and imports excluded);
Moco evaluates its DAE on all cores (its default); mrsolve's MUMPS calls
a threaded BLAS (``cpu_total`` in each ``result.json`` says how much).

Printed for each problem and scheme: wall time of each tool and their ratio,
iterations, convergence, objectives, peak memory, and the RMS differences of
activations [-] and of tendon forces [N] per muscle and overall, at 101
equally spaced instants of the cycle (both tools' states interpolated
linearly). The last line reads
``min speedup X, max activation RMS Y``: the smallest Moco/mrsolve wall-time
ratio and the largest overall activation RMS difference over the runs in
which both tools converged (the ratios of the others, lower bounds on the
speedup, are printed on the line before).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SCHEMES = {"hs": ("hermite-simpson", "lgr"), "lgr": ("legendre-gauss-radau-3", "lgr")}


@dataclass(frozen=True)
class Case:
    """One problem, with the constants Moco's muscle replacement yields.

    Attributes:
        key, title: Label and description.
        folder, model, ik, loads: Files under the data directory.
        coordinates: The balanced coordinates.
        tau_a, tau_d: Activation time constants [s].
        passive_strain, tendon_strain: DGF strains at one normalized force [-].
        fiber_damping: DGF fiber damping [-].
        min_control: Lower bound of excitations and activations [-].
        remove_others: Remove from Moco's model the muscles not in the problem.
        moco_cap: Default cap of Moco's IPOPT wall time [s] (None: none).
        t0, t1: The gait cycle [s].
        intervals: Mesh intervals.
        expect_muscles: How many muscles span the coordinates (checked).
    """

    key: str
    title: str
    folder: str
    model: str
    ik: str
    loads: str
    coordinates: tuple[str, ...]
    tau_a: float = 0.01
    tau_d: float = 0.04
    passive_strain: float = 0.6
    tendon_strain: float = 0.049
    fiber_damping: float = 0.0
    min_control: float = 0.01
    remove_others: bool = False
    moco_cap: float | None = None
    t0: float = 0.618
    t1: float = 1.853
    intervals: int = 100
    expect_muscles: int | None = None


CASES = {
    "A": Case(
        "A",
        "gait10dof18musc, both legs",
        "gait10dof18musc",
        "subject01.osim",
        "subject01_walk_IK.mot",
        "subject01_walk_grf.xml",
        (
            "hip_flexion_r",
            "knee_angle_r",
            "ankle_angle_r",
            "hip_flexion_l",
            "knee_angle_l",
            "ankle_angle_l",
        ),
        passive_strain=0.7,
        tendon_strain=0.049,
        fiber_damping=0.1,
        moco_cap=900.0,
        expect_muscles=18,
    ),
    "B": Case(
        "B",
        "gait2392, right leg",
        "gait2392",
        "subject01_simbody.osim",
        "subject01_walk1_ik.mot",
        "subject01_walk1_grf.xml",
        ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r", "ankle_angle_r"),
        passive_strain=0.6,
        tendon_strain=0.033,
        remove_others=True,
        moco_cap=1800.0,
        expect_muscles=43,
    ),
}


def _data_dir() -> Path:
    from mrsolve.models.paths import data_dir

    return data_dir()


def spanned(case: Case) -> tuple[list[str], list[str]]:
    """(coordinates some muscle spans, muscles spanning case.coordinates),
    from mrsolve's geometry over the cycle."""
    from mrsolve.kinematics.muscle_paths import path_geometry
    from mrsolve.kinematics.pipeline import coordinate_splines, load_motion
    from mrsolve.ocp.problem import MOMENT_ARM_THRESHOLD

    d = _data_dir() / case.folder
    motion = load_motion(d / case.model, d / case.ik)
    times = motion.table.times[motion.window(case.t0, case.t1)]
    _, evaluate = coordinate_splines(motion, 6.0)
    geo = path_geometry(motion.skeleton, evaluate(times, 0), evaluate(times, 1))
    arms = np.abs(geo.moment_arm).max(axis=0)  # (M, K)
    names = motion.model.coordinate_names
    coords = [c for k, c in enumerate(names) if arms[:, k].max() > MOMENT_ARM_THRESHOLD]
    ci = [names.index(c) for c in case.coordinates]
    muscles = [
        m
        for i, m in enumerate(motion.model.muscle_names)
        if arms[i, ci].max() > MOMENT_ARM_THRESHOLD
    ]
    return coords, muscles


def _run(cmd: list[str], log: Path, timeout: float | None, env=None) -> float:
    started = time.perf_counter()
    with log.open("w") as f:
        proc = subprocess.Popen(
            cmd, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
    if proc.returncode != 0:
        tail = log.read_text().splitlines()[-15:]
        print(f"  {cmd[1]} exited with {proc.returncode}:", *tail, sep="\n    ")
    return time.perf_counter() - started


def _clean_env() -> dict:
    """Environment for a child: this process's, without what importing
    CasADi or OpenSim may have added to the library path."""
    env = dict(os.environ)
    original = os.environ.get("MRSOLVE_BENCH_LD_LIBRARY_PATH")
    if original is not None:
        env["LD_LIBRARY_PATH"] = original
    return env


def run_mrsolve(
    case: Case, muscles: list[str], scheme: str, tol: float, out: Path, verbose: bool
) -> dict:
    d = _data_dir() / case.folder
    spec = {
        "model": str(d / case.model),
        "ik": str(d / case.ik),
        "loads": str(d / case.loads),
        "coordinates": list(case.coordinates),
        "muscles": muscles,
        "t0": case.t0,
        "t1": case.t1,
        "exact_window": False,
        "intervals": case.intervals,
        "transcription": SCHEMES[scheme][1],
        "degree": 3,
        "formulation": 3,
        "curves": "opensim",
        "tau_a": case.tau_a,
        "tau_d": case.tau_d,
        "fiber_damping": case.fiber_damping,
        "passive_strain": case.passive_strain,
        "tendon_strain": case.tendon_strain,
        "bounds": {
            "excitation": [case.min_control, 1.0],
            "activation": [case.min_control, 1.0],
            "u_f": [-100.0, 100.0],
        },
        "tolerance": tol,
        "strict": True,
        "guess": "arbitrary",
        "verbose": verbose,
        "out": str(out),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec, indent=1))
    cmd = [sys.executable, str(HERE / "mrsolve_worker.py"), str(out / "spec.json")]
    _run(cmd, out / "log.txt", None, _clean_env())
    return json.loads((out / "result.json").read_text())


def run_moco(
    case: Case,
    muscles: list[str],
    scheme: str,
    tol: float,
    out: Path,
    cap: float | None,
    guess: str,
    reserves: str,
    window: tuple[float, float],
    verbose: bool,
) -> dict | None:
    d = _data_dir() / case.folder
    # Both give the cost 1000 (tau / 150)^2 per balanced coordinate.
    force, weight = (150.0, 1000.0) if reserves == "literal" else (150.0 / 1000.0**0.5, 1.0)
    spec = {
        "model": str(d / case.model),
        "ik": str(d / case.ik),
        "loads": str(d / case.loads),
        "t0": window[0],
        "t1": window[1],
        "intervals": case.intervals,
        "tolerance": tol,
        "cutoff_hz": 6.0,
        "reserve_optimal_force": force,
        "fiber_damping": case.fiber_damping,
        "keep_muscles": muscles if case.remove_others else None,
        "reserve_weights": {c: weight for c in case.coordinates},
        "other_reserve_weight": 0.0,
        "initial_activation_goal": False,
        "minimize_aux_derivatives": False,
        "transcription": SCHEMES[scheme][0],
        "guess": guess,
        "max_wall_seconds": cap,
        "verbose": verbose,
        "out": str(out),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(spec, indent=1))
    cmd = [sys.executable, str(HERE / "moco_worker.py"), str(out / "spec.json")]
    timeout = None if cap is None else cap + 600.0
    _run(cmd, out / "log.txt", timeout, _clean_env())
    path = out / "result.json"
    return json.loads(path.read_text()) if path.exists() else None


def _check_constants(case: Case, mr: dict, moco: dict) -> list[str]:
    """Differences between the muscle constants both tools used."""
    issues = []
    keys = ("F_M0", "l_M0", "l_Ts", "alpha0", "v_max", "tau_a", "tau_d", "smoothing")
    for name, p in mr["muscles"].items():
        q = moco["muscles"].get(name)
        if q is None:
            issues.append(f"{name} not in Moco's model")
            continue
        mine = {
            **p,
            "passive_strain": case.passive_strain,
            "tendon_strain": case.tendon_strain,
            "min_control": case.min_control,
        }
        for key in (*keys, "fiber_damping", "passive_strain", "tendon_strain", "min_control"):
            if abs(mine[key] - q[key]) > 1e-9 * max(1.0, abs(q[key])):
                issues.append(f"{name} {key}: mrsolve {mine[key]:.6g}, Moco {q[key]:.6g}")
    extra = set(moco["muscles"]) - set(mr["muscles"])
    if extra:
        issues.append(f"Moco has muscles mrsolve has not: {', '.join(sorted(extra))}")
    return issues


def compare(case: Case, mr_dir: Path, moco_dir: Path, mr: dict, moco: dict) -> dict:
    """Per-muscle RMS differences of activations and tendon forces [N] at the
    mesh points of the cycle."""
    from mrsolve.kinematics.storage import read_table

    a = read_table(mr_dir / "states.sto")
    b = read_table(moco_dir / "solution.sto")
    times = np.linspace(case.t0, case.t1, case.intervals + 1)

    def at(table, label):
        return np.interp(times, table.times, table.column(label))

    rows = {}
    da, dt = [], []
    for name, p in mr["muscles"].items():
        act = at(a, f"{name}/activation") - at(b, f"/forceset/{name}/activation")
        ft = p["F_M0"] * (
            at(a, f"{name}/normalized_tendon_force")
            - at(b, f"/forceset/{name}/normalized_tendon_force")
        )
        rows[name] = (float(np.sqrt(np.mean(act**2))), float(np.sqrt(np.mean(ft**2))))
        da.append(act)
        dt.append(ft)
    overall = (float(np.sqrt(np.mean(np.square(da)))), float(np.sqrt(np.mean(np.square(dt)))))
    return {"muscles": rows, "overall": overall}


def _fmt_converged(r: dict) -> str:
    return f"{'yes' if r['success'] else 'no'} ({r['status']})"


def report(
    case, scheme, reserves, tol, muscles, mr, moco, cmp, loads
) -> tuple[str, float | None, float | None]:
    moco_scheme, mr_scheme = SCHEMES[scheme]
    what = (
        "150 N m, weight 1000"
        if reserves == "literal"
        else "150/sqrt(1000) N m, weight 1: the same cost"
    )
    lines = [
        f"### Problem {case.key}: {case.title}, {len(muscles)} muscles, "
        f"{len(case.coordinates)} coordinates, {case.intervals} mesh intervals, "
        f"cycle {case.t0}-{case.t1} s (solved over {mr['solved_t0']:.4f}-"
        f"{mr['solved_t1']:.4f} s), IPOPT tolerance {tol:g}; Moco's reserves {what}",
        "",
        f"load average before/after: {loads[0]:.2f} / {loads[1]:.2f}",
        "",
        "| tool | transcription | wall [s] | of which solver [s] | iterations | converged | "
        "objective | peak RSS [MB] |",
        "|---|---|---|---|---|---|---|---|",
        f"| mrsolve | {mr_scheme.upper()}-3 | {mr['wall_total']:.2f} | "
        f"{mr['wall_build'] + mr['wall_solve']:.2f} | {mr['iterations']} | "
        f"{_fmt_converged(mr)} | {mr['objective']:.6f} | {mr['max_rss_mb']:.0f} |",
    ]
    speedup = None
    if moco is None:
        lines.append(f"| MocoInverse | {moco_scheme} | - | - | - | no result | - | - |")
    else:
        lines.append(
            f"| MocoInverse | {moco_scheme} | {moco['wall_total']:.1f} | "
            f"{moco['wall_solve']:.1f} | {moco['iterations']} | {_fmt_converged(moco)} | "
            f"{moco['objective']:.6f} | {moco['max_rss_mb']:.0f} |"
        )
        speedup = moco["wall_total"] / mr["wall_total"]
        lines += ["", f"speedup (MocoInverse wall / mrsolve wall): {speedup:.1f}x"]
    lines.append(f"largest mrsolve reserve: {mr['max_abs_reserve']:.3g} N m")
    rms = None
    if cmp is not None:
        rms = cmp["overall"][0]
        lines += [
            "",
            "| muscle | activation RMS | tendon force RMS [N] |",
            "|---|---|---|",
        ]
        for name, (ra, rf) in cmp["muscles"].items():
            lines.append(f"| {name} | {ra:.4f} | {rf:.1f} |")
        lines.append(f"| **overall** | **{cmp['overall'][0]:.4f}** | **{cmp['overall'][1]:.1f}** |")
    return "\n".join(lines) + "\n", speedup, rms


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--big", action="store_true", help="also problem B (gait2392, 43 muscles)")
    ap.add_argument("--only", default=None, help="run only these problems, e.g. B")
    ap.add_argument("--schemes", default="hs", help="comma-separated: hs, lgr")
    ap.add_argument("--moco-cap", type=float, default=None, help="cap Moco's IPOPT wall time [s]")
    ap.add_argument("--moco-guess", default="constant", choices=("constant", "bounds"))
    ap.add_argument(
        "--moco-reserves",
        default="rescaled",
        help="comma-separated: literal (150 N m, weight 1000), rescaled (150/sqrt(1000) N m, "
        "weight 1)",
    )
    ap.add_argument(
        "--tolerances",
        default="1e-4,1e-6",
        help="comma-separated IPOPT tolerances, each run by both tools (1e-4: the shared "
        "MocoInverse reference setup's; 1e-6: the paper's)",
    )
    ap.add_argument("--out", default=None, help="also write the tables to this markdown file")
    ap.add_argument("--keep", default=None, help="keep the solutions in this folder")
    ap.add_argument("--verbose", action="store_true")
    a = ap.parse_args()
    os.environ.setdefault("MRSOLVE_BENCH_LD_LIBRARY_PATH", os.environ.get("LD_LIBRARY_PATH", ""))
    keys = a.only.split(",") if a.only else (["A", "B"] if a.big else ["A"])
    root = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="vs_moco_"))
    parts, speedups, bounds, rmss = [], [], [], []
    for key in keys:
        case = CASES[key]
        coords, muscles = spanned(case)
        print(f"problem {key}: coordinates spanned by muscles: {', '.join(coords)}")
        if case.expect_muscles is not None and len(muscles) != case.expect_muscles:
            raise SystemExit(f"expected {case.expect_muscles} muscles, found {len(muscles)}")
        if key == "A" and sorted(coords) != sorted(case.coordinates):
            raise SystemExit(f"problem A should balance {coords}")
        runs = [
            (s, r, float(t))
            for t in a.tolerances.split(",")
            for s in a.schemes.split(",")
            for r in a.moco_reserves.split(",")
        ]
        for scheme, reserves, tol in runs:
            cap = a.moco_cap if a.moco_cap is not None else case.moco_cap
            base = root / f"{key}_{scheme}_{reserves}_{tol:g}"
            load0 = os.getloadavg()[0]
            print(f"  [{scheme}, tolerance {tol:g}] mrsolve ...", flush=True)
            mr = run_mrsolve(case, muscles, scheme, tol, base / "mrsolve", a.verbose)
            print(
                f"    {mr['status']}, {mr['iterations']} iterations, {mr['wall_total']:.2f} s",
                flush=True,
            )
            capped = f" (cap {cap:.0f} s)" if cap else ""
            print(
                f"  [{scheme}, tolerance {tol:g}] MocoInverse, {reserves} reserves{capped} ...",
                flush=True,
            )
            window = (mr["solved_t0"], mr["solved_t1"])
            moco = run_moco(
                case,
                muscles,
                scheme,
                tol,
                base / "moco",
                cap,
                a.moco_guess,
                reserves,
                window,
                a.verbose,
            )
            load1 = os.getloadavg()[0]
            cmp = None
            if moco is not None:
                print(
                    f"    {moco['status']}, {moco['iterations']} iterations, "
                    f"{moco['wall_total']:.1f} s",
                    flush=True,
                )
                for issue in _check_constants(case, mr, moco):
                    print(f"    constants differ: {issue}")
                cmp = compare(case, base / "mrsolve", base / "moco", mr, moco)
            text, speedup, rms = report(
                case, scheme, reserves, tol, muscles, mr, moco, cmp, (load0, load1)
            )
            print("\n" + text, flush=True)
            parts.append(text)
            # A ratio counts as a speedup only when both tools converged; a
            # capped or failed MocoInverse run gives only a lower bound.
            both = moco is not None and mr["success"] and moco["success"]
            if speedup is not None:
                (speedups if both else bounds).append(speedup)
            if rms is not None and both:
                rmss.append(rms)
    if a.out:
        Path(a.out).write_text("\n".join(parts))
        print(f"wrote {a.out}")
    if not a.keep:
        print(f"(solutions in {root})")
    if bounds:
        print(
            "runs where a tool did not converge (ratio only a lower bound on the speedup): "
            + ", ".join(f"{b:.1f}" for b in bounds)
        )
    x = f"{min(speedups):.1f}" if speedups else "n/a"
    y = f"{max(rmss):.4f}" if rmss else "n/a"
    print(f"min speedup {x}, max activation RMS {y}")


if __name__ == "__main__":
    main()
